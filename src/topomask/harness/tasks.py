"""The train / eval / prepare / predict / pretrain tasks behind ``python -m topomask.run``.

Contract (``docs/reference/peer-codebases.md``, "Skip and resume": DomainBed's done-file pattern):

* prepare: the dataset and its GT are built or reused by ``pipeline.prepare``; the split
  statistics are recorded in ``<runs>/prepare/<data key>/final_metrics.json``.
* train: skip when ``<runs>/train/<train hash>/final_metrics.json`` exists; otherwise fit, resuming
  from ``checkpoints/last.ckpt`` when a previous attempt left one; then evaluate.
* eval (also the last step of train): skip when the eval record exists; otherwise take the raw
  network outputs from the training run's cache (running the network only when the cache is
  absent), decode every output type, score every topology mode, score the baselines
  (``baselines.types``: empty / constant / retrieval) on the same GT frames, write the eval record.
  An existing eval record that lacks a configured baseline gets it added (no decoding, no network).

* predict: write a trained run's OpenLane-V2 submissions for one part of the data (``predict.split``, the
  test split included) under ``<train run>/submissions/``; no record.
* pretrain: the synthetic pre-training run of a ``bev.weights=synthetic`` job, trained (or skipped) and
  evaluated like any training; the job itself is not trained.

Every record is written atomically and last. Errors write ``failed.json`` and propagate; the
Hydra entry point (``topomask.run``) reports them and lets the sweep go on.
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import lightning.pytorch as pl
import torch
from omegaconf import DictConfig, OmegaConf
from tqdm.auto import tqdm

from topomask.harness import pretrain, raw_cache, tracking
from topomask.harness.batch import batch_facts
from topomask.harness.hashing import eval_hash, train_hash
from topomask.harness.jobs import (
    JobState,
    data_key,
    eval_dir,
    job_status,
    last_checkpoint,
    prepare_dir,
    train_dir,
)
from topomask.harness.lightning_setup import build_trainer, checkpoint_step
from topomask.harness.pipeline import baseline_types, builder
from topomask.harness.records import (
    RECORD_FILE,
    RUNNING_FILE,
    RunRecord,
    git_state,
    hardware_info,
    mark_failed,
    mark_running,
    read_record,
    write_record,
)
from topomask.harness.resolvers import PROJECT_ROOT
from topomask.io import write_json_atomic

ATTEMPTS_FILE = "attempts.json"
PREPARE_WAIT_S = 6 * 3600


def global_rank() -> int:
    """This process's rank in a multi-process (DDP) job: ``RANK``, else ``SLURM_PROCID`` when SLURM runs
    several tasks, else Lightning's own launcher's (``trainer.devices > 1`` with no cluster manager: it sets
    ``LOCAL_RANK`` and ``NODE_RANK`` but no ``RANK``; a rank on node ``NODE_RANK > 0`` is numbered
    ``NODE_RANK * WORLD_SIZE + LOCAL_RANK``, non-zero, since the per-node count is not in the environment), else 0.
    Only rank 0 prepares data, evaluates and writes records."""
    if "RANK" in os.environ:
        return int(os.environ["RANK"])
    if int(os.environ.get("SLURM_NTASKS", "1")) > 1 and "SLURM_PROCID" in os.environ:
        return int(os.environ["SLURM_PROCID"])
    if "LOCAL_RANK" in os.environ:
        node = int(os.environ.get("NODE_RANK", "0"))
        return node * int(os.environ.get("WORLD_SIZE", "1")) + int(os.environ["LOCAL_RANK"])
    return 0


def _wait_for_record(job_dir: Path, timeout_s: float = PREPARE_WAIT_S) -> None:
    """Block until rank 0 has written ``job_dir``'s record (the data other ranks train on)."""
    deadline = time.monotonic() + timeout_s
    while read_record(job_dir) is None:
        if (job_dir / "failed.json").is_file() or time.monotonic() > deadline:
            raise RuntimeError(f"{job_dir}: rank 0 did not finish preparing the data")
        time.sleep(5)


@dataclass(frozen=True)
class TaskResult:
    """What a task did (``trained`` | ``evaluated`` | ``skipped`` | ``ran``) and the record it wrote or found."""

    action: str
    record_path: Path
    record: RunRecord | None
    trained_dir: Path | None = None


