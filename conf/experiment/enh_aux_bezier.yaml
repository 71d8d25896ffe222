# @package _global_
# Mask-head enhancements, row 2: + auxiliary Bezier regression head (still MA attention, MM matcher).
defaults:
  - override /attention: ma
  - override /matcher: mm
  - override /heads: default
