# Lightning Trainer of the CPU recipe (recipe=cpu): bf16-mixed autocast on CPU (this machine's AMX runs
# bf16 convolutions several times faster than fp32; the recipe step is 0.71x as long, docs/model.md), and the
# number of steps that fits the main job's 15-minute budget on 2 cores with the world included.
defaults:
  - cpu
  - _self_
precision: bf16-mixed
max_steps: 1500
