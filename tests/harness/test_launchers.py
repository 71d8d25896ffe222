"""Launcher and trainer configs compose as documented; a sweep through submitit's local executor gives the basic
launcher's records; ranks > 0 never prepare or write records (the runs themselves: ``test_ranks.py``)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from hydra.utils import instantiate
from omegaconf import OmegaConf
from toy_cli import TOY, run_in_process

from topomask.harness.records import RECORD_FILE
from topomask.harness.sweeps import composer
from topomask.harness.tasks import global_rank


def _hydra_cfg(*overrides: str):
    from hydra import compose

    with composer():
        return compose(config_name="run", overrides=list(overrides), return_hydra_config=True)


def test_submitit_runs_one_task_per_gpu_for_ddp() -> None:
    cfg = _hydra_cfg("trainer=ddp", "launcher=submitit_slurm", "trainer.devices=4", "trainer.num_nodes=2")
    launcher = cfg.hydra.launcher
    assert launcher._target_.endswith("SlurmLauncher")
    assert (launcher.tasks_per_node, launcher.gpus_per_node, launcher.nodes) == (4, 4, 2)
    assert cfg.trainer.strategy == "ddp" and cfg.callbacks.progress_bar is None
    plugin = instantiate(cfg.trainer.plugins[0])
    assert plugin.auto_requeue is False


def test_joblib_launcher_runs_jobs_in_parallel_with_capped_threads() -> None:
    cfg = _hydra_cfg("launcher=joblib")
    assert cfg.hydra.launcher._target_.endswith("JoblibLauncher") and cfg.hydra.launcher.n_jobs == 2
    assert cfg.extras.torch_threads == 1


def test_submitit_local_launcher_runs_cpu_jobs_through_submitit() -> None:
    cfg = _hydra_cfg("launcher=submitit_local")
    launcher = cfg.hydra.launcher
    assert launcher._target_.endswith("submitit_launcher.LocalLauncher")
    assert (launcher.tasks_per_node, launcher.nodes, launcher.gpus_per_node) == (1, 1, None)
    assert launcher.submitit_folder.endswith("/.submitit/%j") and cfg.callbacks.progress_bar is None


def _records(runs: Path) -> dict[str, tuple]:
    """``{record path under runs/: (kind, config hash, steps, network batches, metrics)}`` of every record."""
    out = {}
    for path in sorted(runs.rglob(RECORD_FILE)):
        record = json.loads(path.read_text())
        facts = (record["kind"], record["config_hash"], record.get("steps"), record.get("network_batches"))
        out[str(path.relative_to(runs))] = (*facts, record["metrics"])
    return out


@pytest.mark.slow
def test_a_sweep_through_submitit_local_gives_the_basic_launchers_records(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """``-m split=original,near`` on the toy pipeline, once per launcher, each in a fresh folder: the same
    prepare / train / eval records (paths, hashes, steps, metrics), and submitit ran the jobs (its job folders).
    The CLI runs in this process (no interpreter start-up); submitit runs each job in a process of its own."""
    cells = ["-m", "split=original,near", *TOY]
    found = {}
    for launcher in ("basic", "submitit_local"):
        where = tmp_path / launcher
        where.mkdir()
        proc = run_in_process([*cells, f"launcher={launcher}"], where, monkeypatch)
        assert "sweep summary: 2 done" in proc.stdout, proc.stdout[-2000:]
        found[launcher] = _records(where / "runs")
    assert len([p for p in found["basic"] if p.startswith("train/") and "/eval/" not in p]) == 2
    assert found["submitit_local"] == found["basic"]
    assert len(list((tmp_path / "submitit_local" / "runs").glob("hydra/*/.submitit/*/*_result.pkl"))) == 2


def test_basic_launcher_and_csv_logger_by_default() -> None:
    cfg = _hydra_cfg()
    assert cfg.hydra.launcher._target_.endswith("BasicLauncher")
    assert list(cfg.logger) == ["csv"]
    assert OmegaConf.select(cfg, "callbacks.model_checkpoint.save_last") is True


@pytest.mark.parametrize(
    "env,rank",
    [({}, 0), ({"RANK": "3"}, 3), ({"SLURM_PROCID": "2", "SLURM_NTASKS": "4"}, 2),
     ({"SLURM_PROCID": "0", "SLURM_NTASKS": "1"}, 0)],
)
def test_global_rank_from_the_environment(monkeypatch: pytest.MonkeyPatch, env: dict, rank: int) -> None:
    for key in ("RANK", "SLURM_PROCID", "SLURM_NTASKS"):
        monkeypatch.delenv(key, raising=False)
    for key, value in env.items():
        monkeypatch.setenv(key, value)
    assert global_rank() == rank


@pytest.mark.parametrize(("name", "version"), [("csv", "attempt_2"), ("tensorboard", "train"), ("mlflow", None)])
def test_loggers_build_with_one_tracker_run_per_training(name: str, version: str | None, tmp_path: Path) -> None:
    """CSV gets a folder per attempt; TensorBoard one folder for every attempt of a training; MLflow a run named
    after the training hash, tagged with it (the tracking extra; the README's install line has it)."""
    from topomask.harness.lightning_setup import build_loggers

    if name != "csv":
        pytest.importorskip(name, reason="the tracking extra: pip install -e '.[tracking]'")
    (logger,) = build_loggers(_hydra_cfg(f"logger={name}"), tmp_path, attempt=2, run_name="abc")
    if version is None:
        assert logger._run_name == "abc" and logger.tags == {"topomask.train_hash": tmp_path.name}
    else:
        assert logger.version == version and str(tmp_path / "logs") in logger.save_dir


def test_a_corrupt_mlflow_run_file_fails_naming_it(tmp_path: Path) -> None:
    """A resumed job reads its MLflow run id from ``<job>/logs/mlflow_run.json``; a file cut short fails at once,
    naming the file and what to do, rather than starting a second run silently."""
    pytest.importorskip("mlflow", reason="the tracking extra: pip install -e '.[tracking]'")
    from topomask.harness.lightning_setup import build_loggers

    (tmp_path / "logs").mkdir()
    (tmp_path / "logs" / "mlflow_run.json").write_text('{"run_id": "ab')
    with pytest.raises(ValueError, match=r"mlflow_run\.json: not a tracker run file .*Delete it"):
        build_loggers(_hydra_cfg("logger=mlflow"), tmp_path, attempt=2, run_name="abc")


@pytest.mark.parametrize("name", ["tensorboard", "mlflow"])
def test_a_missing_tracker_package_is_named_with_the_extra(name: str, tmp_path: Path,
                                                           monkeypatch: pytest.MonkeyPatch) -> None:
    import lightning.fabric.loggers.tensorboard as tensorboard_logger  # where the checks live
    import lightning.pytorch.loggers.mlflow as mlflow_logger

    from topomask.harness.lightning_setup import build_loggers

    # Lightning's own availability flags, patched for this test only: hiding the package in sys.modules instead
    # would make its RequirementCache remember "missing" for every later test of this worker
    if name == "mlflow":
        monkeypatch.setattr(mlflow_logger, "_MLFLOW_AVAILABLE", False)
    else:
        monkeypatch.setattr(tensorboard_logger, "_TENSORBOARD_AVAILABLE", False)
        monkeypatch.setattr(tensorboard_logger, "_TENSORBOARDX_AVAILABLE", False)
    with pytest.raises(ImportError, match=rf"logger={name} needs an extra package \(pip install -e '\.\[tracking\]'"):
        build_loggers(_hydra_cfg(f"logger={name}"), tmp_path, attempt=1, run_name="abc")


def test_submitit_sizes_memory_and_cpus_from_the_measured_rank_model() -> None:
    """8 ranks with 6 workers each: 1.25 x (8 x (2.3 + 6 x 0.55 + 1.0 + 2.0) + 3.0) = 89.75, so 90 GB (64 before, for
    8 ranks whose workers alone measured 4.79 GiB a rank at 8 workers); each task gets its workers + 2 CPUs."""
    from topomask.harness.resolvers import slurm_mem_gb

    cfg = _hydra_cfg("trainer=ddp", "launcher=submitit_slurm", "data=openlane_v2", "data.root=/data")
    launcher = cfg.hydra.launcher
    assert cfg.data.num_workers == 6 and cfg.trainer.devices == 8
    assert (launcher.cpus_per_task, launcher.mem_gb) == (8, 90)
    wider = _hydra_cfg("trainer=ddp", "launcher=submitit_slurm", "data=openlane_v2", "data.root=/data",
                       "data.num_workers=10", "trainer.devices=4")
    assert (wider.hydra.launcher.cpus_per_task, wider.hydra.launcher.mem_gb) == (12, 58)
    with pytest.raises(ValueError, match=r"trainer\.devices='auto'"):
        slurm_mem_gb("auto", 6, cfg.slurm_memory)
