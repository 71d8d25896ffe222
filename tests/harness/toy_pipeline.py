"""A small real pipeline for the harness tests: a Lightning linear model on synthetic data.

It implements the interface of ``topomask.harness.pipeline`` (prepare / datamodule / module /
decoder / ground_truth / evaluator / baselines) with real training, real checkpoints and real predictions, so
the harness's skip / resume / cache / record logic is exercised end to end in seconds. It stands in
for topomask's own stack only in these tests.

Extra config (``+toy.*``): ``step_sleep_s`` slows each optimisation step, ``fail_split`` makes the
model builder raise for that split (failed-job test); the
environment variable ``TOPOMASK_TOY_COUNTER`` names a file that gets one line per network batch in
``predict_step`` (cache test), and ``TOPOMASK_TOY_STEP_SLEEP_S`` slows each step as ``step_sleep_s`` does (it
overrides it) without being a config key: a run slowed that way to be signalled mid-job has the config hash of
the unslowed rerun and reference runs (kill tests).
"""

from __future__ import annotations

import os
import time
from typing import Any

import lightning.pytorch as pl
import numpy as np
import torch
from omegaconf import DictConfig
from torch.utils.data import DataLoader, Dataset

SPLIT_OFFSET = {"original": 0.0, "near": 0.5, "farA": 1.0, "farB": 1.5, "farC": 2.0}
N_FEATURES = 4


def _toy(cfg: DictConfig, key: str, default: Any) -> Any:
    toy = cfg.get("toy") or {}
    return toy.get(key, default)


def _frames(cfg: DictConfig, part: str) -> tuple[np.ndarray, np.ndarray]:
    """Deterministic (x (N, 4), y (N,)) for one split part; the val part is shifted per split."""
    rng = np.random.default_rng(0 if part == "train" else 1)
    n = 64 if part == "train" else 16
    x = rng.normal(size=(n, N_FEATURES)).astype(np.float32)
    if part == "val":
        x += SPLIT_OFFSET[cfg.split.name]
    w = np.array([1.0, -2.0, 0.5, 0.0], dtype=np.float32)
    y = (x @ w > 0).astype(np.float32)
    return x, y


class _Frames(Dataset):
    def __init__(self, x: np.ndarray, y: np.ndarray) -> None:
        self.x, self.y = torch.from_numpy(x), torch.from_numpy(y)

    def __len__(self) -> int:
        return len(self.y)

    def __getitem__(self, i: int) -> dict[str, Any]:
        return {"key": i, "x": self.x[i], "y": self.y[i]}


class ToyDataModule(pl.LightningDataModule):
    def __init__(self, cfg: DictConfig) -> None:
        super().__init__()
        self.cfg = cfg

    def train_dataloader(self) -> DataLoader:
        return DataLoader(_Frames(*_frames(self.cfg, "train")), batch_size=8, shuffle=False)

    def predict_dataloader(self) -> DataLoader:
        return DataLoader(_Frames(*_frames(self.cfg, "val")), batch_size=4, shuffle=False)


class ToyModule(pl.LightningModule):
    def __init__(self, lr: float, step_sleep_s: float) -> None:
        super().__init__()
        self.save_hyperparameters()
        self.linear = torch.nn.Linear(N_FEATURES, 1)

    def training_step(self, batch: dict[str, Any], batch_idx: int) -> torch.Tensor:
        if self.hparams.step_sleep_s:
            time.sleep(self.hparams.step_sleep_s)
        logits = self.linear(batch["x"]).squeeze(-1)
        loss = torch.nn.functional.binary_cross_entropy_with_logits(logits, batch["y"])
        self.log("loss", loss)
        return loss

    def predict_step(self, batch: dict[str, Any], batch_idx: int) -> dict[int, dict[str, torch.Tensor]]:
        counter = os.environ.get("TOPOMASK_TOY_COUNTER")
        if counter:
            with open(counter, "a") as fh:
                fh.write(f"{batch_idx}\n")
        prob = torch.sigmoid(self.linear(batch["x"]).squeeze(-1))
        return {int(k): {"prob": p} for k, p in zip(batch["key"], prob)}

    def configure_optimizers(self) -> torch.optim.Optimizer:
        return torch.optim.SGD(self.parameters(), lr=self.hparams.lr)


def fingerprint(cfg: DictConfig) -> str:
    return f"toy-v1-{_toy(cfg, 'data_version', 1)}"


def prepare(cfg: DictConfig) -> dict[str, Any]:
    x_train, _ = _frames(cfg, "train")
    x_val, _ = _frames(cfg, "val")
    return {"n_train": len(x_train), "n_val": len(x_val), "overlap_5m": 1.0 / (1.0 + SPLIT_OFFSET[cfg.split.name])}


def datamodule(cfg: DictConfig) -> ToyDataModule:
    return ToyDataModule(cfg)


def module(cfg: DictConfig) -> ToyModule:
    if _toy(cfg, "fail_split", None) == cfg.split.name:
        raise RuntimeError(f"toy failure requested for split {cfg.split.name}")
    step_sleep_s = float(os.environ.get("TOPOMASK_TOY_STEP_SLEEP_S", _toy(cfg, "step_sleep_s", 0.0)))
    return ToyModule(lr=float(_toy(cfg, "lr", 0.5)), step_sleep_s=step_sleep_s)


def decode(raw: dict[int, dict[str, np.ndarray]], output_type: str, decode: dict, cfg: DictConfig) -> dict:
    """Per frame: the thresholded prediction (mask: tau; bezier: 0.5; fusion: their mean)."""
    tau = {"mask": decode["tau"], "bezier": 0.5, "fusion": (decode["tau"] + 0.5) / 2}[output_type]
    return {key: float(out["prob"] > tau) for key, out in raw.items()}


def ground_truth(cfg: DictConfig) -> dict[int, float]:
    _, y = _frames(cfg, "val")
    return {i: float(v) for i, v in enumerate(y)}


def baselines(gt: dict[int, float], baseline_type: str, cfg: DictConfig) -> dict:
    """The toy's reference predictions for the val frames of ``gt``: ``empty`` predicts 0 everywhere,
    ``constant`` the majority training label, ``retrieval`` the label of the nearest training frame."""
    x_train, y_train = _frames(cfg, "train")
    x_val, _ = _frames(cfg, "val")
    if baseline_type == "empty":
        return {key: 0.0 for key in gt}
    if baseline_type == "constant":
        return {key: float(y_train.mean() >= 0.5) for key in gt}
    if baseline_type == "retrieval":
        nearest = np.linalg.norm(x_val[:, None] - x_train[None], axis=-1).argmin(axis=1)
        return {key: float(y_train[nearest[key]]) for key in gt}
    raise ValueError(f"toy pipeline: unknown baseline {baseline_type!r}")


def evaluate(gt: dict[int, float], pred: dict[int, float], topology: str, range_name: str | None = None
             ) -> dict[str, float]:
    """Accuracy-derived scores in [0, 1], shaped like the evaluator's output (``range_name``, bound by
    ``conf/run.yaml`` for the real evaluator's lane-raster IoU, has no meaning here)."""
    acc = float(np.mean([pred[k] == gt[k] for k in gt]))
    top = {"v1.1": 0.5, "remapped": 0.8, "fixed": 0.9}[topology] * acc
    return {"DET_l": acc, "DET_l_ch": acc**0.5, "TOP_ll": top, "OLS_l": (acc + acc**0.5 + top**0.5) / 3}
