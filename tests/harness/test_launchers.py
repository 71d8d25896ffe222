"""Launcher and trainer configs compose as documented; ranks > 0 never prepare or write records."""

from __future__ import annotations

import pytest
from hydra.utils import instantiate
from omegaconf import OmegaConf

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


@pytest.mark.parametrize("name", ["csv", "tensorboard", "mlflow"])
def test_loggers_build_or_name_the_missing_package(name: str, tmp_path) -> None:
    import importlib.util

    from topomask.harness.lightning_setup import build_loggers

    cfg = _hydra_cfg(f"logger={name}")
    needs = {"csv": None, "tensorboard": "tensorboard", "mlflow": "mlflow"}[name]
    if needs is None or importlib.util.find_spec(needs) is not None:
        (logger,) = build_loggers(cfg, tmp_path, attempt=2, run_name="abc")
        if name != "mlflow":
            assert logger.version == "attempt_2" and str(tmp_path / "logs") in logger.save_dir
        return
    with pytest.raises(ImportError, match=rf"logger={name} needs an extra package \(pip install {name}\)"):
        build_loggers(cfg, tmp_path, attempt=2, run_name="abc")
