# Camera-only input: the seven AV2 ring cameras.
# Read by the BEV encoder config (conf/bev/*.yaml): camera order = image order in a batch.
name: camera
use_lidar: false
cameras: [ring_front_center, ring_front_left, ring_front_right, ring_rear_left, ring_rear_right,
          ring_side_left, ring_side_right]
