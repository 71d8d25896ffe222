# @package _global_
# The CPU recipe (the default: conf/run.yaml lists its choices): what learns most per CPU-minute on a 2-core machine on the embedded
# synthetic world (docs/model.md, "CPU recipe", and its learning curves). One choice selects every part:
#   model=cpu_recipe (40 queries, full-rate backbone, offset / height weights 2 / 5, 2 px targets at 1 m cells)
#   bev=resnet18 (ResNet-18 + FPN-64 at the synthetic 128 x 96 images, 100 x 52 x 5 grid)
#   sensor=camera_lidar (the LiDAR sees the paint at 2.2x the road intensity; cameras at 1/16 AV2
#              resolution show it only within ~12 m)
#   trainer=cpu_recipe (fp32 on every machine, bf16 on request; the step count of the main job's budget)
# Any single group can still be overridden (`sensor=camera`); `recipe=tiny` is the earlier tiny preset and
# `recipe=paper` the paper's configuration on one GPU.
defaults:
  - override /model: cpu_recipe
  - override /bev: resnet18
  - override /sensor: camera_lidar
  - override /trainer: cpu_recipe
