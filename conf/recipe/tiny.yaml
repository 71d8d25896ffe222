# @package _global_
# The earlier tiny preset (before the CPU recipe): the paper's layout and loss weights at CPU size,
# camera only, fp32, 200 steps. Kept to reproduce earlier numbers and as the speed baseline.
defaults:
  - override /model: tiny
  - override /bev: tiny
  - override /sensor: camera
  - override /trainer: cpu
