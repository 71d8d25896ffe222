"""Experiment trackers beside the records: TensorBoard and MLflow runs that carry the records' numbers.

The records (``final_metrics.json``) stay the source of truth and feed every table; the trackers are where a run is
watched and compared. ``logger=tensorboard``, ``logger=mlflow`` or both (``logger=[csv,mlflow,tensorboard]``) give,
under the same names as the records:

* **one run per training**, whatever the number of attempts. MLflow: the run id is kept in
  ``<job>/logs/mlflow_run.json`` and every later attempt (a resume after a kill) continues that run. TensorBoard:
  one folder, ``<job>/logs/tensorboard/train``, each attempt adding an event file, its steps continuing from the
  checkpoint's global step. The steps an attempt re-runs after the last checkpoint are logged again at the same step
  numbers: MLflow keeps both values in the metric's history, TensorBoard draws both points. The run holds the
  training curves (each loss term, the learning rate of each parameter group), the resolved config flattened as
  parameters, the overrides as ``override/<key>`` parameters (the axes a sweep varies), the training hash, and once
  the job ends its record's metrics (``mask/v1.1/DET_l``, baselines included) and the record's path;
* **one run per eval**, nested under its training's run (MLflow: a child run, ``mlflow.parentRunId``; TensorBoard:
  ``<job>/logs/tensorboard/eval/<eval hash>``), with the eval's switches (``decode``, ``topology``, ``output``) as
  parameters, so a τ or post-processing table's evals line up in the compare view. An eval logged again (its
  record rewritten) updates its run, found by its hash; it never makes a second;
* **one run per reported sweep** (``python -m topomask.report sweeps=<name> ... logger=mlflow``), named
  ``sweep:<name>``, holding the report files (CSV, LaTeX, Markdown, PNG) as artifacts; TensorBoard gets the Markdown
  table as a text summary under ``<runs>/tensorboard_sweeps/<name>``.

Only rank 0 logs (Lightning's loggers are rank-zero; every function here returns at once elsewhere). MLflow's store
is its recommended SQLite backend, ``<runs>/mlflow.db`` with artifacts in ``<runs>/mlartifacts``
(``MLFLOW_TRACKING_URI`` points elsewhere, e.g. a tracking server shared by a cluster's jobs).
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

from topomask.io import write_json_atomic

MLFLOW_RUN_FILE = "mlflow_run.json"
TENSORBOARD = "lightning.pytorch.loggers.TensorBoardLogger"
MLFLOW = "lightning.pytorch.loggers.MLFlowLogger"
TRACKER_TARGETS = (TENSORBOARD, MLFLOW)
EVAL_HASH_TAG = "topomask.eval_hash"
TRAIN_HASH_TAG = "topomask.train_hash"
SWEEP_TAG = "topomask.sweep"
PARENT_TAG = "mlflow.parentRunId"
RUN_NAME_TAG = "mlflow.runName"
PARAM_CHARS = 250  # values are cut to this length (MLflow limits a parameter's length, Lightning#5892)


def rank_zero() -> bool:
    """Whether this process is rank 0 (:func:`topomask.harness.tasks.global_rank`; imported here, as ``tasks``
    imports this module)."""
    from topomask.harness.tasks import global_rank

    return global_rank() == 0


def tracker_nodes(cfg: DictConfig) -> dict[str, DictConfig]:
    """``{"tensorboard" | "mlflow": logger node}`` of the trackers among ``cfg.logger``'s entries."""
    found = {}
    for node in (cfg.get("logger") or {}).values():
        target = node.get("_target_") if node is not None else None
        if target == TENSORBOARD:
            found["tensorboard"] = node
        elif target == MLFLOW:
            found["mlflow"] = node
    return found


def flat_metrics(metrics: Mapping[str, Any]) -> dict[str, float]:
    """A record's ``metrics[output][mode][name]`` as ``{"output/mode/name": value}`` (numbers only)."""
    flat = {}
    for output, modes in metrics.items():
        for mode, values in (modes or {}).items():
            for name, value in (values or {}).items():
                if isinstance(value, (int, float)) and not isinstance(value, bool):
                    flat[f"{output}/{mode}/{name}"] = float(value)
    return flat


