"""``python -m topomask.run``: the train / eval / prepare / predict / pretrain tasks under Hydra.

    python -m topomask.run                              # train the tiny preset on split=original, evaluate
    python -m topomask.run -m split=near,farA,farB,farC # one training run per split
    python -m topomask.run sweeps=split_wise            # a whole paper table (sweeps/split_wise.yaml)
    python -m topomask.run task=eval decode.tau=0.5     # re-score the trained run, no retraining
    python -m topomask.run task=prepare                 # build / reuse the data and its GT
    python -m topomask.run task=predict predict.split=test  # submissions of the trained run, one per output
    python -m topomask.run task=pretrain bev.weights=synthetic  # only the synthetic pre-training run

Rerunning a command skips finished jobs, resumes interrupted ones from their last checkpoint and
reruns failed ones; a failed job is reported and the sweep goes on (docs/harness.md).
"""

from __future__ import annotations

import logging
import shlex
import sys
import warnings
from pathlib import Path
from typing import TYPE_CHECKING, Any

import hydra
from hydra.core.hydra_config import HydraConfig
from hydra.types import RunMode
from omegaconf import DictConfig, OmegaConf

from topomask.harness.resolvers import CONF_DIR, PRIMARY_CONFIG, register_resolvers
from topomask.harness.validate import ConfigError, check_renamed, validate
from topomask.io import write_json_atomic

if TYPE_CHECKING:
    from topomask.harness.tasks import TaskResult

log = logging.getLogger("topomask.run")
register_resolvers()
VIZ_OUT = Path("reports") / "figures"
"""Where ``python -m topomask.viz`` writes its pictures by default (its ``--out``), relative to the working folder."""


class _NoAdvertisement(logging.Filter):
    """Drops Lightning's tip that advertises its cloud logger."""

    def filter(self, record: logging.LogRecord) -> bool:
        return "litlogger" not in record.getMessage()


def _one_line_per_lightning_message() -> None:
    """Lightning's package logger prints through a console handler of its own (``INFO: ...``) and also propagates
    to the root logger, which Hydra's job logging prints: every Lightning line came out twice. Where Hydra's
    handlers are in place, Lightning's own goes, so each line prints once in Hydra's format and reaches the job's
    log file; its cloud-logger tip is dropped."""
    package = logging.getLogger("lightning")
    if logging.getLogger().handlers:
        for handler in [h for h in package.handlers if type(h) is logging.StreamHandler]:
            package.removeHandler(handler)
    rank_zero = logging.getLogger("lightning.pytorch.utilities.rank_zero")
    if not any(isinstance(f, _NoAdvertisement) for f in rank_zero.filters):
        rank_zero.addFilter(_NoAdvertisement())


def _apply_extras(cfg: DictConfig) -> None:
    if cfg.extras.get("ignore_warnings"):
        warnings.filterwarnings("ignore", module="lightning")
        warnings.filterwarnings("ignore", message=".*does not have many workers.*")
    if cfg.extras.get("print_config"):
        print(OmegaConf.to_yaml(cfg, resolve=True))


def run(cfg: DictConfig) -> dict[str, Any]:
    """Validate ``cfg``, run its task, print the result and return a summary for Hydra."""
    hydra_cfg = HydraConfig.get()
    choices = dict(hydra_cfg.runtime.choices)
    overrides = list(hydra_cfg.overrides.task)
    multirun = hydra_cfg.mode == RunMode.MULTIRUN
    validate(cfg, choices)
    from topomask.harness.spread import MAIN_JOB_TABLE, is_main_job, spread_lines  # after validation: no torch
    from topomask.harness.summary import left_out_baselines, results_table
    from topomask.harness.tasks import TASKS, global_rank

    _apply_extras(cfg)
    _one_line_per_lightning_message()
    try:
        result = TASKS[cfg.task](cfg, overrides)
    except Exception as err:
        if not multirun:
            raise
        log.exception("job %s failed; the sweep goes on", " ".join(overrides) or "(no overrides)")
        return {"status": "failed", "error": f"{type(err).__name__}: {err}"}
    summary = {
        "status": result.action,
        "record": str(result.record_path),
        "trained_dir": str(result.trained_dir) if result.trained_dir else None,
    }
    if global_rank() == 0:  # a DDP rank > 0 shares rank 0's Hydra output folder
        write_json_atomic(Path(hydra_cfg.runtime.output_dir) / "job.json", summary)
    if cfg.task != "prepare" and result.record is not None:
        print(results_table(result.record.metrics, left_out_baselines(result.record.extra)))
        if cfg.task == "train" and not multirun and is_main_job(overrides):
            table = Path(cfg.paths.reports_dir) / f"{MAIN_JOB_TABLE}.csv"
            print("\n".join(spread_lines(result.record.metrics, table)))
    print("\n".join(closing_lines(cfg.task, result, Path(cfg.data.cache_dir))))
    return summary


