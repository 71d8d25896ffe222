"""BEVPoolv2-style voxel pooling in plain PyTorch: precomputed index tables, interval sums as a CSR matmul.

The idea is BEVPoolv2's (``HuangJunJie2017/BEVDet:mmdet3d/ops/bev_pool_v2``): the voxel each lift sample
(pixel ``m``, depth bin ``d``) lands in depends only on the calibration and the image transform, so it is
computed once per rig and cached as three index tables,

* ``ranks_depth`` (index ``m * D + d`` into the flattened depth probabilities),
* ``ranks_feat`` (index ``m`` into the flattened context features),
* ``ranks_bev`` (flat voxel index, see :mod:`topomask.model.bev.geometry`),

sorted by voxel, plus the *intervals* of equal voxel. Pooling is then
``out[v] = sum_{k in interval(v)} depth[ranks_depth[k]] * feat[ranks_feat[k]]``: no frustum feature
tensor ``(N, D, h, w, C)`` is ever materialised.

BEVPoolv2 sums each interval in a custom CUDA kernel. Here the sorted intervals are used as the row pointers of
a CSR matrix ``S`` (voxels x pixels, values ``depth[ranks_depth]``), so pooling is ``S @ feat``, a segment
reduction run by PyTorch's own sparse kernels (MKL on CPU, cuSPARSE on CUDA). The backward pass is written
out explicitly: ``d feat = S^T @ g`` (a second, precomputed transposed table) and
``d depth[ranks_depth[k]] = <g[ranks_bev[k]], feat[ranks_feat[k]]>`` (``torch.sparse.sampled_addmm``).
A chunked gather / ``index_add_`` backend gives the same result where sparse CSR kernels are unavailable.

:func:`naive_voxel_pool` is the reference it is tested and benchmarked against: LSS's original recipe,
geometry recomputed on every call, the full frustum feature tensor materialised and scattered into a dense
grid with ``index_put_(accumulate=True)``.
"""

from __future__ import annotations

import hashlib
import warnings
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, fields, replace
from typing import Literal

import numpy as np
import torch
from torch import Tensor

from topomask.model.bev.geometry import ego_to_voxel, frustum_points_ego, num_voxels
from topomask.raster.grid import BevGrid

PoolBackend = Literal["csr", "index_add"]
INDEX_ADD_CHUNK = 1 << 18


@dataclass(frozen=True)
class PoolingTable:
    """BEVPoolv2 index tables of one sample (one camera rig + image transform).

    ``K`` is the number of lift samples that fall inside the voxel grid; ``M = N * h * w`` feature pixels,
    ``D`` depth bins, ``V = Z * H_bev * W_bev`` voxels. Index tensors are int32 (int64 if a size needs it).

    Attributes:
        ranks_bev: ``(K,)`` flat voxel index of each sample, ascending.
        ranks_feat: ``(K,)`` feature-pixel index ``m`` of each sample.
        ranks_depth: ``(K,)`` depth-probability index ``m * D + d`` of each sample (each appears at most once).
        voxel_ptr: ``(V + 1,)`` interval bounds: samples ``voxel_ptr[v]:voxel_ptr[v + 1]`` land in voxel ``v``.
        feat_order: ``(K,)`` permutation sorting the samples by ``ranks_feat`` (for the backward pass).
        feat_ptr: ``(M + 1,)`` interval bounds of ``ranks_feat[feat_order]``.
        num_voxels, num_pixels, num_depth: ``V``, ``M``, ``D``.
    """

    ranks_bev: Tensor
    ranks_feat: Tensor
    ranks_depth: Tensor
    voxel_ptr: Tensor
    feat_order: Tensor
    feat_ptr: Tensor
    num_voxels: int
    num_pixels: int
    num_depth: int

    @property
    def num_samples(self) -> int:
        """``K``: lift samples inside the grid."""
        return int(self.ranks_bev.numel())

    @property
    def interval_starts(self) -> Tensor:
        """BEVPoolv2's ``interval_starts``: first sample of each non-empty voxel, ``(I,)``."""
        lengths = self.voxel_ptr[1:] - self.voxel_ptr[:-1]
        return self.voxel_ptr[:-1][lengths > 0]

    @property
    def interval_lengths(self) -> Tensor:
        """BEVPoolv2's ``interval_lengths``: samples per non-empty voxel, ``(I,)``."""
        lengths = self.voxel_ptr[1:] - self.voxel_ptr[:-1]
        return lengths[lengths > 0]

    def _tensors(self) -> dict[str, Tensor]:
        return {f.name: getattr(self, f.name) for f in fields(self) if isinstance(getattr(self, f.name), Tensor)}

    def nbytes(self) -> int:
        """Memory held by the tables, bytes."""
        return sum(t.numel() * t.element_size() for t in self._tensors().values())

    def to(self, device: torch.device | str, non_blocking: bool = False) -> PoolingTable:
        """A copy on ``device`` (Lightning moves a batch's tables with the batch)."""
        return replace(self, **{k: t.to(device, non_blocking=non_blocking) for k, t in self._tensors().items()})

    def pin_memory(self) -> PoolingTable:
        """A copy in pinned host memory (called by DataLoader when ``pin_memory=True``)."""
        return replace(self, **{k: t.pin_memory() for k, t in self._tensors().items()})


