# @package _global_
# The tiny recipe, the earlier preset (before the CPU recipe): the paper's layout and loss weights at CPU size,
# camera only, fp32, 200 steps. Kept to reproduce earlier numbers and as the speed baseline. Its parts are named
# after it (model=tiny_recipe, trainer=tiny_recipe); bev=resnet18 it shares with the CPU recipe.
defaults:
  - override /model: tiny_recipe
  - override /bev: resnet18
  - override /sensor: camera
  - override /trainer: tiny_recipe
