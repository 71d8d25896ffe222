"""Learning curves: held-out val scores of one training run at fixed step counts, beside the baselines.

For each ``--sensors`` choice the harness's own stack (``topomask.harness.stack``: the dataset and
GT of the composed config, ``OpenLaneV2DataModule``, ``module_from_config``) trains one run of
``max(--steps)`` optimisation steps with a Lightning Trainer built from ``cfg.trainer`` (precision
included). After each step count in ``--steps`` the training clock is paused and every
``--val-stride``-th val keyframe is pushed through the network; the ``bezier``, ``mask`` and
``fusion`` outputs are decoded with ``cfg.decode`` and scored in the v1.1 topology mode. The
empty / constant / retrieval baselines (``topomask.baselines``) are scored on the same frames.

``--set bev.weights=synthetic`` starts from the harness's synthetic pre-training run (``topomask.harness.pretrain``;
trained first into the runs folder if it has no record yet), as a ``python -m topomask.run`` job would.

One run is evaluated along the way, so a point at ``n`` steps has the learning rate schedule of a
``max(--steps)``-step run (warm-up, then poly decay to 0 at the last step), not that of a run
trained for ``n`` steps. "Training minutes" is the wall time of the optimisation steps on this
machine (data loading included, evaluation excluded).

Writes ``<out>/learning_curve.csv`` (one row per sensor x start x step x output; ``start`` is ``synthetic`` under
``bev.weights=synthetic``, else ``random``) and
``<out>/learning_curve.png`` (DET_l, DET_l_ch, TOP_ll, OLS_l against steps and training minutes,
baselines as horizontal lines), and prints the Markdown table.

Example::

    python benchmarks/learning_curve.py --steps 200 400 800 1200 --sensors camera camera_lidar \\
        --out docs/model

``--combine DIR=START ...`` draws the curves of earlier runs' folders in one figure and table instead of training
(``START`` names the start of a folder whose CSV has no ``start`` column), e.g. the same recipe from random weights
and from the synthetic pre-training, run as two processes.
"""

from __future__ import annotations

import argparse
import contextlib
import time
from pathlib import Path
from typing import Any

import lightning.pytorch as pl
import pandas as pd
import torch
from hydra import compose, initialize_config_dir
from omegaconf import DictConfig, OmegaConf

from topomask.harness import pretrain, stack
from topomask.harness.resolvers import CONF_DIR, register_resolvers
from topomask.lit.datamodule import collate
from topomask.lit.module import raw_frame_outputs

METRICS = ("DET_l", "DET_l_ch", "TOP_ll", "OLS_l", "IoU_lane")
OUTPUTS = ("bezier", "mask", "fusion")
BASELINES = ("empty", "constant", "retrieval")


def composed(overrides: list[str]) -> DictConfig:
    register_resolvers()
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return compose(config_name="run", overrides=overrides)


class CurvePoints(pl.Callback):
    """Pause at the given global steps, score the val frames, record the training wall time so far."""

    def __init__(self, steps: list[int], score: Any) -> None:
        self.steps, self.score = set(steps), score
        self.rows: list[dict[str, Any]] = []
        self.train_s = 0.0
        self._resumed = 0.0

    def on_train_start(self, trainer: pl.Trainer, pl_module: pl.LightningModule) -> None:
        self._resumed = time.perf_counter()

    def on_train_batch_end(self, trainer: pl.Trainer, pl_module: pl.LightningModule, outputs: Any, batch: Any,
                           batch_idx: int) -> None:
        step = trainer.global_step
        if step not in self.steps:
            return
        self.train_s += time.perf_counter() - self._resumed
        start = time.perf_counter()
        metrics = self.score(trainer, pl_module)
        trainer.should_stop = step >= max(self.steps)
        loss = float(trainer.callback_metrics.get("train/loss", float("nan")))
        eval_s = time.perf_counter() - start
        print(f"step {step:5d}  train {self.train_s / 60:5.1f} min  loss {loss:7.2f}  eval {eval_s:4.0f} s  "
              + "  ".join(f"{o} DET_l {100 * metrics[o]['DET_l']:.1f} OLS_l {100 * metrics[o]['OLS_l']:.1f} "
                          f"IoU {100 * metrics[o]['IoU_lane']:.1f}" for o in OUTPUTS), flush=True)
        for output, values in metrics.items():
            self.rows.append({"step": step, "train_min": self.train_s / 60, "loss": loss, "output": output, **values})
        self._resumed = time.perf_counter()


def scores(gt: dict, submission: dict, cfg: DictConfig) -> dict[str, float]:
    """The OpenLane-V2 metrics (v1.1 topology) and the lane-raster IoU of one submission."""
    result = stack.evaluate(gt, submission, topology="v1.1", range_name=cfg.range.name)
    return {m: float(result[m]) for m in METRICS}