def _pointers(sorted_keys: Tensor, size: int) -> Tensor:
    """CSR row pointers ``(size + 1,)`` of ascending ``sorted_keys`` in ``[0, size)``."""
    ptr = torch.zeros(size + 1, dtype=torch.int64, device=sorted_keys.device)
    ptr[1:] = torch.bincount(sorted_keys, minlength=size).cumsum(0)
    return ptr


def build_pooling_table(
    intrinsics: Tensor,
    cam_to_ego: Tensor,
    image_hw: tuple[int, int],
    feature_hw: tuple[int, int],
    depths: Tensor,
    grid: BevGrid,
) -> PoolingTable:
    """Precompute the index tables of one sample.

    Args:
        intrinsics: ``(N, 3, 3)`` network-input intrinsics (pixels).
        cam_to_ego: ``(N, 4, 4)`` camera -> ego transforms (metres).
        image_hw: network-input image size ``(H, W)``.
        feature_hw: lift feature-map size ``(h, w)``.
        depths: ``(D,)`` depth-bin centres in metres.
        grid: the voxel grid.
    """
    points = frustum_points_ego(intrinsics, cam_to_ego, image_hw, feature_hw, depths)  # (N, D, h, w, 3)
    # pixel-major sample order (N, h, w, D): sample s = m * D + d, so ranks_depth = s and ranks_feat = s // D
    voxel, valid = ego_to_voxel(points.permute(0, 2, 3, 1, 4), grid)
    n, h, w, d = voxel.shape
    n_vox, n_pix = num_voxels(grid), n * h * w
    ranks_depth = valid.reshape(-1).nonzero().squeeze(1)
    ranks_bev = voxel.reshape(-1)[ranks_depth].to(torch.int32 if n_vox < 2**31 - 1 else torch.int64)
    order = torch.argsort(ranks_bev, stable=True)
    ranks_bev, ranks_depth = ranks_bev[order].long(), ranks_depth[order]
    ranks_feat = ranks_depth // d
    voxel_ptr = _pointers(ranks_bev, n_vox)
    # the unsorted samples were ascending in ranks_feat, so the inverse of `order` sorts by ranks_feat
    feat_order = torch.empty_like(order)
    feat_order[order] = torch.arange(order.numel(), device=order.device)
    feat_ptr = _pointers(ranks_feat[feat_order], n_pix)
    index_dtype = torch.int32 if max(n_vox, n_pix * d, int(ranks_bev.numel())) < 2**31 - 1 else torch.int64
    return PoolingTable(
        ranks_bev=ranks_bev.to(index_dtype),
        ranks_feat=ranks_feat.to(index_dtype),
        ranks_depth=ranks_depth.to(index_dtype),
        voxel_ptr=voxel_ptr.to(index_dtype),
        feat_order=feat_order.to(index_dtype),
        feat_ptr=feat_ptr.to(index_dtype),
        num_voxels=n_vox,
        num_pixels=n_pix,
        num_depth=d,
    )