def flat_params(node: Any, prefix: str = "") -> dict[str, Any]:
    """A nested container as ``{"a.b.c": value}``; lists, dicts and strings cut to :data:`PARAM_CHARS`."""
    if isinstance(node, Mapping):
        out: dict[str, Any] = {}
        for key, value in node.items():
            out.update(flat_params(value, f"{prefix}{key}."))
        return out
    value = str(node)[:PARAM_CHARS] if isinstance(node, (list, tuple, str)) else node
    return {prefix[:-1]: value}


def override_params(overrides: Sequence[str]) -> dict[str, str]:
    """``key=value`` overrides as ``{"override/key": value}`` (``+`` / ``~`` prefixes dropped)."""
    params = {}
    for override in overrides:
        key, sep, value = override.partition("=")
        if sep:
            params[f"override/{key.lstrip('+~')}"] = value[:PARAM_CHARS]
    return params


# ------------------------------------------------------------------ training loggers


def training_logger_kwargs(node: DictConfig, job_dir: Path, attempt: int, run_name: str) -> dict[str, Any]:
    """The per-job arguments of the logger ``node``: CSV gets a folder per attempt (``attempt_<n>``: CSVLogger deletes
    ``metrics.csv`` in a reused one), TensorBoard one folder for all attempts, MLflow the run of an earlier attempt
    when ``<job>/logs/mlflow_run.json`` names one that the store still has."""
    kwargs: dict[str, Any] = {}
    if "save_dir" in node:
        kwargs["save_dir"] = str(job_dir / "logs")
        kwargs["version"] = "train" if node.get("_target_") == TENSORBOARD else f"attempt_{attempt}"
    if "run_name" in node:
        kwargs["run_name"] = run_name
    if node.get("_target_") == MLFLOW:
        kwargs["tags"] = {TRAIN_HASH_TAG: job_dir.name}
        known = _known_mlflow_run(job_dir, str(node.tracking_uri))
        if known is not None:
            kwargs["run_id"] = known
    return kwargs


def _known_mlflow_run(job_dir: Path, tracking_uri: str) -> str | None:
    """The run id an earlier attempt of ``job_dir`` logged to ``tracking_uri``, if that store still has it."""
    path = job_dir / "logs" / MLFLOW_RUN_FILE
    if not path.is_file():
        return None
    try:
        saved = json.loads(path.read_text())
        if not isinstance(saved.get("run_id"), str):
            raise ValueError("no run_id string")
    except (ValueError, AttributeError) as err:
        raise ValueError(f"{path}: not a tracker run file ({err}); expected {{\"run_id\": ..., \"tracking_uri\": "
                         f"...}} as an earlier attempt wrote it. Delete it to start a new MLflow run") from err
    if saved.get("tracking_uri") != tracking_uri:
        return None
    from mlflow.exceptions import MlflowException
    from mlflow.tracking import MlflowClient

    try:
        MlflowClient(tracking_uri).get_run(saved["run_id"])
    except MlflowException:
        return None
    return str(saved["run_id"])


def remember_training_runs(loggers: Sequence[Any], job_dir: Path) -> None:
    """Start each MLflow logger's run now and keep its id in ``<job>/logs/mlflow_run.json``, so that an
    attempt killed at any later point is continued by the next one."""
    from lightning.pytorch.loggers import MLFlowLogger

    for logger in loggers:  # trackers are built on rank 0 only (lightning_setup.build_loggers)
        if isinstance(logger, MLFlowLogger) and logger.run_id is not None:
            write_json_atomic(job_dir / "logs" / MLFLOW_RUN_FILE,
                              {"run_id": logger.run_id, "experiment_id": logger.experiment_id,
                               "tracking_uri": logger._tracking_uri})