def _resolved(cfg: DictConfig) -> dict[str, Any]:
    return OmegaConf.to_container(cfg, resolve=True)  # type: ignore[return-value]


def _record(cfg: DictConfig, kind: str, config_hash: str, metrics: dict, timings: dict, **fields: Any) -> RunRecord:
    return RunRecord(
        kind=kind,
        config_hash=config_hash,
        config=_resolved(cfg),
        seed=cfg.get("seed"),
        git=git_state(PROJECT_ROOT),
        metrics=metrics,
        timings_s=timings,
        hardware=hardware_info(),
        **fields,
    )


def _guarded(job_dir: Path, description: str, work: Any) -> Any:
    """Run ``work()`` with the running marker set; on error write ``failed.json`` and re-raise.

    An interruption (SIGTERM, Ctrl-C: ``SystemExit`` / ``KeyboardInterrupt``) is not a failure: only
    the running marker is removed, and the job stays resumable from its ``last.ckpt``.
    """
    job_dir.mkdir(parents=True, exist_ok=True)
    mark_running(job_dir, description)
    try:
        return work()
    except (KeyboardInterrupt, SystemExit):
        (job_dir / RUNNING_FILE).unlink(missing_ok=True)
        raise
    except BaseException as err:
        mark_failed(job_dir, err)
        raise


# ------------------------------------------------------------------ prepare


def prepare(cfg: DictConfig, overrides: list[str] | None = None) -> TaskResult:
    """Build or reuse the dataset of ``cfg`` and record its split statistics."""
    job = prepare_dir(cfg)
    key = job.name
    existing = read_record(job)
    if existing is not None and existing.config_hash == key:
        return TaskResult("skipped", job / RECORD_FILE, existing)

    def work() -> RunRecord:
        start = time.perf_counter()
        stats = builder(cfg, "prepare")(cfg)
        record = _record(
            cfg, "prepare", key, dict(stats), {"total": time.perf_counter() - start}, overrides=list(overrides or [])
        )
        write_record(job, record)
        return record

    return TaskResult("ran", job / RECORD_FILE, _guarded(job, f"prepare {key}", work))


# ------------------------------------------------------------------ train


def _next_attempt(job_dir: Path, resumed_from: int | None) -> int:
    """Append this attempt to ``attempts.json`` (rank 0 only); returns its 1-based number."""
    path = job_dir / ATTEMPTS_FILE
    attempts: list[dict[str, Any]] = json.loads(path.read_text()) if path.is_file() else []
    if global_rank() != 0:
        return len(attempts) + 1
    attempts.append({"started_at": time.time(), "resumed_from_step": resumed_from})
    write_json_atomic(path, attempts)
    return len(attempts)


def fit(cfg: DictConfig, job_dir: Path, overrides: list[str] | None = None, start_from: Path | None = None
        ) -> tuple[pl.LightningModule, pl.LightningDataModule, dict[str, Any]]:
    """Fit the configured model in ``job_dir``, resuming from ``last.ckpt`` when present (``overrides``: the
    invocation's, for the trackers' parameters); a fresh fit starts from the weights of the training run
    ``start_from`` when given (the synthetic pre-training, :func:`topomask.harness.pretrain.load_pretrained`).

    Returns the fitted module, the datamodule and facts for the record (resumed step, steps, timings: ``fit_s``
    wall and ``fit_cpu_s`` CPU seconds of this process, all its threads, of this attempt's fit; ``pretrained``:
    what was loaded from ``start_from``).
    """
    pl.seed_everything(int(cfg.seed), workers=True, verbose=False)
    datamodule = builder(cfg, "datamodule")(cfg)
    module = builder(cfg, "module")(cfg)
    ckpt = last_checkpoint(job_dir)
    resumed_from = checkpoint_step(ckpt) if ckpt is not None else None
    pretrained = pretrain.load_pretrained(module, start_from) if start_from is not None and ckpt is None else None
    attempt = _next_attempt(job_dir, resumed_from)
    trainer = build_trainer(cfg, job_dir, attempt, run_name=job_dir.name, overrides=overrides)
    if resumed_from is not None:
        print(f"[topomask] resuming {job_dir} from step {resumed_from} ({ckpt})")
    start, cpu_start = time.perf_counter(), time.process_time()
    trainer.fit(module, datamodule=datamodule, ckpt_path=str(ckpt) if ckpt is not None else None)
    fit_s, fit_cpu_s = time.perf_counter() - start, time.process_time() - cpu_start
    final = job_dir / "checkpoints" / "last.ckpt"
    trainer.save_checkpoint(final, weights_only=False)  # the full state, as the periodic saves (no notice)
    facts = {
        "resumed_from_step": resumed_from,
        "steps": int(trainer.global_step),
        "fit_s": fit_s,
        "fit_cpu_s": fit_cpu_s,
        "checkpoint": str(final),
        "attempt": attempt,
        "batch": batch_facts(trainer),
        "pretrained": pretrained,
    }
    return module, datamodule, facts


