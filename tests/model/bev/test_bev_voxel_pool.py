"""Precomputed-index voxel pooling equals the naive dense scatter (values and gradients); table invariants;
the per-rig cache."""

from __future__ import annotations

import pytest
import torch
from bev_rigs import ring_rig

from topomask.model.bev.geometry import depth_bin_centres
from topomask.model.bev.voxel_pool import (
    PoolingTableCache,
    build_pooling_table,
    calibration_key,
    naive_voxel_pool,
    rig_digest,
    voxel_pool,
)
from topomask.raster.grid import BevGrid

IMAGE_HW = (64, 96)
FEATURE_HW = (8, 12)


def random_inputs(batch: int, n: int, d: int, c: int, dtype=torch.float32):
    depth = torch.randn(batch, n, d, *FEATURE_HW, dtype=dtype).softmax(dim=2).requires_grad_(True)
    feat = torch.randn(batch, n, c, *FEATURE_HW, dtype=dtype).requires_grad_(True)
    return depth, feat


def pooled_with_tables(depth, feat, intrinsics, cam_to_ego, depths, grid, backend):
    out = []
    for b in range(depth.shape[0]):
        table = build_pooling_table(intrinsics[b], cam_to_ego[b], IMAGE_HW, FEATURE_HW, depths, grid)
        out.append(voxel_pool(depth[b].permute(0, 2, 3, 1).reshape(-1),
                              feat[b].permute(0, 2, 3, 1).reshape(-1, feat.shape[2]), table, backend))
    return torch.stack(out)


@pytest.mark.parametrize("backend", ["csr", "index_add"])
@pytest.mark.parametrize("grid", [BevGrid(resolution=2.0, z_bins=5), BevGrid.paper()], ids=["coarse", "paper"])
def test_pooling_equals_naive_scatter_values_and_gradients(backend: str, grid: BevGrid) -> None:
    batch, n, c = 2, 4, 6
    depths = depth_bin_centres(1.0, 41.0, 1.0)
    K, E = ring_rig(n, IMAGE_HW, f=40.0)
    E2 = E.clone()
    E2[:, 0, 3] += 0.37  # the second sample has a different rig
    intrinsics, cam_to_ego = torch.stack([K, K]), torch.stack([E, E2])
    depth, feat = random_inputs(batch, n, len(depths), c)
    ref = naive_voxel_pool(depth, feat, intrinsics, cam_to_ego, IMAGE_HW, depths, grid)
    ours = pooled_with_tables(depth, feat, intrinsics, cam_to_ego, depths, grid, backend)
    assert ours.shape == ref.shape == (batch, grid.z_bins * grid.height * grid.width, c)
    assert ref.abs().sum() > 0 and torch.count_nonzero(ref.abs().sum(-1)) > 100  # many voxels hit
    assert torch.allclose(ours, ref, atol=1e-5, rtol=1e-5)

    upstream = torch.randn_like(ref)
    grad_ref = torch.autograd.grad((ref * upstream).sum(), (depth, feat))
    grad_ours = torch.autograd.grad((ours * upstream).sum(), (depth, feat))
    for g_ours, g_ref in zip(grad_ours, grad_ref):
        assert g_ref.abs().sum() > 0
        assert torch.allclose(g_ours, g_ref, atol=1e-5, rtol=1e-5)


def test_csr_gradcheck_float64() -> None:
    grid = BevGrid(resolution=4.0, z_bins=2)
    depths = depth_bin_centres(1.0, 21.0, 4.0)
    K, E = ring_rig(2, (32, 48), f=20.0)
    table = build_pooling_table(K, E, (32, 48), (2, 3), depths, grid)
    assert table.num_samples > 5
    m = table.num_pixels
    depth = torch.rand(m * len(depths), dtype=torch.float64, requires_grad=True)
    feat = torch.randn(m, 3, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda a, b: voxel_pool(a, b, table, "csr"), (depth, feat), fast_mode=True)


def test_only_one_input_needs_grad() -> None:
    grid = BevGrid(resolution=2.0, z_bins=5)
    depths = depth_bin_centres(1.0, 41.0, 2.0)
    K, E = ring_rig(3, IMAGE_HW)
    table = build_pooling_table(K, E, IMAGE_HW, FEATURE_HW, depths, grid)
    depth = torch.rand(table.num_pixels * table.num_depth, requires_grad=True)
    feat = torch.randn(table.num_pixels, 4)
    voxel_pool(depth, feat, table).sum().backward()
    assert depth.grad is not None and depth.grad.abs().sum() > 0


def test_half_precision_inputs_pool_in_float32() -> None:
    grid = BevGrid(resolution=2.0, z_bins=5)
    depths = depth_bin_centres(1.0, 41.0, 2.0)
    K, E = ring_rig(3, IMAGE_HW)
    table = build_pooling_table(K, E, IMAGE_HW, FEATURE_HW, depths, grid)
    depth = torch.rand(table.num_pixels * table.num_depth).bfloat16().requires_grad_(True)
    feat = torch.randn(table.num_pixels, 4).bfloat16().requires_grad_(True)
    out = voxel_pool(depth, feat, table)
    assert out.dtype == torch.float32
    out.sum().backward()
    assert depth.grad.dtype == torch.bfloat16 and feat.grad.dtype == torch.bfloat16


