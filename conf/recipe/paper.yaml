# @package _global_
# The paper's configuration (supplementary "Implementation Details") on one GPU: ResNet-50 BEV encoder,
# 200 queries, 10 decoder layers, camera only, bf16-mixed, 24,000 steps. Real data: data=openlane_v2.
defaults:
  - override /model: paper
  - override /bev: paper
  - override /sensor: camera
  - override /trainer: gpu