def log_training_params(loggers: Sequence[Any], cfg: DictConfig, overrides: Sequence[str], train_hash: str) -> None:
    """The resolved config (flattened), the overrides and the training hash as each logger's parameters. A resumed
    MLflow run keeps the values its first attempt logged (MLflow refuses to change one): only new keys are added."""
    from lightning.pytorch.loggers import MLFlowLogger

    params = {**flat_params(OmegaConf.to_container(cfg, resolve=True)), **override_params(overrides),
              "train_hash": train_hash}
    for logger in loggers:
        if isinstance(logger, MLFlowLogger):
            logged = logger.experiment.get_run(logger.run_id).data.params
            logger.log_hyperparams({k: v for k, v in params.items() if k not in logged})
        else:
            logger.log_hyperparams(params)


# ------------------------------------------------------------------ records


def _mlflow_client(node: DictConfig) -> Any:
    from mlflow.tracking import MlflowClient

    return MlflowClient(str(node.tracking_uri))


def _experiment_id(client: Any, node: DictConfig) -> str:
    experiment = client.get_experiment_by_name(str(node.experiment_name))
    if experiment is not None and experiment.lifecycle_stage != "deleted":
        return str(experiment.experiment_id)
    location = node.get("artifact_location")
    return str(client.create_experiment(str(node.experiment_name), artifact_location=location and str(location)))


def _training_run_id(client: Any, node: DictConfig, trained_dir: Path) -> str:
    """The MLflow run of the training in ``trained_dir``: the one its attempts logged to, or, for a training run
    without MLflow, a run made now (named after its hash) and remembered."""
    known = _known_mlflow_run(trained_dir, str(node.tracking_uri))
    if known is not None:
        return known
    experiment = _experiment_id(client, node)
    run = client.create_run(experiment, tags={RUN_NAME_TAG: trained_dir.name, TRAIN_HASH_TAG: trained_dir.name})
    client.set_terminated(run.info.run_id)
    write_json_atomic(trained_dir / "logs" / MLFLOW_RUN_FILE,
                      {"run_id": run.info.run_id, "experiment_id": experiment, "tracking_uri": str(node.tracking_uri)})
    return str(run.info.run_id)


def _mlflow_log(client: Any, run_id: str, params: Mapping[str, Any], metrics: Mapping[str, float], step: int,
                tags: Mapping[str, str]) -> None:
    """Parameters not yet on the run, ``metrics`` at ``step``, and ``tags``."""
    from mlflow.entities import Metric, Param, RunTag

    logged = client.get_run(run_id).data.params if params else {}
    new = [Param(k, str(v)) for k, v in params.items() if k not in logged]
    now = int(time.time() * 1000)
    values = [Metric(k, v, now, step) for k, v in metrics.items()]
    for first in range(0, max(len(new), len(values)), 100):  # MLflow takes at most 100 params a batch
        client.log_batch(run_id, metrics=values[first:first + 100], params=new[first:first + 100])
    client.log_batch(run_id, tags=[RunTag(k, v) for k, v in tags.items()])


def _tensorboard_log(folder: Path, params: Mapping[str, Any] | None, metrics: Mapping[str, float],
                     step: int) -> None:
    """Scalars into the TensorBoard run ``folder``: with ``params``, as an HParams entry (the compare view; its
    metrics at step 0), else as plain scalars at ``step``. Non-finite values are left out."""
    from lightning.pytorch.loggers import TensorBoardLogger

    logger = TensorBoardLogger(save_dir=str(folder.parent), name="", version=folder.name, default_hp_metric=False)
    finite = {k: v for k, v in metrics.items() if math.isfinite(v)}
    if params is None:
        logger.log_metrics(finite, step=step)
    else:
        logger.log_hyperparams(dict(params), finite)
    logger.finalize("success")


