# TensorBoard (pip install -e '.[tracking]'): one folder per training (<job>/logs/tensorboard/train, continued by
# every attempt) and one per eval (<job>/logs/tensorboard/eval/<eval hash>; topomask.harness.tracking).
#   tensorboard --logdir runs/train
tensorboard:
  _target_: lightning.pytorch.loggers.TensorBoardLogger
  save_dir: null   # filled by the task: <job>/logs
  name: tensorboard
  default_hp_metric: false
