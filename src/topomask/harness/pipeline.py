"""The builders the tasks call, from ``cfg.pipeline`` (each a ``_target_`` with ``_partial_: true``).

Interface (what each target must accept and return):

* ``fingerprint(cfg) -> str``: identity of the data beyond its config (generator / GT versions);
  it enters the training hash and the data key.
* ``prepare(cfg) -> dict``: build or reuse the dataset and its ground truth for ``cfg.data`` /
  ``cfg.split`` / ``cfg.range``; return statistics of the selected split (e.g. ``overlap_5m``,
  ``n_train``, ``n_val``, ``shared_cities``).
* ``datamodule(cfg) -> LightningDataModule`` with ``train_dataloader`` and ``predict_dataloader``
  (the evaluation split).
* ``module(cfg) -> LightningModule`` whose ``predict_step(batch, batch_idx)`` returns raw per-query
  network outputs ``{frame_key: {name: tensor}}`` for the frames of the batch.
* ``decoder(raw, output_type=..., decode=..., cfg=...) -> {frame_key: frame prediction}``: turn the
  raw outputs of every frame into OpenLane-V2 predictions for one output type
  (``bezier`` | ``mask`` | ``fusion``) under the ``decode`` settings (τ, proposals, post-processing).
* ``ground_truth(cfg) -> dict``: the OpenLane-V2 GT frames of the evaluation split.
* ``evaluator(gt, pred, topology=mode) -> dict``: ``topomask.metrics.evaluate``.
* ``baselines(gt, baseline_type=..., cfg=...) -> prediction`` (optional): a reference prediction for
  exactly the frames of ``gt`` (what ``ground_truth`` returned), in the form ``decoder`` returns, for
  each name in ``cfg.baselines.types`` (topomask: ``empty`` | ``constant`` | ``retrieval``,
  :mod:`topomask.baselines`). A pipeline without it scores no baselines.
* ``predict_data(cfg, part) -> (LightningDataModule, frame keys)`` (optional, ``task=predict``): a
  DataModule whose ``predict_dataloader`` yields the frames of ``part`` (train | val | test; test frames may
  carry no annotation), and the keys of those frames (the frames a submission must cover).

The defaults in ``conf/run.yaml`` point at ``topomask.harness.stack`` (topomask's own stack);
tests point them at small real Lightning models.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Final

from hydra.errors import InstantiationException
from hydra.utils import instantiate
from omegaconf import DictConfig

BUILDERS: Final[tuple[str, ...]] = (
    "fingerprint", "prepare", "datamodule", "module", "decoder", "ground_truth", "evaluator", "baselines",
    "predict_data",
)


def builder(cfg: DictConfig, name: str) -> Callable[..., Any]:
    """The callable ``cfg.pipeline.<name>``; a missing implementation names the target."""
    if name not in BUILDERS:
        raise KeyError(f"unknown pipeline builder {name!r}; expected one of {list(BUILDERS)}")
    node = cfg.pipeline[name]
    try:
        return instantiate(node)
    except InstantiationException as err:
        raise ImportError(f"pipeline.{name}: cannot load {node._target_!r} ({err})") from err


def data_fingerprint(cfg: DictConfig) -> str | None:
    """``pipeline.fingerprint(cfg)``, or None when the pipeline has no fingerprint builder."""
    if "fingerprint" not in cfg.get("pipeline", {}):
        return None
    return str(builder(cfg, "fingerprint")(cfg))


def baseline_types(cfg: DictConfig) -> list[str]:
    """The baselines to score with every evaluation: ``cfg.baselines.types`` when the pipeline has a
    ``baselines`` builder, else none. Names must be baselines the tables know
    (:data:`topomask.baselines.BASELINE_TYPES`, never a learned output type's name). Called
    before any work starts (train / eval), so a typo fails before training, not after it."""
    if "baselines" not in (cfg.get("pipeline") or {}):
        return []
    from topomask.baselines import BASELINE_TYPES

    names = [str(n) for n in ((cfg.get("baselines") or {}).get("types") or [])]
    unknown = [n for n in names if n not in BASELINE_TYPES]
    if unknown:
        raise ValueError(f"baselines.types: unknown baseline(s) {unknown}; valid choices: {', '.join(BASELINE_TYPES)}")
    return names
