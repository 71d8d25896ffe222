# For batch launchers (SLURM, joblib): no redrawing progress bar, log lines instead.
defaults:
  - default
  - _self_
progress_bar: null
