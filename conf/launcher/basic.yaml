# @package _global_
# Sequential local jobs (Hydra's basic launcher): the default.
defaults:
  - override /hydra/launcher: basic
