# @package _global_
# Parallel local jobs. Select on the command line (`launcher=joblib`), never inside a swept config
# (hydra#2946). Each job caps its BLAS/OpenMP threads; on GPUs give each job its own device.
defaults:
  - override /hydra/launcher: joblib
  - override /callbacks: batch
hydra:
  launcher:
    n_jobs: 2
    backend: loky
    inner_max_num_threads: 1