def log_training_record(cfg: DictConfig, job_dir: Path, record: Any, record_path: Path) -> None:
    """Rank 0: the training record's metrics (its own eval's) and path onto the training's run."""
    if not rank_zero():
        return
    metrics, step = flat_metrics(record.metrics), int(record.steps or 0)
    for kind, node in tracker_nodes(cfg).items():
        if kind == "mlflow":
            client = _mlflow_client(node)
            _mlflow_log(client, _training_run_id(client, node, job_dir), {}, metrics, step,
                        {"topomask.record": str(record_path)})
        else:
            _tensorboard_log(job_dir / "logs" / "tensorboard" / "train", None, metrics, step)


def eval_params(cfg: DictConfig, trained_dir: Path, eval_key: str, record_path: Path,
                overrides: Sequence[str]) -> dict[str, Any]:
    """An eval run's parameters: what its hash covers (:func:`~topomask.harness.hashing.eval_view`: ``decode``,
    ``topology``, ``output``, flattened, and the training hash), the overrides, the eval hash, the record's path."""
    from topomask.harness.hashing import eval_view

    return {**flat_params(eval_view(cfg, trained_dir.name)), **override_params(overrides), "eval_hash": eval_key,
            "record": str(record_path)}


def log_eval_record(cfg: DictConfig, trained_dir: Path, record: Any, record_path: Path,
                    overrides: Sequence[str]) -> None:
    """Rank 0: the eval record ``record`` (of the training in ``trained_dir``) as a run nested under the
    training's, found again by its eval hash when logged twice."""
    if not rank_zero():
        return
    key = record.config_hash
    params, metrics = eval_params(cfg, trained_dir, key, record_path, overrides), flat_metrics(record.metrics)
    step = int(record.steps or 0)
    for kind, node in tracker_nodes(cfg).items():
        if kind == "mlflow":
            client = _mlflow_client(node)
            parent = _training_run_id(client, node, trained_dir)
            experiment = client.get_run(parent).info.experiment_id
            found = client.search_runs([experiment], filter_string=f"tags.`{EVAL_HASH_TAG}` = '{key}' and "
                                                                   f"tags.`{PARENT_TAG}` = '{parent}'")
            run_id = found[0].info.run_id if found else client.create_run(
                experiment, tags={RUN_NAME_TAG: f"eval {key}", PARENT_TAG: parent, EVAL_HASH_TAG: key,
                                  TRAIN_HASH_TAG: trained_dir.name}).info.run_id
            _mlflow_log(client, run_id, params, metrics, step, {"topomask.record": str(record_path)})
            client.set_terminated(run_id)
        else:
            _tensorboard_log(trained_dir / "logs" / "tensorboard" / "eval" / key, params, metrics, step)


def log_sweep_report(cfg: DictConfig, sweep: str, overrides: Sequence[str], paths: Mapping[str, Path],
                     runs_dir: Path) -> None:
    """The report files of sweep ``sweep`` as the artifacts of the MLflow run ``sweep:<sweep>`` (one per sweep
    and set of overrides), and its Markdown table as a TensorBoard text summary."""
    if not rank_zero():
        return
    params = {"sweep": sweep, **override_params(overrides)}
    for kind, node in tracker_nodes(cfg).items():
        if kind == "mlflow":
            client = _mlflow_client(node)
            experiment = _experiment_id(client, node)
            label = " ".join([f"sweeps={sweep}", *overrides])
            found = client.search_runs([experiment], filter_string=f"tags.`{SWEEP_TAG}` = '{label}'")
            run_id = found[0].info.run_id if found else client.create_run(
                experiment, tags={RUN_NAME_TAG: f"sweep:{sweep}", SWEEP_TAG: label}).info.run_id
            _mlflow_log(client, run_id, params, {}, 0, {})
            for path in paths.values():
                if path is not None and Path(path).is_file():
                    client.log_artifact(run_id, str(path), artifact_path="report")
            client.set_terminated(run_id)
        elif "md" in paths:
            from torch.utils.tensorboard import SummaryWriter

            with SummaryWriter(str(runs_dir / "tensorboard_sweeps" / sweep)) as writer:
                writer.add_text(sweep, Path(paths["md"]).read_text(), global_step=0)