@dataclass(frozen=True)
class PoolingTableBuilder:
    """Builds a sample's :class:`PoolingTable` on the host, in a DataLoader worker, for the BEV encoder whose depth
    bins, grid and lift stride it carries (:meth:`topomask.model.bev.BevEncoder.table_builder`).

    At the paper preset a table is ~9-12 MiB and takes ~0.12 s of one core to build (7 cameras at 1024 x 736, 58
    depth bins; 121 ms on a 2-core AMD EPYC, ``benchmarks/gpu_check.py``'s ``pool_table``); about 700 rigs (one per
    training log) in shuffled order would thrash any device cache of a few dozen, each miss a float64 build and a
    blocking ``nonzero`` on the GPU, while holding them all is ~8 GiB.
    Built by the workers instead, a table travels with its batch (pinned, copied without blocking) and the
    encoder builds none.
    """

    depths: Tensor
    grid: BevGrid
    lift_stride: int

    def __call__(self, intrinsics: Tensor, cam_to_ego: Tensor, image_hw: tuple[int, int]) -> PoolingTable:
        """The table of one sample: ``intrinsics (N, 3, 3)``, ``cam_to_ego (N, 4, 4)`` on the host, network-input
        images of ``image_hw`` pixels (multiples of 32, so the lift features are ``image_hw / lift_stride``)."""
        feature_hw = (image_hw[0] // self.lift_stride, image_hw[1] // self.lift_stride)
        return build_pooling_table(intrinsics, cam_to_ego, tuple(image_hw), feature_hw, self.depths, self.grid)


def rig_digest(intrinsics: Tensor, cam_to_ego: Tensor) -> str:
    """SHA-1 of a rig's float64 calibration bytes, ``(N, 3, 3)`` / ``(N, 4, 4)``. The DataLoader workers compute it
    for each sample (``batch["rigs"]``, :func:`topomask.lit.datamodule.collate`) while the tensors are still on the
    host; computed from device tensors it costs a blocking copy per sample."""
    digest = hashlib.sha1()
    for t in (intrinsics, cam_to_ego):
        digest.update(np.ascontiguousarray(t.detach().to("cpu", torch.float64).numpy()).tobytes())
    return digest.hexdigest()


def calibration_key(
    intrinsics: Tensor, cam_to_ego: Tensor, image_hw: tuple[int, int], feature_hw: tuple[int, int],
    rig: str | None = None,
) -> str:
    """Hash identifying a rig + image transform on a device: the rig's :func:`rig_digest` (``rig`` when given,
    so that nothing leaves the device), the sizes and the tensors' device."""
    rig = rig if rig is not None else rig_digest(intrinsics, cam_to_ego)
    sizes = repr((tuple(image_hw), tuple(feature_hw), str(intrinsics.device)))
    return hashlib.sha1(f"{rig}|{sizes}".encode()).hexdigest()


class PoolingTableCache:
    """An LRU cache of :class:`PoolingTable` keyed by :func:`calibration_key`.

    Frames of one log share a rig, so a sequential loader hits the cache on every frame after the first.
    ``max_entries = 0`` disables caching. ``hits`` / ``misses`` count lookups.
    """

    def __init__(self, max_entries: int = 64) -> None:
        if max_entries < 0:
            raise ValueError(f"PoolingTableCache.max_entries must be >= 0, got {max_entries}")
        self.max_entries = max_entries
        self._tables: OrderedDict[str, PoolingTable] = OrderedDict()
        self.hits = 0
        self.misses = 0

    def __len__(self) -> int:
        return len(self._tables)

    def get(self, key: str, build: Callable[[], PoolingTable]) -> PoolingTable:
        """The cached table for ``key``, building (and caching) it with ``build()`` on a miss."""
        table = self._tables.get(key)
        if table is not None:
            self.hits += 1
            self._tables.move_to_end(key)
            return table
        self.misses += 1
        table = build()
        if self.max_entries:
            self._tables[key] = table
            while len(self._tables) > self.max_entries:
                self._tables.popitem(last=False)
        return table

    def clear(self) -> None:
        self._tables.clear()


def _compute_dtype(*tensors: Tensor) -> torch.dtype:
    dtype = tensors[0].dtype
    for t in tensors[1:]:
        dtype = torch.promote_types(dtype, t.dtype)
    return torch.float32 if dtype in (torch.float16, torch.bfloat16) else dtype


def _csr(ptr: Tensor, cols: Tensor, values: Tensor, size: tuple[int, int]) -> Tensor:
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="Sparse CSR tensor support is in beta state")
        return torch.sparse_csr_tensor(ptr, cols, values, size=size, check_invariants=False)


