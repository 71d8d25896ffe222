# @package _global_
# SLURM through submitit: one SLURM task per GPU (tasks_per_node = trainer.devices), so DDP jobs
# start one process per GPU and Lightning attaches via SLURMEnvironment. Preempted jobs are
# requeued by submitit with the same overrides into the same job folder and resume from last.ckpt.
defaults:
  - override /hydra/launcher: submitit_slurm
  - override /callbacks: batch
hydra:
  launcher:
    submitit_folder: ${hydra.sweep.dir}/.submitit/%j
    timeout_min: 1440
    nodes: ${trainer.num_nodes}
    tasks_per_node: ${trainer.devices}
    gpus_per_node: ${trainer.devices}
    cpus_per_task: 8
    mem_gb: 64
    partition: null
    signal_delay_s: 120
    max_num_timeout: 3
    array_parallelism: 64
    setup: null
