# Callbacks built for training (topomask.harness.lightning_setup). Checkpoint folders (`dirpath`)
# are pinned by the task to <job>/checkpoints so `last.ckpt` is found again after a kill.
# Exact resume (docs/harness.md): the global torch / numpy / Python RNG states travel with every checkpoint,
# and one written inside a step holds that step's starting state (the loader's position in the epoch travels
# through topomask.lit.datamodule.ResumableDataLoader).
exact_resume:
  _target_: topomask.lit.resume.ExactResumeCallback
model_checkpoint:
  _target_: lightning.pytorch.callbacks.ModelCheckpoint
  dirpath: null            # pinned by the task
  filename: "step_{step:07d}"
  save_last: true          # a real file, not a link (Lightning#19191, #21110)
  # overwrite last.ckpt: with the counter on, a rerun whose checkpoint came from on_exception (no periodic save
  # before it) writes last-v1.ckpt instead, and a later rerun resumes from the stale last.ckpt
  enable_version_counter: false
  save_top_k: 0
  every_n_train_steps: ${checkpoint_every_n_steps}
  train_time_interval: ${checkpoint_every_minutes}   # minutes (a timedelta once built; build_callbacks)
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