class _CsrVoxelPool(torch.autograd.Function):
    """``out = S @ feat`` with ``S[v, m] = sum_d depth[m * D + d]`` over samples of pixel ``m`` in voxel ``v``."""

    @staticmethod
    def forward(ctx, depth: Tensor, feat: Tensor, table: PoolingTable) -> Tensor:  # type: ignore[override]
        dtype = _compute_dtype(depth, feat)
        depth_c, feat_c = depth.to(dtype), feat.to(dtype).contiguous()
        values = depth_c[table.ranks_depth]
        # autocast would cast the sparse product's operands to bf16 / fp16, which the sparse CSR kernels lack
        with torch.autocast(device_type=feat.device.type, enabled=False):
            out = _csr(table.voxel_ptr, table.ranks_feat, values, (table.num_voxels, table.num_pixels)) @ feat_c
        ctx.save_for_backward(values, feat_c)
        ctx.table = table
        ctx.dtypes = (depth.dtype, feat.dtype)
        return out

    @staticmethod
    def backward(ctx, grad_out: Tensor) -> tuple[Tensor | None, Tensor | None, None]:  # type: ignore[override]
        values, feat = ctx.saved_tensors
        table: PoolingTable = ctx.table
        grad_out = grad_out.to(feat.dtype).contiguous()
        with torch.autocast(device_type=feat.device.type, enabled=False):
            return _CsrVoxelPool._backward(ctx, grad_out, values, feat, table)

    @staticmethod
    def _backward(ctx, grad_out: Tensor, values: Tensor, feat: Tensor,
                  table: PoolingTable) -> tuple[Tensor | None, Tensor | None, None]:
        grad_depth = grad_feat = None
        if ctx.needs_input_grad[0]:
            pattern = _csr(table.voxel_ptr, table.ranks_feat, torch.zeros_like(values),
                           (table.num_voxels, table.num_pixels))
            per_sample = torch.sparse.sampled_addmm(pattern, grad_out, feat.T, beta=0.0).values()
            grad_depth = values.new_zeros(table.num_pixels * table.num_depth)
            grad_depth[table.ranks_depth] = per_sample
            grad_depth = grad_depth.to(ctx.dtypes[0])
        if ctx.needs_input_grad[1]:
            order = table.feat_order
            transposed = _csr(table.feat_ptr, table.ranks_bev[order], values[order],
                              (table.num_pixels, table.num_voxels))
            grad_feat = (transposed @ grad_out).to(ctx.dtypes[1])
        return grad_depth, grad_feat, None


