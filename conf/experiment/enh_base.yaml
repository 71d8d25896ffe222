# @package _global_
# Mask-head enhancements, row 1: the base mask head (masked attention, mask matcher, no Bezier head).
defaults:
  - override /attention: ma
  - override /matcher: mm
  - override /heads: base
  - override /output: mask
