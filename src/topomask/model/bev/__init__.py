"""Multi-camera (+ LiDAR) BEV encoder: ResNet-FPN, multi-height-bin Lift-Splat with BEVPoolv2-style pooling,
a pure-PyTorch LiDAR voxel encoder, voxel-space fusion and a three-scale BEV neck."""

from topomask.model.bev.backbone import BackboneWeightsError, ResNetFPN, load_resnet
from topomask.model.bev.encoder import BevEncoder, BevEncoderOutput
from topomask.model.bev.image_transform import ImagePreprocess
from topomask.model.bev.lidar import LidarVoxelEncoder, validate_lidar_sweep, voxelize_points
from topomask.model.bev.neck import BevNeck
from topomask.model.bev.presets import IMAGE_PREPROCESS, PRESETS, RING_CAMERAS, build_encoder
from topomask.model.bev.rig import CameraRig, rig_from_calibration, rig_from_frame
from topomask.model.bev.voxel_pool import (
    PoolingTable,
    PoolingTableBuilder,
    PoolingTableCache,
    build_pooling_table,
    calibration_key,
    naive_voxel_pool,
    rig_digest,
    voxel_pool,
)

__all__ = [
    "IMAGE_PREPROCESS",
    "PRESETS",
    "RING_CAMERAS",
    "BackboneWeightsError",
    "BevEncoder",
    "BevEncoderOutput",
    "BevNeck",
    "CameraRig",
    "ImagePreprocess",
    "LidarVoxelEncoder",
    "PoolingTable",
    "PoolingTableBuilder",
    "PoolingTableCache",
    "ResNetFPN",
    "build_encoder",
    "build_pooling_table",
    "calibration_key",
    "load_resnet",
    "naive_voxel_pool",
    "rig_digest",
    "rig_from_calibration",
    "rig_from_frame",
    "validate_lidar_sweep",
    "voxel_pool",
    "voxelize_points",
]
