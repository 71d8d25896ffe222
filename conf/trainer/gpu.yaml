# One GPU, bf16 mixed precision, 24 epochs (recipe=paper's trainer): the paper (Supplementary "Implementation
# Details") gives no training length; TopoNet and TopoMLP train OpenLane-V2 Subset-A for 24 epochs (EpochBasedRunner,
# max_epochs=24). The poly decay runs over the real total, trainer.estimated_stepping_batches
# = 24 x batches per epoch (Subset-A at batch 8: about 2,800 steps per epoch, 24,000 steps were 8.5 epochs).
_target_: lightning.pytorch.Trainer
accelerator: gpu
devices: 1
num_nodes: 1
strategy: auto
precision: bf16-mixed
max_steps: -1
max_epochs: 24
gradient_clip_val: 35.0  # the paper's gradient clip
check_val_every_n_epoch: null
val_check_interval: null
limit_val_batches: 0     # validation is the harness's own evaluation after fit
num_sanity_val_steps: 0
deterministic: false     # grid_sample has no deterministic CUDA backward (pytorch#68959); seeds instead
benchmark: false
log_every_n_steps: 10
enable_progress_bar: true
enable_model_summary: false
