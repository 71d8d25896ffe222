# BEV encoder at the paper's size: ImageNet-pretrained ResNet-50 + FPN-256, its 1/8, 1/16 and 1/32 levels fused
# at 1/16 into multi-height-bin Lift-Splat (1 m depth bins, 64 channels per voxel) on the 200 x 104 x 20 grid,
# C_BEV = 256 (supplementary "Architecture Hyperparameters"). Offline: bev.weights=/path/to/resnet50_state_dict.pth,
# or bev.weights=null for random weights.
# Network inputs: ImagePreprocess.paper() (0.5x, top crops 178 / 19 px, 1024 x 736).
# Mirrors topomask.model.bev.presets.PRESETS["paper"] (tests/model/bev/test_bev_configs.py checks they agree).
# The grid follows the `range` group (same cell counts: r100 doubles the cell size); cameras and the LiDAR
# switch come from the `sensor` group (camera | camera_lidar).
_target_: topomask.model.bev.BevEncoder
grid:
  _target_: topomask.model.bev.presets.grid_for_range
  x_m: ${oc.select:range.x_m,[-50.0,50.0]}
  y_m: ${oc.select:range.y_m,[-25.0,25.0]}
  rows: 200
  cols: 104
  z_bins: 20
  z_m: [-10.0, 10.0]
camera_names: ${sensor.cameras}
use_lidar: ${sensor.use_lidar}
backbone: resnet50
weights: imagenet      # imagenet (torchvision; $TORCH_HOME/hub/checkpoints) | /path/to/state_dict.pth | null
fpn_channels: 256
lift_stride: 16
depth_min: 1.0
depth_step: 1.0
depth_max: null        # null = just past the farthest grid corner
camera_channels: 64
lidar_vfe_channels: 16
lidar_channels: 16
lidar_convs: 2
bev_channels: 256
collapse_kernel: 1
frozen_stages: 1       # stem + layer1 frozen, as TopoNet (mmdet frozen_stages=1): batch 8 fits one 80 GB GPU
norm_eval: true        # the trunk's BatchNorm in eval mode with frozen affine parameters (TopoNet's norm_eval=True)
pool_backend: csr      # csr | index_add
table_cache_size: 64
