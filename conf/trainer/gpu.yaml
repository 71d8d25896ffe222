# One GPU, bf16 mixed precision.
defaults:
  - cpu
  - _self_
accelerator: gpu
devices: 1
precision: bf16-mixed
max_steps: 24000