def train(cfg: DictConfig, overrides: list[str] | None = None) -> TaskResult:
    """Train (or skip / resume) the run ``cfg`` describes, then evaluate it (see module docstring).

    Returns the evaluation of the run under ``cfg``'s eval settings (its record holds the metrics);
    ``trained_dir`` is the training run's folder.
    """
    baseline_types(cfg)  # fail fast on a bad baselines.types, before any training
    rank = global_rank()
    if rank == 0:
        prepare(cfg, overrides)
    else:
        _wait_for_record(prepare_dir(cfg))
    job = train_dir(cfg)
    key = job.name
    status = job_status(job, key)
    if status.state is JobState.DONE:
        print(f"[topomask] SKIP training {job}: a record with hash {key} exists")
        return evaluate(cfg, overrides, trained_dir=job)

    def work() -> TaskResult:
        start_from = None
        if pretrain.wants_pretraining(cfg):  # made by the first job that needs it, skipped by the rest
            print(f"[topomask] bev.weights=synthetic: the synthetic pre-training run first ({key} starts from it)")
            start_from = pretrain.pretrained_run(cfg, overrides)
            print(f"[topomask] {key} starts from the synthetic pre-training {start_from}")
        start = time.perf_counter()
        module, datamodule, facts = fit(cfg, job, overrides, start_from)
        if rank != 0:
            return TaskResult("trained (rank > 0: no record)", job, None, job)
        raw_key = data_key(cfg)
        raw, batches = raw_cache.load_or_compute(
            raw_cache.cache_path(job, raw_key), lambda writer: predict_raw(cfg, module, datamodule, writer),
            cache_min_prob(cfg),
        )
        evaluation = _evaluate_raw(cfg, job, raw, batches, overrides, time.perf_counter() - start - facts["fit_s"])
        assert evaluation.record is not None
        record = _record(
            cfg,
            "train",
            key,
            evaluation.record.metrics,
            {"fit": facts["fit_s"], "fit_cpu": facts["fit_cpu_s"], "total": time.perf_counter() - start},
            overrides=list(overrides or []),
            resumed_from_step=facts["resumed_from_step"],
            steps=facts["steps"],
            network_batches=batches,
            extra={
                "checkpoint": facts["checkpoint"],
                "attempt": facts["attempt"],
                "batch": facts["batch"],
                "raw_cache_key": raw_key,
                "eval_record": str(evaluation.record_path),
                **({"pretrained": facts["pretrained"]} if facts["pretrained"] else {}),
            },
        )
        tracking.log_training_record(cfg, job, record, write_record(job, record))
        return TaskResult("trained", evaluation.record_path, evaluation.record, job)

    if rank != 0:
        return work()
    return _guarded(job, f"train {key}", work)


# ------------------------------------------------------------------ eval


def cache_min_prob(cfg: DictConfig) -> float:
    """The lowest mask probability the raw cache must keep for ``cfg``: ``raw_cache.min_prob`` (default 0.01, the
    threshold table's lowest τ), or ``decode.tau`` where that is lower."""
    node = cfg.get("raw_cache") or {}
    lowest = float(node.get("min_prob", raw_cache.DEFAULT_MIN_PROB))
    return min(lowest, float(cfg.decode.tau)) if "decode" in cfg and "tau" in cfg.decode else lowest


def predict_raw(
    cfg: DictConfig, module: pl.LightningModule, datamodule: pl.LightningDataModule, writer: raw_cache.FrameWriter
) -> None:
    """Push the evaluation split through the network once, each batch's raw outputs streamed into ``writer``
    (nothing is kept in memory: ``return_predictions=False``)."""
    trainer = pl.Trainer(
        accelerator=cfg.trainer.accelerator,
        devices=1,
        logger=False,
        enable_checkpointing=False,
        enable_model_summary=False,
        enable_progress_bar=bool(cfg.trainer.enable_progress_bar),
        default_root_dir=None,
        callbacks=[raw_cache.CacheWriterCallback(writer)],
    )
    trainer.predict(module, datamodule=datamodule, return_predictions=False)


