# @package _global_
# Parallel local jobs. Select on the command line (`launcher=joblib`), never inside a swept config
# (hydra#2946). On GPUs give each job its own device (hydra.job.env_set CUDA_VISIBLE_DEVICES).
defaults:
  - override /hydra/launcher: joblib
  - override /callbacks: batch
hydra:
  launcher:
    n_jobs: 2
    backend: loky
    # cap BLAS / OpenMP threads per job with extras.torch_threads (plugin 1.2 has no inner_max_num_threads)
extras:
  torch_threads: 1