def val_scorer(cfg: DictConfig, datamodule: Any, stride: int) -> Any:
    """A callable (trainer, module) -> ``{output: {metric: value}}`` on every ``stride``-th val keyframe."""
    gt_all = stack.ground_truth(cfg)
    keys = sorted(gt_all)[::stride]
    gt = {k: gt_all[k] for k in keys}
    decode = OmegaConf.to_container(cfg.decode, resolve=True)
    datamodule.setup("validate")
    dataset = datamodule.datasets["val"]
    index = {k: i for i, k in enumerate(dataset.keys)}
    subset = torch.utils.data.Subset(dataset, [index[k] for k in keys])
    loader = torch.utils.data.DataLoader(subset, batch_size=datamodule.batch_size, shuffle=False,
                                         collate_fn=collate)
    bf16 = str(cfg.trainer.precision).startswith("bf16")

    def score(trainer: pl.Trainer, module: pl.LightningModule) -> dict[str, dict[str, float]]:
        module.eval()
        raw: dict = {}
        with torch.no_grad(), torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
            for batch in loader:
                raw.update(raw_frame_outputs(module(batch), list(batch["keys"])))
        module.train()
        return {o: scores(gt, stack.decode(raw, o, decode, cfg), cfg) for o in OUTPUTS}

    return score, gt


def baseline_rows(cfg: DictConfig, gt: dict) -> list[dict[str, Any]]:
    """The empty / constant / retrieval baselines on exactly the scored val frames (v1.1)."""
    return [{"output": name, **scores(gt, stack.baselines(gt, baseline_type=name, cfg=cfg), cfg)} for name in BASELINES]


def run_curve(overrides: list[str], steps: list[int], stride: int, baselines: bool = True,
              schedule: int | None = None) -> tuple[list[dict], list[dict], DictConfig]:
    """One training run scored after each of ``steps``; ``schedule`` is the run's length for the learning-rate
    schedule (default ``max(steps)``: training ends there; a longer schedule stops early at ``max(steps)``)."""
    schedule = max(schedule or 0, max(steps))
    cfg = composed([*overrides, f"trainer.max_steps={schedule}"])
    pl.seed_everything(int(cfg.seed), workers=True, verbose=False)
    datamodule = stack.datamodule(cfg)
    module = stack.module(cfg)
    if pretrain.wants_pretraining(cfg):  # bev.weights=synthetic: the harness's pre-training run (made if missing)
        facts = pretrain.load_pretrained(module, pretrain.pretrained_run(cfg))
        print(f"starting from {facts['run']} ({facts['loaded']} of {facts['entries']} entries)", flush=True)
    score, gt = val_scorer(cfg, datamodule, stride)
    points = CurvePoints(steps, score)
    trainer = pl.Trainer(accelerator="cpu", devices=1, max_steps=schedule, precision=cfg.trainer.precision,
                         gradient_clip_val=cfg.trainer.gradient_clip_val, logger=False, enable_checkpointing=False,
                         enable_progress_bar=False, enable_model_summary=False, limit_val_batches=0,
                         num_sanity_val_steps=0, callbacks=[points])
    trainer.fit(module, datamodule=datamodule)
    return points.rows, baseline_rows(cfg, gt) if baselines else [], cfg


def trained_curves(args: argparse.Namespace) -> tuple[pd.DataFrame, pd.DataFrame]:
    """One run per ``--sensors`` choice: the curve rows and the baseline rows."""
    torch.set_num_threads(args.threads)
    rows, bases = [], []
    for sensor in args.sensors:
        overrides = [f"sensor={sensor}", *args.set]
        print(f"== {' '.join(overrides)}", flush=True)
        curve, base, cfg = run_curve(overrides, sorted(args.steps), args.val_stride, not args.no_baselines,
                                     args.schedule)
        start = pretrain.SYNTHETIC_WEIGHTS if pretrain.wants_pretraining(cfg) else "random"
        rows += [{"sensor": sensor, "start": start, **r} for r in curve]
        bases += [{"sensor": sensor, **b} for b in base]
    return pd.DataFrame(rows), pd.DataFrame(bases)


