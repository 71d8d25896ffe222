# Callbacks built for training (topomask.harness.lightning_setup). The ModelCheckpoint dirpath is
# pinned by the task to <job>/checkpoints so `last.ckpt` is found again after a kill.
model_checkpoint:
  _target_: lightning.pytorch.callbacks.ModelCheckpoint
  filename: "step_{step:07d}"
  save_last: true          # a real file, not a link (Lightning#19191, #21110)
  save_top_k: 0
  every_n_train_steps: ${checkpoint_every_n_steps}
  auto_insert_metric_name: false
progress_bar:
  _target_: lightning.pytorch.callbacks.TQDMProgressBar
  refresh_rate: 1
