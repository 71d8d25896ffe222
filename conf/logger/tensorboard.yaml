# TensorBoard (pip install tensorboard); one version per attempt, TensorBoard merges them.
tensorboard:
  _target_: lightning.pytorch.loggers.TensorBoardLogger
  save_dir: null
  name: tensorboard
  default_hp_metric: false
