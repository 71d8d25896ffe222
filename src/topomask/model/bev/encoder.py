"""The multi-camera (+ LiDAR) BEV encoder of TopoMaskV3 (paper §3.1, §3.6; supplementary "LiDAR Fusion
Pipeline", "Implementation Details").

Pipeline (shapes for batch ``B``, ``N`` cameras, grid ``Z x H_bev x W_bev``):

1. ResNet-FPN on the ``B*N`` images -> PV features at strides 8, 16, 32.
2. Lift (multi-height-bin Lift-Splat, TopoMaskV2): the three PV levels resampled to ``lift_stride`` and
   concatenated (BEVDepth's multi-level fusion, :mod:`~topomask.model.bev.lift` says why), then a depth
   distribution over ``D`` bins and ``C_camera`` context channels per pixel.
3. Splat: BEVPoolv2-style pooling with per-rig cached index tables into ``F_voxelCam`` ``(B, C_camera, Z, H, W)``
   -- every Z bin is kept (LSS collapses Z to one bin).
4. LiDAR (``use_lidar``): ``F_voxelLidar`` ``(B, C_lidar, Z, H, W)`` on the same grid; concatenated along
   channels (voxel-space fusion).
5. Flatten Z x C -> ``(B, Z * C, H, W)``; a 2D conv + BN + ReLU -> ``F_BEV`` ``(B, C_BEV, H, W)``.
6. BEV neck -> ``[F_1, F_1/2, F_1/4]``, each ``C_BEV`` channels.

The BEV maps use the :class:`~topomask.raster.grid.BevGrid` layout: row 0 is the forward edge (``x_max``),
column 0 the left edge (``y_max``), so they line up pixel for pixel with the raster targets.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch
from torch import Tensor, nn

from topomask.model.bev.backbone import FPN_STRIDES, IMAGENET_MEAN, IMAGENET_STD, ResNetFPN
from topomask.model.bev.geometry import covering_depth_max, depth_bin_centres
from topomask.model.bev.image_transform import to_unit_float
from topomask.model.bev.lidar import LidarVoxelEncoder, validate_lidar_sweep
from topomask.model.bev.lift import DepthContextHead, fuse_pyramid
from topomask.model.bev.neck import BevNeck
from topomask.model.bev.voxel_pool import (
    PoolBackend,
    PoolingTable,
    PoolingTableBuilder,
    PoolingTableCache,
    build_pooling_table,
    calibration_key,
    voxel_pool,
)
from topomask.raster.grid import BevGrid


def encoder_depths(grid: BevGrid, depth_min: float, depth_step: float, depth_max: float | None) -> Tensor:
    """``(D,)`` depth-bin centres (metres) of a :class:`BevEncoder`; ``depth_max=None``: just past the grid's
    farthest corner."""
    if depth_max is None:
        depth_max = covering_depth_max(grid, depth_min, depth_step)
    return depth_bin_centres(depth_min, depth_max, depth_step)


@dataclass
class BevEncoderOutput:
    """Everything the encoder computes for one batch.

    Attributes:
        bev: ``[F_1 (B, C_BEV, H, W), F_1/2, F_1/4]``.
        camera_voxels: ``(B, C_camera, Z, H, W)``.
        lidar_voxels: ``(B, C_lidar, Z, H, W)`` or ``None`` without LiDAR.
        depth: ``(B, N, D, h, w)`` depth probabilities (for optional depth supervision).
        pv_features: ``{8, 16, 32}`` -> ``(B * N, C_fpn, H / s, W / s)`` (for the traffic-element branch).
    """

    bev: list[Tensor]
    camera_voxels: Tensor
    lidar_voxels: Tensor | None
    depth: Tensor
    pv_features: dict[int, Tensor]


class BevEncoder(nn.Module):
    """Multi-camera (+ LiDAR) BEV encoder.

    Args:
        grid: the voxel / BEV grid (paper: ``BevGrid.paper()``, 200 x 104 x 20).
        camera_names: the ``N`` cameras in input order (used in error messages).
        backbone: ``"resnet18" | "resnet34" | "resnet50"``.
        weights: backbone weights, ``None`` | ``"imagenet"`` | a local state_dict path (the ``paper`` preset
            defaults to ``"imagenet"``).
        fpn_channels: FPN width ``C_fpn``.
        lift_stride: stride (px) the three PV levels are fused to and the depth distribution is predicted at
            (8, 16 or 32; BEVDet / BEVDepth use 16).
        depth_min, depth_step: first depth-bin edge and bin size in metres (BEVDet: 1 and 1).
        depth_max: last depth-bin edge; ``None`` = just past the farthest grid corner
            (:func:`~topomask.model.bev.geometry.covering_depth_max`), so every range setting is covered.
        camera_channels: ``C_camera`` context channels per voxel.
        use_lidar: build the LiDAR branch (``sensor=camera_lidar``).
        lidar_vfe_channels, lidar_channels, lidar_convs: LiDAR encoder sizes (``C_lidar = lidar_channels``).
        bev_channels: ``C_BEV`` (paper: 256).
        collapse_kernel: kernel of the Z x C -> C_BEV conv (1 or 3).
        pool_backend: ``"csr"`` or ``"index_add"`` (see :mod:`topomask.model.bev.voxel_pool`).
        table_cache_size: pooling tables kept (LRU, one per rig + image size); 0 disables the cache.
        frozen_stages, norm_eval: the PV backbone's frozen stages and BatchNorm eval mode (:class:`ResNetFPN`;
            ``recipe=paper``: 1 and true, as TopoNet trains its ResNet-50).
    """

    def __init__(
        self,
        grid: BevGrid,
        camera_names: Sequence[str],
        backbone: str = "resnet50",
        weights: str | None = None,
        fpn_channels: int = 256,
        lift_stride: int = 16,
        depth_min: float = 1.0,
        depth_step: float = 1.0,
        depth_max: float | None = None,
        camera_channels: int = 64,
        use_lidar: bool = False,
        lidar_vfe_channels: int = 16,
        lidar_channels: int = 16,
        lidar_convs: int = 2,
        bev_channels: int = 256,
        collapse_kernel: int = 1,
        pool_backend: PoolBackend = "csr",
        table_cache_size: int = 64,
        frozen_stages: int = 0,
        norm_eval: bool = False,
    ) -> None:
        super().__init__()
        if lift_stride not in FPN_STRIDES:
            raise ValueError(f"lift_stride must be one of {FPN_STRIDES}, got {lift_stride}")
        if not camera_names:
            raise ValueError("BevEncoder needs at least one camera name")
        if grid.height % 4 or grid.width % 4:
            raise ValueError(f"BEV grid {grid.height} x {grid.width} must be divisible by 4 for the 1/4 scale")
        if collapse_kernel not in (1, 3):
            raise ValueError(f"collapse_kernel must be 1 or 3, got {collapse_kernel}")
        if pool_backend not in ("csr", "index_add"):
            raise ValueError(f"pool_backend must be 'csr' or 'index_add', got {pool_backend!r}")
        self.grid = grid
        self.camera_names = tuple(camera_names)
        self.lift_stride = lift_stride
        self.pool_backend = pool_backend
        self.use_lidar = use_lidar
        self.register_buffer("depths", encoder_depths(grid, depth_min, depth_step, depth_max), persistent=False)
        self.register_buffer("pixel_mean", torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("pixel_std", torch.tensor(IMAGENET_STD).view(1, 3, 1, 1), persistent=False)
        self.backbone = ResNetFPN(backbone, weights, fpn_channels, frozen_stages, norm_eval)
        self.lift = DepthContextHead(len(FPN_STRIDES) * fpn_channels, len(self.depths), camera_channels,
                                     mid_channels=fpn_channels)
        self.lidar = (
            LidarVoxelEncoder(grid, lidar_vfe_channels, lidar_channels, lidar_convs) if use_lidar else None
        )
        fused = camera_channels + (lidar_channels if use_lidar else 0)
        self.collapse = nn.Sequential(
            nn.Conv2d(fused * grid.z_bins, bev_channels, collapse_kernel, padding=collapse_kernel // 2, bias=False),
            nn.BatchNorm2d(bev_channels),
            nn.ReLU(inplace=True),
        )
        self.neck = BevNeck(bev_channels)
        self.tables = PoolingTableCache(table_cache_size)

    @property
    def num_depth_bins(self) -> int:
        return len(self.depths)

    def table_builder(self) -> PoolingTableBuilder:
        """What a DataLoader needs to build this encoder's pooling tables on the host (``data.pooling_tables:
        loader``)."""
        return PoolingTableBuilder(self.depths.detach().cpu(), self.grid, self.lift_stride)

    def _validate(self, images: Tensor, intrinsics: Tensor, cam_to_ego: Tensor, lidar: Sequence[Tensor] | None):
        n = len(self.camera_names)
        if images.dim() != 5 or images.shape[1] != n or images.shape[2] != 3:
            raise ValueError(f"images must be (B, {n}, 3, H, W) for cameras {list(self.camera_names)}, "
                             f"got {tuple(images.shape)}")
        b, height, width = images.shape[0], images.shape[3], images.shape[4]
        if height % 32 or width % 32:
            raise ValueError(f"image size {height} x {width} must be a multiple of 32 px (use ImagePreprocess)")
        for tensor, shape, name in ((intrinsics, (3, 3), "intrinsics"), (cam_to_ego, (4, 4), "cam_to_ego")):
            if tuple(tensor.shape) != (b, n, *shape):
                raise ValueError(f"{name} must be (B, N, {shape[0]}, {shape[1]}) = {(b, n, *shape)}, "
                                 f"got {tuple(tensor.shape)}")
            finite = torch.isfinite(tensor).flatten(2).all(-1)
            if not finite.all():
                bad_b, bad_n = (int(i) for i in torch.nonzero(~finite)[0])
                raise ValueError(f"batch sample {bad_b}, camera {self.camera_names[bad_n]!r}: {name} is missing "
                                 "or non-finite")
        singular = torch.linalg.det(intrinsics.detach().double()).abs() < 1e-9
        if singular.any():
            bad_b, bad_n = (int(i) for i in torch.nonzero(singular)[0])
            raise ValueError(f"batch sample {bad_b}, camera {self.camera_names[bad_n]!r}: intrinsics is singular "
                             "(an all-zero placeholder for a missing calibration?)")
        if self.use_lidar:
            if lidar is None:
                raise ValueError("this encoder fuses LiDAR (sensor=camera_lidar) but no LiDAR sweeps were given")
            if len(lidar) != b:
                raise ValueError(f"got {len(lidar)} LiDAR sweeps for a batch of {b}")
            for i, sweep in enumerate(lidar):
                validate_lidar_sweep(sweep, f"batch sample {i}")
        elif lidar is not None:
            raise ValueError("LiDAR sweeps were given to a camera-only encoder (sensor=camera); build it with "
                             "use_lidar=True to fuse them")

    def lift_input(self, pv: dict[int, Tensor]) -> Tensor:
        """The depth head's input: the PV pyramid ``{8, 16, 32} -> (B*N, C_fpn, H / s, W / s)`` fused to
        ``lift_stride``: ``(B*N, 3 C_fpn, H / lift_stride, W / lift_stride)`` (see
        :func:`~topomask.model.bev.lift.fuse_pyramid`)."""
        return fuse_pyramid(pv, self.lift_stride)

    def pooling_table(
        self, intrinsics: Tensor, cam_to_ego: Tensor, image_hw: tuple[int, int], feature_hw: tuple[int, int],
        rig: str | None = None,
    ) -> PoolingTable:
        """The cached (or freshly built) pooling table of one sample's rig, ``(N, 3, 3)`` / ``(N, 4, 4)``; ``rig``:
        its :func:`~topomask.model.bev.voxel_pool.rig_digest` when the loader computed it."""
        key = calibration_key(intrinsics, cam_to_ego, image_hw, feature_hw, rig)
        return self.tables.get(
            key,
            lambda: build_pooling_table(intrinsics.detach(), cam_to_ego.detach(), image_hw, feature_hw,
                                        self.depths, self.grid),
        )

    def splat(self, depth: Tensor, context: Tensor, intrinsics: Tensor, cam_to_ego: Tensor,
              image_hw: tuple[int, int], rigs: Sequence[str] | None = None,
              tables: Sequence[PoolingTable] | None = None) -> Tensor:
        """Pool ``depth (B, N, D, h, w)`` x ``context (B, N, C, h, w)`` into ``(B, C, Z, H_bev, W_bev)``; ``rigs``:
        the samples' rig digests, when the loader computed them; ``tables``: their pooling tables, when the loader
        built them (the cache is then not used)."""
        b, h, w = depth.shape[0], depth.shape[3], depth.shape[4]
        c = context.shape[2]
        grid = self.grid
        pooled = []
        for i in range(b):
            table = (tables[i] if tables is not None
                     else self.pooling_table(intrinsics[i], cam_to_ego[i], image_hw, (h, w), rigs[i] if rigs else None))
            depth_flat = depth[i].permute(0, 2, 3, 1).reshape(-1)  # (N*h*w*D,): index m*D + d
            feat_flat = context[i].permute(0, 2, 3, 1).reshape(-1, c)  # (N*h*w, C): index m
            pooled.append(voxel_pool(depth_flat, feat_flat, table, self.pool_backend))
        voxels = torch.stack(pooled).view(b, grid.z_bins, grid.height, grid.width, c)
        return voxels.permute(0, 4, 1, 2, 3)

    def forward_features(
        self, images: Tensor, intrinsics: Tensor, cam_to_ego: Tensor, lidar: Sequence[Tensor] | None = None,
        rigs: Sequence[str] | None = None, tables: Sequence[PoolingTable] | None = None,
    ) -> BevEncoderOutput:
        """Run the encoder and return every intermediate (see :class:`BevEncoderOutput`).

        Args:
            images: ``(B, N, 3, H, W)`` RGB, ``uint8`` as the loaders ship it or float in ``[0, 1]``
                (:func:`~topomask.model.bev.image_transform.to_unit_float`; ImageNet normalisation happens here);
                ``H``, ``W`` multiples of 32 (see :class:`~topomask.model.bev.image_transform.ImagePreprocess`).
            intrinsics: ``(B, N, 3, 3)`` network-input intrinsics (pixels).
            cam_to_ego: ``(B, N, 4, 4)`` camera -> ego (metres).
            lidar: ``B`` sweeps ``(P_b, 4)`` ``[x, y, z, intensity]`` in the ego frame, or ``None``
                (required iff ``use_lidar``).
            rigs: ``B`` rig digests (``batch["rigs"]``, computed on the host by the loader), or ``None`` to compute
                them here (a device-to-host copy per sample on a GPU).
            tables: ``B`` pooling tables built by the loader (:meth:`table_builder`), or ``None`` for the cache.
        """
        self._validate(images, intrinsics, cam_to_ego, lidar)
        b, n, _, height, width = images.shape
        flat = (to_unit_float(images.flatten(0, 1)) - self.pixel_mean) / self.pixel_std
        pv = self.backbone(flat)
        depth, context = self.lift(self.lift_input(pv))
        h, w = depth.shape[-2:]
        depth = depth.view(b, n, -1, h, w)
        context = context.view(b, n, -1, h, w)
        camera_voxels = self.splat(depth, context, intrinsics, cam_to_ego, (height, width), rigs, tables)
        lidar_voxels = self.lidar(lidar) if self.lidar is not None else None
        fused = camera_voxels if lidar_voxels is None else torch.cat([camera_voxels, lidar_voxels.to(camera_voxels)], 1)
        bev = self.collapse(fused.flatten(1, 2))  # (B, C * Z, H, W), channel-major
        return BevEncoderOutput(self.neck(bev), camera_voxels, lidar_voxels, depth, pv)

    def forward(
        self, images: Tensor, intrinsics: Tensor, cam_to_ego: Tensor, lidar: Sequence[Tensor] | None = None,
        rigs: Sequence[str] | None = None, tables: Sequence[PoolingTable] | None = None,
    ) -> list[Tensor]:
        """BEV maps ``[(B, C_BEV, H, W), (B, C_BEV, H/2, W/2), (B, C_BEV, H/4, W/4)]``; see
        :meth:`forward_features` for the arguments."""
        return self.forward_features(images, intrinsics, cam_to_ego, lidar, rigs, tables).bev
