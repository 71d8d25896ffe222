# @package _global_
# Mask-head enhancements, row 4: + BDA (Bezier deformable attention instead of MA): the full model.
defaults:
  - override /attention: bda
  - override /matcher: ml1m
  - override /heads: default
