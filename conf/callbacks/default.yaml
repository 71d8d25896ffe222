# Callbacks built for training (topomask.harness.lightning_setup). Checkpoint folders (`dirpath`)
# are pinned by the task to <job>/checkpoints so `last.ckpt` is found again after a kill.
model_checkpoint:
  _target_: lightning.pytorch.callbacks.ModelCheckpoint
  dirpath: null            # pinned by the task
  filename: "step_{step:07d}"
  save_last: true          # a real file, not a link (Lightning#19191, #21110)
  save_top_k: 0
  every_n_train_steps: ${checkpoint_every_n_steps}
  auto_insert_metric_name: false
# On SIGTERM (preemption, `kill`), Ctrl-C or an exception inside fit, save last.ckpt before exiting,
# so the rerun resumes from the step reached rather than from the last periodic checkpoint.
on_exception:
  _target_: lightning.pytorch.callbacks.OnExceptionCheckpoint
  dirpath: null            # pinned by the task
  filename: last
progress_bar:
  _target_: lightning.pytorch.callbacks.TQDMProgressBar
  refresh_rate: 1