def _load_trained(train_cfg: DictConfig, trained_dir: Path) -> pl.LightningModule:
    ckpt = last_checkpoint(trained_dir)
    if ckpt is None:
        restored = read_record(trained_dir)
        if restored is not None and "restored" in restored.extra:
            raise FileNotFoundError(
                f"{trained_dir}: a training restored from {restored.extra['restored']['manifest']} (records only, no "
                "checkpoints/last.ckpt), so it cannot be evaluated under new settings; delete the folder to train it "
                "again")
        raise FileNotFoundError(f"{trained_dir}: no checkpoints/last.ckpt to evaluate")
    module = builder(train_cfg, "module")(train_cfg)
    state = torch.load(ckpt, map_location="cpu", weights_only=True)
    module.load_state_dict(state["state_dict"])
    module.eval()
    return module


def score_baselines(
    cfg: DictConfig, gt: Any, types: list[str], evaluator: Any = None
) -> tuple[dict[str, dict[str, dict[str, float]]], dict[str, Any]]:
    """Score the baselines ``types`` (``pipeline.baselines``) on ``gt`` in every topology mode.

    Returns ``(metrics[baseline][mode][metric], facts[baseline])``; the facts (what the builder put
    under its submission's ``baseline`` key, plus the seconds it took) go into the record's ``extra``.
    A baseline the data cannot give (:class:`topomask.baselines.BaselineUnavailable`: one training segment, no
    city, ...) gets no metrics and the facts ``{"unavailable": reason}``: the job goes on and writes its record.
    """
    from topomask.baselines import BaselineUnavailable

    if not types:
        return {}, {}
    make = builder(cfg, "baselines")
    evaluator = evaluator or builder(cfg, "evaluator")
    metrics: dict[str, dict[str, dict[str, float]]] = {}
    facts: dict[str, Any] = {}
    for name in tqdm(types, desc="baselines", unit="baseline", leave=False):
        start = time.perf_counter()
        try:
            pred = make(gt, baseline_type=name, cfg=cfg)
        except BaselineUnavailable as err:
            facts[name] = {"unavailable": str(err)}
            print(f"[topomask] baseline {name} left out: {err}")
            continue
        built_s = time.perf_counter() - start
        for mode in cfg.topology.modes:
            result = evaluator(gt, pred, topology=mode)
            metrics.setdefault(name, {})[mode] = _scalars(result)
        info = pred.get("baseline") if isinstance(pred, dict) and isinstance(pred.get("baseline"), dict) else {}
        facts[name] = {**info, "build_s": built_s, "total_s": time.perf_counter() - start}
    return metrics, facts


def _scalars(result: Any) -> dict[str, float]:
    return {name: float(value) for name, value in result.items() if isinstance(value, (int, float))}


def score(
    cfg: DictConfig, raw: raw_cache.RawOutputs, facts: dict[str, Any] | None = None
) -> dict[str, dict[str, dict[str, float]]]:
    """Decode every output type and score it in every topology mode, then score the baselines
    (``baselines.types``, when the pipeline has a ``baselines`` builder) on the same GT frames.

    Returns ``metrics[output_type | baseline][topology_mode][metric]`` with the evaluator's scalar
    metrics; ``facts`` (when given) receives ``{"baselines": {name: facts}}``.
    """
    decode = builder(cfg, "decoder")
    evaluator = builder(cfg, "evaluator")
    gt = builder(cfg, "ground_truth")(cfg)
    decode_cfg = OmegaConf.to_container(cfg.decode, resolve=True)
    metrics: dict[str, dict[str, dict[str, float]]] = {}
    jobs = [(o, m) for o in cfg.output.types for m in cfg.topology.modes]
    decoded: tuple[str, Any] | None = None  # one output type's predictions at a time (10k frames: ~1 GB each)
    for output_type, mode in tqdm(jobs, desc="evaluate", unit="score", leave=False):
        if decoded is None or decoded[0] != output_type:
            decoded = None  # the previous type's predictions go before the next are made
            decoded = (output_type, decode(raw, output_type=output_type, decode=decode_cfg, cfg=cfg))
        result = evaluator(gt, decoded[1], topology=mode)
        metrics.setdefault(output_type, {})[mode] = _scalars(result)
    baseline_metrics, baseline_facts = score_baselines(cfg, gt, baseline_types(cfg), evaluator)
    metrics.update(baseline_metrics)
    if facts is not None and baseline_facts:
        facts["baselines"] = baseline_facts
    return metrics


