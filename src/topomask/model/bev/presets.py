"""Named encoder sizes: ``paper`` (the paper's architecture) and ``tiny`` (trainable on a 2-core CPU).

``conf/bev/paper.yaml`` and ``conf/bev/resnet18.yaml`` (preset ``tiny``) are the Hydra form of these (a test checks
they agree).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from topomask.model.bev.encoder import BevEncoder
from topomask.model.bev.image_transform import ImagePreprocess
from topomask.raster.grid import BevGrid

#: AV2 ring cameras in AV2 order (``topomask.av2.RING_CAMERAS``; repeated so the model has no reader dependency).
RING_CAMERAS = (
    "ring_front_center", "ring_front_left", "ring_front_right", "ring_rear_left", "ring_rear_right",
    "ring_side_left", "ring_side_right",
)



def grid_for_range(
    x_m: Sequence[float],
    y_m: Sequence[float],
    rows: int = 200,
    cols: int = 104,
    z_bins: int = 20,
    z_m: Sequence[float] = (-10.0, 10.0),
) -> BevGrid:
    """A ``rows x cols`` grid over the perception range ``x_m`` (forward) x ``y_m`` (lateral), ego metres.

    The cell size is ``(x_max - x_min) / rows``; the columns span ``cols`` cells centred on ``y_m``, so they
    may add a lateral margin. The paper's grid is ``grid_for_range((-50, 50), (-25, 25))`` (0.5 m, y +-26 m:
    ``BevGrid.paper()``); the +-100 m range at the same cell counts is ``BevGrid.long_range()`` (1 m, y +-52 m).
    """
    (x_min, x_max), (y_min, y_max) = (float(v) for v in x_m), (float(v) for v in y_m)
    resolution = (x_max - x_min) / rows
    margin = (cols * resolution - (y_max - y_min)) / 2
    if margin < -1e-9:
        raise ValueError(f"{cols} columns of {resolution} m do not cover the lateral range {list(y_m)} m")
    return BevGrid(x_min=x_min, x_max=x_max, y_min=y_min - margin, y_max=y_max + margin, resolution=resolution,
                   z_min=float(z_m[0]), z_max=float(z_m[1]), z_bins=z_bins)


R50 = ((-50.0, 50.0), (-25.0, 25.0))
#: tiny grid: the +-50 x +-26 m extent at 1 m cells (100 x 52), 5 Z bins of 4 m (ground in the [-2, 2) m bin).
TINY_GRID = grid_for_range(*R50, rows=100, cols=52, z_bins=5)

PRESETS: dict[str, dict[str, Any]] = {
    # ImageNet-pretrained ResNet-50 (torchvision; pass weights=None offline) + FPN-256, the 1/8, 1/16 and 1/32
    # levels fused at 1/16 and lifted with 1 m depth bins from 1 m to past the grid corner (58 bins at +-50 m),
    # 64 camera channels per voxel on the 200 x 104 x 20 grid, C_BEV = 256. Stem + layer1 frozen and BatchNorm in
    # eval mode, as TopoNet trains its ResNet-50 (frozen_stages=1, norm_eval=True): batch 8 then fits one 80 GB GPU
    # (benchmarks/gpu_memory_model.py, docs/model.md "GPU memory").
    "paper": dict(
        grid=grid_for_range(*R50), backbone="resnet50", weights="imagenet", fpn_channels=256, lift_stride=16,
        depth_min=1.0, depth_step=1.0, depth_max=None, camera_channels=64, lidar_vfe_channels=16, lidar_channels=16,
        lidar_convs=2, bev_channels=256, collapse_kernel=1, frozen_stages=1, norm_eval=True,
    ),
    # Random-init ResNet-18 + FPN-64, the three levels fused and lifted at 1/8 (the synthetic 128 x 96 inputs
    # give 16 x 12 lift maps), 1 m depth bins (58 at +-50 m; 2 m bins leave 56 % of the cells without a single
    # lift sample, 1 m bins 35 %, see docs/bev-encoder.md), 16 camera channels on 100 x 52 x 5, a 3x3 collapse
    # conv that fills the remaining holes, C_BEV = 64.
    "tiny": dict(
        grid=TINY_GRID, backbone="resnet18", weights=None, fpn_channels=64, lift_stride=8, depth_min=1.0,
        depth_step=1.0, depth_max=None, camera_channels=16, lidar_vfe_channels=8, lidar_channels=8, lidar_convs=1,
        bev_channels=64, collapse_kernel=3,
    ),
}

#: image pre-processing per preset: the paper's on AV2 images; the synthetic world's 1/16-AV2 images kept
#: at their resolution; real AV2 / OpenLane-V2 images resized to the tiny preset's 128 x 96 inputs (the tiny
#: model on real data, on a CPU).
IMAGE_PREPROCESS = {
    "paper": ImagePreprocess.paper(),
    "tiny": ImagePreprocess.paper_scaled(source_factor=1 / 16, input_factor=1 / 16),
    "av2_tiny": ImagePreprocess.paper_scaled(source_factor=1.0, input_factor=1 / 16),
}


def build_encoder(
    preset: str, use_lidar: bool = False, camera_names: Sequence[str] = RING_CAMERAS, **overrides: Any
) -> BevEncoder:
    """A :class:`BevEncoder` of a named preset; ``overrides`` replace preset fields (e.g. ``weights=None`` to build
    the ``paper`` preset without downloading its ImageNet weights)."""
    if preset not in PRESETS:
        raise ValueError(f"unknown BEV encoder preset {preset!r}; choose one of {sorted(PRESETS)}")
    kwargs = {**PRESETS[preset], **overrides}
    return BevEncoder(camera_names=camera_names, use_lidar=use_lidar, **kwargs)