def _index_add_voxel_pool(depth: Tensor, feat: Tensor, table: PoolingTable) -> Tensor:
    """Chunked gather-multiply-``index_add_`` pooling (autograd through ``index_add_``)."""
    dtype = _compute_dtype(depth, feat)
    depth_c, feat_c = depth.to(dtype), feat.to(dtype)
    out = feat_c.new_zeros(table.num_voxels, feat_c.shape[1])
    rb, rf, rd = table.ranks_bev.long(), table.ranks_feat.long(), table.ranks_depth.long()
    for start in range(0, table.num_samples, INDEX_ADD_CHUNK):
        sl = slice(start, start + INDEX_ADD_CHUNK)
        out = out.index_add_(0, rb[sl], feat_c[rf[sl]] * depth_c[rd[sl]].unsqueeze(1))
    return out


def voxel_pool(depth: Tensor, feat: Tensor, table: PoolingTable, backend: PoolBackend = "csr") -> Tensor:
    """Pool one sample's lifted features into its voxels with precomputed tables.

    Args:
        depth: ``(M * D,)`` depth probabilities, flattened from ``(N, h, w, D)``.
        feat: ``(M, C)`` context features, flattened from ``(N, h, w, C)``.
        table: the sample's :class:`PoolingTable`.
        backend: ``"csr"`` (sparse matmul, default) or ``"index_add"`` (chunked ``index_add_``).

    Returns:
        ``(V, C)`` summed features per voxel (flat voxel index, see :mod:`topomask.model.bev.geometry`);
        float32 for half-precision inputs or under autocast (the sparse product always runs in float32 with
        autocast switched off, as autocast's fp32 ops do; the next layer casts it back to the autocast dtype).
    """
    expected = (table.num_pixels * table.num_depth, table.num_pixels)
    if depth.shape != (expected[0],) or feat.dim() != 2 or feat.shape[0] != expected[1]:
        raise ValueError(
            f"voxel_pool: depth {tuple(depth.shape)} / feat {tuple(feat.shape)} do not match the table "
            f"(expected depth ({expected[0]},) and feat ({expected[1]}, C))"
        )
    if backend == "csr":
        return _CsrVoxelPool.apply(depth, feat, table)
    if backend == "index_add":
        return _index_add_voxel_pool(depth, feat, table)
    raise ValueError(f"voxel_pool backend must be 'csr' or 'index_add', got {backend!r}")


def naive_voxel_pool(
    depth: Tensor,
    feat: Tensor,
    intrinsics: Tensor,
    cam_to_ego: Tensor,
    image_hw: tuple[int, int],
    depths: Tensor,
    grid: BevGrid,
) -> Tensor:
    """Reference Lift-Splat pooling (LSS recipe): geometry per call, frustum features materialised, dense scatter.

    Args:
        depth: ``(B, N, D, h, w)`` depth probabilities.
        feat: ``(B, N, C, h, w)`` context features.
        intrinsics, cam_to_ego: ``(B, N, 3, 3)`` and ``(B, N, 4, 4)``.
        image_hw: network-input image size.
        depths: ``(D,)`` depth-bin centres (metres).
        grid: the voxel grid.

    Returns:
        ``(B, V, C)`` summed features per voxel.
    """
    b, h, w = depth.shape[0], depth.shape[3], depth.shape[4]
    c = feat.shape[2]
    frustum = depth.unsqueeze(2) * feat.unsqueeze(3)  # (B, N, C, D, h, w)
    frustum = frustum.permute(0, 1, 3, 4, 5, 2).reshape(b, -1, c)  # (B, N*D*h*w, C)
    voxel = []
    valid = []
    for i in range(b):
        vox, ok = ego_to_voxel(frustum_points_ego(intrinsics[i], cam_to_ego[i], image_hw, (h, w), depths), grid)
        voxel.append(vox.reshape(-1))
        valid.append(ok.reshape(-1))
    voxel_t, valid_t = torch.stack(voxel), torch.stack(valid)
    batch = torch.arange(b, device=depth.device)[:, None].expand_as(voxel_t)
    out = frustum.new_zeros(b, num_voxels(grid), c)
    return out.index_put((batch[valid_t], voxel_t[valid_t]), frustum[valid_t], accumulate=True)
