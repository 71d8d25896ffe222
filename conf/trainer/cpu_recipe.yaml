# Lightning Trainer of the CPU recipe (recipe=cpu), the one a bare `python -m topomask.run` uses: trainer=tiny_recipe's
# keys with fp32 on every machine, so that one command trains the same kind of kernels everywhere (a bf16 step takes
# 8x as long as an fp32 one on a CPU without bf16 units; on one with them bf16 buys little:
# docs/measurements/cpu-precision.md), and the number of steps that fits the main job's budget on 2 cores with the
# world included. The precision is a training key: runs made in bf16 and in fp32 never share a record. Choose bf16
# with trainer.precision=bf16-mixed.
defaults:
  - tiny_recipe
  - _self_
precision: 32-true
max_steps: 1500
