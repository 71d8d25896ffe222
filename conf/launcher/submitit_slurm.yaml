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
    cpus_per_task: ${topomask_add:${data.num_workers},2}   # the workers, the rank's own thread and its pin-memory thread
    mem_gb: ${topomask_slurm_mem_gb:${trainer.devices},${data.num_workers},${slurm_memory}}
    partition: null
    signal_delay_s: 120
    max_num_timeout: 3
    array_parallelism: 64
    setup: null
# Host memory of one rank (GiB), measured at recipe=paper with benchmarks/rank_memory.py (docs/cluster.md, "Memory and
# CPUs per node"); mem_gb = margin x (ranks x (rank + workers x worker + collection + cuda_context) + eval)
slurm_memory:
  rank_gib: 2.3            # the rank process with the paper model (TE on) built on the host, before workers: measured
  worker_gib: 0.55         # each DataLoader worker, its batches and pooling tables in /dev/shm included (PSS): measured
  collection_gib: 1.0      # the frame collections a rank holds: Subset A's ~22k train frames x 35 kB, plus val
  cuda_context_gib: 2.0    # a CUDA context's host memory: not measured (no GPU yet), a budget
  eval_gib: 3.0            # rank 0's evaluation, streamed raw cache + predictions: 2.4 measured at 10,000 frames
  margin: 1.25