def add_missing_baselines(cfg: DictConfig, job_dir: Path, record: RunRecord) -> RunRecord:
    """Score the configured baselines an existing eval record lacks (records written before baselines
    existed, or with other ``baselines.types``) and rewrite the record with them added; learned metrics,
    hash and everything else stay as they are (no decoding, no network). Returns the (updated) record."""
    modes = list(cfg.topology.modes)
    missing = [b for b in baseline_types(cfg) if any(m not in record.metrics.get(b, {}) for m in modes)]
    if not missing or global_rank() != 0:
        return record
    start = time.perf_counter()
    metrics, facts = score_baselines(cfg, builder(cfg, "ground_truth")(cfg), missing)
    if not metrics:  # every missing baseline is still one the data cannot give: the record already says why
        return record
    extra = dict(record.extra)
    extra["baselines"] = {**extra.get("baselines", {}), **facts}
    extra["baselines_added_at"] = time.time()
    timings = {**record.timings_s, "baselines": time.perf_counter() - start}
    updated = replace(record, metrics={**record.metrics, **metrics}, extra=extra, timings_s=timings)
    write_record(job_dir, updated)
    print(f"[topomask] added baselines {missing} to {job_dir / RECORD_FILE}")
    return updated


def _evaluate_raw(
    cfg: DictConfig,
    trained_dir: Path,
    raw: raw_cache.RawOutputs,
    batches: int,
    overrides: list[str] | None,
    raw_s: float,
) -> TaskResult:
    """Score ``raw`` under ``cfg`` and write the eval record of ``trained_dir``."""
    job = eval_dir(cfg, trained_dir)
    key = job.name
    start = time.perf_counter()
    facts: dict[str, Any] = {}
    metrics = score(cfg, raw, facts)
    record = _record(
        cfg,
        "eval",
        key,
        metrics,
        {"raw_outputs": raw_s, "evaluate": time.perf_counter() - start},
        overrides=list(overrides or []),
        train_hash=trained_dir.name,
        network_batches=batches,
        extra={"raw_cache_key": data_key(cfg), "trained_dir": str(trained_dir), **facts},
    )
    path = write_record(job, record)
    tracking.log_eval_record(cfg, trained_dir, record, path, list(overrides or []))
    return TaskResult("evaluated", path, record, trained_dir)


def evaluate(cfg: DictConfig, overrides: list[str] | None = None, trained_dir: Path | None = None) -> TaskResult:
    """Score a trained run under ``cfg``'s decode / topology / output settings, without retraining."""
    baseline_types(cfg)  # fail fast on a bad baselines.types
    if trained_dir is None:
        trained_dir = Path(cfg.eval_run) if cfg.get("eval_run") else train_dir(cfg)
    trained = read_record(trained_dir)
    if trained is None:
        raise FileNotFoundError(
            f"{trained_dir}: no finished training run to evaluate (hash {train_hash(cfg)}); "
            f"train it first with the same overrides and task=train"
        )
    job = eval_dir(cfg, trained_dir)
    key = eval_hash(cfg, trained_dir.name)
    existing = read_record(job)
    if existing is not None and existing.config_hash == key:
        print(f"[topomask] SKIP evaluation {job}: a record with hash {key} exists")
        existing = add_missing_baselines(cfg, job, existing)
        return TaskResult("skipped", job / RECORD_FILE, existing, trained_dir)

    def work() -> TaskResult:
        start = time.perf_counter()
        train_cfg = OmegaConf.create(trained.config)

        def compute(writer: raw_cache.FrameWriter) -> None:
            module = _load_trained(train_cfg, trained_dir)
            predict_raw(cfg, module, builder(cfg, "datamodule")(cfg), writer)

        raw, batches = raw_cache.load_or_compute(raw_cache.cache_path(trained_dir, data_key(cfg)), compute,
                                                 cache_min_prob(cfg))
        return _evaluate_raw(cfg, trained_dir, raw, batches, overrides, time.perf_counter() - start)

    return _guarded(job, f"eval {key}", work)


