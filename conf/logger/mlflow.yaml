# MLflow (pip install -e '.[tracking]'): one run per training, continued by every attempt, and one nested run per
# eval (topomask.harness.tracking). The store is MLflow's recommended SQLite backend under the runs folder, with the
# artifacts beside it; MLFLOW_TRACKING_URI points elsewhere (a tracking server shared by a cluster's jobs).
#   mlflow ui --backend-store-uri sqlite:///runs/mlflow.db
mlflow:
  _target_: lightning.pytorch.loggers.MLFlowLogger
  experiment_name: topomask
  run_name: null       # filled by the task: <train hash>
  tracking_uri: ${oc.env:MLFLOW_TRACKING_URI,sqlite:///${paths.runs_dir}/mlflow.db}
  artifact_location: ${paths.runs_dir}/mlartifacts