def combined(folders: list[str]) -> tuple[pd.DataFrame, pd.DataFrame]:
    """The rows of earlier runs' ``DIR=START`` folders, one frame; the first folder's baselines that has any
    (every run scores them on the same frames of the same config)."""
    frames, bases = [], []
    for item in folders:
        folder, _, start = item.partition("=")
        csv = Path(folder) / "learning_curve.csv"
        if not csv.is_file():
            raise SystemExit(f"--combine {item}: {csv} does not exist (a learning_curve.py --out folder)")
        frame = pd.read_csv(csv)
        if "start" not in frame:
            if start not in ("random", pretrain.SYNTHETIC_WEIGHTS):
                raise SystemExit(f"--combine {item}: {csv} has no start column; name it: {folder}=random or "
                                 f"{folder}={pretrain.SYNTHETIC_WEIGHTS}")
            frame.insert(1, "start", start)
        frames.append(frame)
        with contextlib.suppress(FileNotFoundError, pd.errors.EmptyDataError):  # --no-baselines: an empty file
            bases.append(pd.read_csv(Path(folder) / "learning_curve_baselines.csv"))
    return pd.concat(frames, ignore_index=True), bases[0] if bases else pd.DataFrame()


def markdown(frame: pd.DataFrame) -> str:
    """A Markdown table of ``frame`` (pandas' ``to_markdown`` needs the optional ``tabulate``)."""
    lines = ["| " + " | ".join(map(str, frame.columns)) + " |", "|" + "---|" * len(frame.columns)]
    lines += ["| " + " | ".join(map(str, row)) + " |" for row in frame.itertuples(index=False)]
    return "\n".join(lines)


def plot(frame: pd.DataFrame, baselines: pd.DataFrame, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, len(METRICS), figsize=(3.6 * len(METRICS), 7), squeeze=False)
    styles = {"bezier": "tab:blue", "mask": "tab:orange", "fusion": "tab:green"}
    curves = list(dict.fromkeys(zip(frame["sensor"], frame["start"])))  # one line style per sensor x start
    dashes = dict(zip(curves, ("-", "--", "-.", ":")))
    base_colors = {"empty": "0.6", "constant": "tab:purple", "retrieval": "tab:red"}
    for row, x in enumerate(("step", "train_min")):
        for col, metric in enumerate(METRICS):
            ax = axes[row, col]
            for (sensor, start, output), part in frame.groupby(["sensor", "start", "output"], sort=False):
                ax.plot(part[x], 100 * part[metric], dashes.get((sensor, start), ":"), marker="o", ms=3,
                        color=styles[output], label=f"{output} ({sensor}, {start} start)")
            for _, base in (baselines.drop_duplicates("output") if len(baselines) else baselines).iterrows():
                ax.axhline(100 * base[metric], color=base_colors[base["output"]], lw=1, ls=":",
                           label=f"{base['output']} baseline")
            ax.set_xlabel("optimisation steps" if x == "step" else "training minutes (data loading included)")
            ax.set_title(f"{metric} (x100, held-out val)", fontsize=9)
            ax.grid(alpha=0.3)
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=5, fontsize=8)
    fig.tight_layout(rect=(0, 0.08, 1, 1))
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, nargs="+", default=[200, 400, 800, 1200])
    parser.add_argument("--sensors", nargs="+", default=["camera", "camera_lidar"],
                        choices=["camera", "camera_lidar"])
    parser.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE",
                        help="extra Hydra overrides of the run config (default: the run config's recipe)")
    parser.add_argument("--val-stride", type=int, default=1, help="score every n-th val keyframe")
    parser.add_argument("--schedule", type=int, default=None,
                        help="learning-rate schedule length in steps (default: max(--steps)); training stops at "
                             "max(--steps), so a shorter run can follow a longer run's schedule")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--no-baselines", action="store_true", help="skip the baselines (quick curves)")
    parser.add_argument("--out", type=Path, default=Path(".cache/learning_curve"))
    parser.add_argument("--combine", nargs="+", default=None, metavar="DIR=START",
                        help="draw earlier runs' folders together instead of training (START: the start of a folder "
                             "whose CSV has no start column, random | synthetic)")
    args = parser.parse_args()
    if args.combine:
        frame, baselines = combined(args.combine)
    else:
        frame, baselines = trained_curves(args)
    args.out.mkdir(parents=True, exist_ok=True)
    frame.to_csv(args.out / "learning_curve.csv", index=False, float_format="%.4f")
    baselines.to_csv(args.out / "learning_curve_baselines.csv", index=False, float_format="%.4f")
    plot(frame, baselines, args.out / "learning_curve.png")
    shown = frame.copy()
    for metric in METRICS:
        shown[metric] = (100 * shown[metric]).round(1)
    shown["train_min"] = shown["train_min"].round(1)
    print(markdown(shown.drop(columns=["loss"])))
    if len(baselines):
        base_shown = baselines.drop_duplicates("output").drop(columns=["sensor"])
        for metric in METRICS:
            base_shown[metric] = (100 * base_shown[metric]).round(1)
        print(markdown(base_shown))
    print(f"wrote {args.out / 'learning_curve.csv'} and {args.out / 'learning_curve.png'}")


if __name__ == "__main__":
    main()
