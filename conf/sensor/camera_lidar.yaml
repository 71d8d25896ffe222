# Seven AV2 ring cameras + the LiDAR sweep, fused in voxel space (supplementary "LiDAR Fusion Pipeline").
# Read by the BEV encoder config (conf/bev/*.yaml): camera order = image order in a batch.
name: camera_lidar
use_lidar: true
cameras: [ring_front_center, ring_front_left, ring_front_right, ring_rear_left, ring_rear_right,
          ring_side_left, ring_side_right]
