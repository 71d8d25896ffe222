# BEV encoder small enough to train on a 2-core CPU, shared by recipe=cpu and recipe=tiny (so named for its backbone,
# not after either recipe): random-init ResNet-18 + FPN-64, its three levels fused and lifted at 1/8 with 1 m depth
# bins and 16 channels per voxel on a 100 x 52 x 5 grid (1 m cells at r50), 3x3 collapse conv, C_BEV = 64.
# Network inputs: the synthetic world's 1/16-AV2 images, ImagePreprocess.paper_scaled(1/16, 1/16) (128 x 96).
# Mirrors the Python preset topomask.model.bev.presets.PRESETS["tiny"] (tests/model/bev/test_bev_configs.py checks
# they agree).
# The grid follows the `range` group (same cell counts: r100 doubles the cell size); cameras and the LiDAR
# switch come from the `sensor` group (camera | camera_lidar).
_target_: topomask.model.bev.BevEncoder
grid:
  _target_: topomask.model.bev.presets.grid_for_range
  x_m: ${oc.select:range.x_m,[-50.0,50.0]}
  y_m: ${oc.select:range.y_m,[-25.0,25.0]}
  rows: 100
  cols: 52
  z_bins: 5
  z_m: [-10.0, 10.0]
camera_names: ${sensor.cameras}
use_lidar: ${sensor.use_lidar}
backbone: resnet18
weights: null          # null | imagenet (torchvision download) | /path/to/resnet_state_dict.pth
fpn_channels: 64
lift_stride: 8
depth_min: 1.0
depth_step: 1.0
depth_max: null        # null = just past the farthest grid corner
camera_channels: 16
lidar_vfe_channels: 8
lidar_channels: 8
lidar_convs: 1
bev_channels: 64
collapse_kernel: 3
pool_backend: csr      # csr | index_add
table_cache_size: 64
