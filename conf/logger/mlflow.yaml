# MLflow (pip install mlflow). Parameters are logged as a flattened, filtered dict (MLflow limits
# value length, Lightning#5892) and the resolved config is uploaded as an artifact.
mlflow:
  _target_: lightning.pytorch.loggers.MLFlowLogger
  experiment_name: topomask
  run_name: null       # filled by the task: <train hash>
  tracking_uri: ${oc.env:MLFLOW_TRACKING_URI,file:${paths.runs_dir}/mlruns}
