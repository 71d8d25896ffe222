# Lightning Trainer of the tiny recipe (recipe=tiny): CPU, fp32, 200 steps (the tiny preset trains within minutes on
# 2 cores). Not the default: a bare run uses the CPU recipe's trainer=cpu_recipe, which is this one at 1500 steps.
_target_: lightning.pytorch.Trainer
accelerator: cpu
devices: 1
num_nodes: 1
strategy: auto
precision: 32-true
max_steps: 200          # world + GT + 200 tiny steps + evaluation within 15 min on 2 cores
max_epochs: -1
gradient_clip_val: 35.0
check_val_every_n_epoch: null
val_check_interval: null
limit_val_batches: 0     # validation is the harness's own evaluation after fit
num_sanity_val_steps: 0
deterministic: false     # grid_sample has no deterministic CUDA backward (pytorch#68959); seeds instead
benchmark: false
log_every_n_steps: 10
enable_progress_bar: true
enable_model_summary: false