def _shown(path: Path) -> str:
    """``path`` for a command line: relative to the working folder where it lies under it (shorter to copy), quoted
    for the shell where it needs it."""
    resolved, here = path.resolve(), Path.cwd().resolve()
    return shlex.quote(str(resolved.relative_to(here) if resolved.is_relative_to(here) else path))


def closing_lines(task: str, result: TaskResult, cache_dir: Path) -> list[str]:
    """A job's last lines: what it wrote where, and the command that shows it.

    train / eval: the evaluation record, and ``python -m topomask.viz <training run>`` (frame 0 of the mask output;
    its options pick others); prepare: the record of the split's counts and where the GT (and a generated world) is
    cached;
    predict: the submissions folder and the same ``viz`` command. A DDP rank > 0 writes nothing, and says so.

    Args:
        task: ``cfg.task`` (train / eval / prepare / predict / pretrain).
        result: what the task returned.
        cache_dir: ``cfg.data.cache_dir``, where the prepared GT (and a generated world) lives.
    """
    if result.record is None and task != "predict":
        return [f"[topomask] {result.action}"]
    if task == "prepare":
        return [f"[topomask] {result.action}: record {_shown(result.record_path)} (the split's counts); "
                f"GT (and a generated world) cached under {_shown(cache_dir)}"]
    what = "submissions in" if task == "predict" else "record"
    lines = [f"[topomask] {result.action}: {what} {_shown(result.record_path)}"]
    if result.trained_dir is not None:
        run_dir = _shown(result.trained_dir)
        lines.append(f"[topomask] pictures: python -m topomask.viz {run_dir}   (frame 0 of the mask output into "
                     f"{VIZ_OUT}/; --help for others)")
    return lines


@hydra.main(version_base="1.3", config_path=str(CONF_DIR), config_name=PRIMARY_CONFIG)
def _hydra_main(cfg: DictConfig) -> dict[str, Any]:
    try:
        return run(cfg)
    except ConfigError as err:
        print(f"[topomask] invalid config: {err}", file=sys.stderr)
        sys.exit(2)


def _sweep_params(arguments: list[str]) -> list[str]:
    """``hydra.sweeper.params`` of the sweep files that ``sweeps=<name>`` arguments select, as ``key=value``."""
    from topomask.harness.sweeps import sweep_file, sweeper_params

    params = []
    for name in (a.split("=", 1)[1] for a in arguments if a.startswith("sweeps=")):
        try:
            params += [f"{k}={v}" for k, v in sweeper_params(sweep_file(name)).items()]
        except ConfigError:
            continue  # no such sweep: Hydra lists the valid ones
    return params


def main() -> None:
    """The command line: a renamed config option (``model=cpu``) is refused in one line naming the new one before
    Hydra starts (Hydra would stop at the missing option file first), then Hydra runs the task."""
    arguments = sys.argv[1:]
    try:
        check_renamed([*arguments, *_sweep_params(arguments)])
    except ConfigError as err:
        print(f"[topomask] invalid config: {err}", file=sys.stderr)
        sys.exit(2)
    _hydra_main()


if __name__ == "__main__":
    main()
