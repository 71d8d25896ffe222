"""Pooling tables built by the loader (``data.pooling_tables: loader``): the same tables the encoder builds, the same
BEV features from them, and no encoder rebuild however many rigs the data has, where the encoder's 64-entry cache
rebuilds on almost every sample once the rigs outnumber it."""

from __future__ import annotations

import random

import pytest
import torch
from bev_rigs import ring_rig

from topomask.model.bev import RING_CAMERAS, PoolingTable, build_encoder
from topomask.model.bev.encoder import BevEncoder

IMAGE_HW = (96, 128)


def _rigs(count: int) -> list[tuple[torch.Tensor, torch.Tensor]]:
    """``count`` distinct seven-camera rigs: the ring rig with each one's mounting height moved by a millimetre."""
    rigs = []
    for i in range(count):
        intrinsics, cam_to_ego = ring_rig(7, IMAGE_HW)
        cam_to_ego[:, 2, 3] += 1e-3 * i
        rigs.append((intrinsics, cam_to_ego))
    return rigs


def _encoder() -> BevEncoder:
    torch.manual_seed(0)
    return build_encoder("tiny", camera_names=RING_CAMERAS).eval()


def _same_table(a: PoolingTable, b: PoolingTable) -> bool:
    return all(torch.equal(x, y) for x, y in zip(a._tensors().values(), b._tensors().values())) and (
        (a.num_voxels, a.num_pixels, a.num_depth) == (b.num_voxels, b.num_pixels, b.num_depth))


def test_the_loaders_table_is_the_encoders_and_gives_the_same_features() -> None:
    encoder = _encoder()
    builder = encoder.table_builder()
    (intrinsics, cam_to_ego), = _rigs(1)
    feature_hw = (IMAGE_HW[0] // encoder.lift_stride, IMAGE_HW[1] // encoder.lift_stride)
    table = builder(intrinsics, cam_to_ego, IMAGE_HW)
    assert _same_table(table, encoder.pooling_table(intrinsics, cam_to_ego, IMAGE_HW, feature_hw))
    images = torch.rand(1, 7, 3, *IMAGE_HW, generator=torch.Generator().manual_seed(1))
    fresh = _encoder()
    with torch.no_grad():
        cached = fresh(images, intrinsics[None], cam_to_ego[None])
        given = fresh(images, intrinsics[None], cam_to_ego[None], tables=[table])
    assert all(torch.equal(a, b) for a, b in zip(cached, given))
    assert fresh.tables.misses == 1  # the first call built its own; the second used the loader's
    moved = table.to("cpu")
    assert _same_table(moved, table) and moved.nbytes() == table.nbytes()


@pytest.mark.slow
def test_a_hundred_rigs_rebuild_nothing_with_loader_tables() -> None:
    """Two shuffled epochs over 100 rigs: the encoder's LRU cache of 64 rebuilds 170 or more of the 200 lookups;
    with the loader's tables (an epoch: every rig once) it builds none (the loader builds one per sample, in its
    workers)."""
    encoder = _encoder()
    rigs = _rigs(100)
    order = [i for epoch in range(2) for i in random.Random(epoch).sample(range(100), 100)]
    feature_hw = (IMAGE_HW[0] // encoder.lift_stride, IMAGE_HW[1] // encoder.lift_stride)
    for i in order:
        encoder.pooling_table(*rigs[i], IMAGE_HW, feature_hw)
    assert encoder.tables.misses >= 170 and encoder.tables.misses + encoder.tables.hits == 200

    builder, loader_built = encoder.table_builder(), 0
    fresh = _encoder()
    depth = torch.rand(1, 7, fresh.num_depth_bins, *feature_hw)
    context = torch.rand(1, 7, 4, *feature_hw)
    for i in order[:100]:  # one epoch: every rig once
        table = builder(*rigs[i], IMAGE_HW)
        loader_built += 1
        fresh.splat(depth, context, rigs[i][0][None], rigs[i][1][None], IMAGE_HW, tables=[table])
    assert fresh.tables.misses == fresh.tables.hits == 0 and loader_built == 100
