# Lightning Trainer of the CPU recipe (recipe=cpu): bf16-mixed autocast where the CPU has bf16 matrix units
# (Intel AMX / AVX512-BF16: bf16 convolutions run several times faster than fp32; the recipe step is 0.71x as
# long, docs/model.md), fp32 where it has none (there a bf16 step took 8x as long as an fp32 one), as
# topomask.harness.resolvers.cpu_precision reads /proc/cpuinfo; and the number of steps that fits the main job's
# 15-minute budget on 2 AMX cores with the world included. The precision is a training key: runs made in bf16 and
# in fp32 never share a record. Pin it with trainer.precision=bf16-mixed | 32-true.
defaults:
  - cpu
  - _self_
precision: ${topomask_cpu_precision:}
max_steps: 1500