# ------------------------------------------------------------------ predict

SUBMISSIONS_DIR = "submissions"


def submission_meta_from(cfg: DictConfig, output_type: str) -> dict[str, Any]:
    """The devkit's meta fields of ``output_type``'s submission from ``cfg.submission`` (``method`` gets the
    output type appended)."""
    from topomask.lit.predictions import submission_meta

    node = cfg.get("submission") or {}
    return submission_meta(f"{node.get('method', 'TopoMaskV3')} ({output_type})", team=str(node.get("team", "")),
                           authors=[str(a) for a in node.get("authors", [])], e_mail=str(node.get("e_mail", "")),
                           institution=str(node.get("institution", "")), country=str(node.get("country", "")),
                           e2e=bool(node.get("e2e", True)))


def predict(cfg: DictConfig, overrides: list[str] | None = None) -> TaskResult:
    """Write the submissions of a trained run for ``predict.split``: one file per output type
    (``output.types``) at ``<train run>/submissions/<split>-<output>.pkl``, each checked by our mirror of the
    devkit's ``check_results`` against the frames of that part and pickled so that NumPy 1.x and 2.x load it
    (:func:`topomask.metrics.submission_check.write_submission`). The network runs once per part; its raw
    outputs are cached in the run (``raw_outputs/predict-<split>-<data key>.frames``), so another decode setting or
    meta field costs no network pass. Writes no record."""
    from topomask.harness.hashing import digest
    from topomask.metrics.submission_check import SubmissionFormatError, write_submission

    trained_dir = Path(cfg.eval_run) if cfg.get("eval_run") else train_dir(cfg)
    trained = read_record(trained_dir)
    if trained is None:
        raise FileNotFoundError(
            f"{trained_dir}: no finished training run to predict with (hash {train_hash(cfg)}); "
            f"train it first with the same overrides and task=train")
    part = str(cfg.predict.split)
    datamodule, keys = builder(cfg, "predict_data")(cfg, part)

    def compute(writer: raw_cache.FrameWriter) -> None:
        predict_raw(cfg, _load_trained(OmegaConf.create(trained.config), trained_dir), datamodule, writer)

    raw_key = digest({"predict": part, "data": data_key(cfg)})
    raw, _ = raw_cache.load_or_compute(raw_cache.cache_path(trained_dir, f"predict-{part}-{raw_key}"), compute,
                                       cache_min_prob(cfg))
    decode = builder(cfg, "decoder")
    decode_cfg = OmegaConf.to_container(cfg.decode, resolve=True)
    out = trained_dir / SUBMISSIONS_DIR
    refused: list[str] = []
    for output_type in tqdm(list(cfg.output.types), desc="submissions", unit="file", leave=False):
        path = out / f"{part}-{output_type}.pkl"
        submission = {**decode(raw, output_type=output_type, decode=decode_cfg, cfg=cfg)}
        submission.update(submission_meta_from(cfg, output_type))
        try:
            write_submission(path, submission, gt_keys=keys)
        except SubmissionFormatError as err:  # the other output types' files are still written
            refused.append(f"{output_type}: {err}")
            continue
        print(f"[topomask] submission {output_type} ({len(submission['results'])} frames of {part}): {path}")
    if refused:
        raise SubmissionFormatError(f"{len(refused)} of {len(cfg.output.types)} submissions failed the devkit's "
                                    f"check and were not written (the others are in {out}): " + "; ".join(refused))
    return TaskResult("predicted", out, None, trained_dir)


def pretrain_only(cfg: DictConfig, overrides: list[str] | None = None) -> TaskResult:
    """``task=pretrain``: make (or find) the synthetic pre-training run that ``cfg`` (``bev.weights=synthetic``)
    starts from, and nothing else; the result is that run's own training and evaluation, as ``train`` returns it.

    Any job with ``bev.weights=synthetic`` makes it on first use; this task lets it be made once before a parallel
    sweep, whose cells would otherwise each start training it (``topomask.harness.pretrain``)."""
    return train(pretrain.pretraining_config(cfg), overrides)


TASKS = {"train": train, "eval": evaluate, "prepare": prepare, "predict": predict, "pretrain": pretrain_only}