@pytest.mark.parametrize("backend", ["csr", "index_add"])
def test_pooling_under_bf16_autocast_matches_float32_values_and_gradients(backend: str) -> None:
    """Under CPU bf16 autocast the sparse product runs in float32 (bf16 CSR addmm has no kernel): same
    values and gradients as float32 pooling of the same (bf16-representable) inputs, float32 out."""
    grid = BevGrid(resolution=2.0, z_bins=5)
    depths = depth_bin_centres(1.0, 41.0, 2.0)
    K, E = ring_rig(3, IMAGE_HW)
    table = build_pooling_table(K, E, IMAGE_HW, FEATURE_HW, depths, grid)
    depth = torch.rand(table.num_pixels * table.num_depth).bfloat16().float().requires_grad_(True)
    feat = torch.randn(table.num_pixels, 4).bfloat16().float().requires_grad_(True)
    upstream = torch.randn(table.num_voxels, 4)
    ref = voxel_pool(depth, feat, table, backend)
    grad_ref = torch.autograd.grad((ref * upstream).sum(), (depth, feat))
    with torch.autocast("cpu", dtype=torch.bfloat16):
        out = voxel_pool(depth, feat, table, backend)
        loss = (out * upstream).sum()
    assert out.dtype == torch.float32
    assert torch.allclose(out, ref, atol=1e-6, rtol=1e-6)
    for g_ours, g_ref in zip(torch.autograd.grad(loss, (depth, feat)), grad_ref):
        assert g_ours.dtype == torch.float32 and g_ref.abs().sum() > 0
        assert torch.allclose(g_ours, g_ref, atol=1e-5, rtol=1e-5)


def test_table_invariants() -> None:
    grid = BevGrid(resolution=1.0, z_bins=10)
    depths = depth_bin_centres(1.0, 41.0, 1.0)
    K, E = ring_rig(5, IMAGE_HW)
    table = build_pooling_table(K, E, IMAGE_HW, FEATURE_HW, depths, grid)
    rb = table.ranks_bev.long()
    assert table.ranks_bev.dtype == torch.int32
    assert bool((rb[1:] >= rb[:-1]).all())
    assert int(table.interval_lengths.sum()) == table.num_samples
    assert torch.equal(rb[table.interval_starts.long()], torch.unique(rb))
    assert torch.unique(table.ranks_depth).numel() == table.num_samples  # each lift sample once
    assert torch.equal(table.ranks_depth.long() // len(depths), table.ranks_feat.long())
    assert int(table.voxel_ptr[-1]) == int(table.feat_ptr[-1]) == table.num_samples
    rf_sorted = table.ranks_feat.long()[table.feat_order.long()]
    assert bool((rf_sorted[1:] >= rf_sorted[:-1]).all())
    assert 0 < table.num_samples < table.num_pixels * len(depths)  # some samples leave the grid
    assert table.nbytes() > 0


def test_cache_reuses_tables_per_rig_and_evicts_lru() -> None:
    K, E = ring_rig(2, IMAGE_HW)
    cache = PoolingTableCache(max_entries=2)
    builds = []

    def build(e):
        builds.append(1)
        return build_pooling_table(K, e, IMAGE_HW, FEATURE_HW, depth_bin_centres(1.0, 21.0, 2.0),
                                   BevGrid(resolution=4.0, z_bins=2))

    key_a = calibration_key(K, E, IMAGE_HW, FEATURE_HW)
    assert calibration_key(K.clone(), E.clone(), IMAGE_HW, FEATURE_HW) == key_a
    E_b = E.clone()
    E_b[0, 1, 3] += 1e-3
    key_b = calibration_key(K, E_b, IMAGE_HW, FEATURE_HW)
    assert key_b != key_a
    assert calibration_key(K, E, IMAGE_HW, (4, 6)) != key_a  # same rig, other feature map
    # the loader's digest (computed on the host) gives the key the tensors give
    assert calibration_key(K, E, IMAGE_HW, FEATURE_HW, rig=rig_digest(K, E)) == key_a
    assert calibration_key(K, E, IMAGE_HW, FEATURE_HW, rig=rig_digest(K, E_b)) == key_b
    table_a = cache.get(key_a, lambda: build(E))
    assert cache.get(key_a, lambda: build(E)) is table_a
    cache.get(key_b, lambda: build(E_b))
    assert (cache.hits, cache.misses, len(builds)) == (1, 2, 2)
    cache.get("third", lambda: build(E))
    assert len(cache) == 2
    cache.get(key_a, lambda: build(E))  # a was least recently used -> evicted -> rebuilt
    assert cache.misses == 4
    uncached = PoolingTableCache(max_entries=0)
    uncached.get(key_a, lambda: build(E))
    assert len(uncached) == 0


def test_shape_mismatch_is_reported() -> None:
    K, E = ring_rig(2, IMAGE_HW)
    table = build_pooling_table(K, E, IMAGE_HW, FEATURE_HW, depth_bin_centres(1.0, 21.0, 2.0),
                                BevGrid(resolution=4.0, z_bins=2))
    with pytest.raises(ValueError, match="do not match the table"):
        voxel_pool(torch.rand(10), torch.rand(table.num_pixels, 3), table)
    with pytest.raises(ValueError, match="backend"):
        voxel_pool(torch.rand(table.num_pixels * table.num_depth), torch.rand(table.num_pixels, 3), table, "cuda")
