# @package _global_
# Mask-head enhancements, row 3: + ML1M (mask-L1 mix matcher instead of MM), MA attention.
defaults:
  - override /attention: ma
  - override /matcher: ml1m
  - override /heads: default
