# CSV metrics per attempt (<job>/logs/csv/attempt_<n>/metrics.csv): a fresh version per attempt,
# because CSVLogger deletes metrics.csv in a reused folder (rf-detr#1321). Tables are built from
# final_metrics.json, never from logger files.
csv:
  _target_: lightning.pytorch.loggers.CSVLogger
  save_dir: null   # filled by the task: <job>/logs
  name: csv
