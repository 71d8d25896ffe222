"""Hashes of the resolved config that key training runs and eval runs.

A training run is identified by the resolved values of its training-relevant keys only
(``cfg.hashing.train_keys``, minus the execution-only keys in ``hashing.trainer_exclude`` /
``hashing.data_exclude``), plus the pipeline's data fingerprint (generator / GT versions).
The traffic-element group ``te`` enters the hash only when ``te.enabled`` is true: with the branch off
the model, data and losses are exactly the lane-only ones, so a lane-only run keeps the hash (and the
record) it had before the branch existed. A run that starts from the synthetic pre-training (``bev.weights=
synthetic``) adds the pre-training run's hash (:mod:`topomask.harness.pretrain`).
Decoding, topology mode, output types, loggers, launchers, paths and the sweep name are left out,
so two tables that need the same training share one run, whatever order or file the overrides
came from. An eval run is keyed by the training hash plus the
eval-time keys (decode, topology, output). DomainBed keys jobs the same way (md5 of sorted args).
"""

from __future__ import annotations

import hashlib
import json
from typing import Any, Final

from omegaconf import DictConfig, OmegaConf

from topomask.harness.pipeline import data_fingerprint
from topomask.harness.pretrain import pretraining_config, wants_pretraining

HASH_LENGTH: Final[int] = 16
EVAL_KEYS: Final[tuple[str, ...]] = ("decode", "topology", "output")


def digest(obj: Any) -> str:
    """Hex SHA-256 (first ``HASH_LENGTH`` chars) of the canonical JSON of ``obj``."""
    text = json.dumps(obj, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:HASH_LENGTH]


def _resolved(cfg: DictConfig) -> dict[str, Any]:
    return OmegaConf.to_container(cfg, resolve=True, throw_on_missing=False)  # type: ignore[return-value]


def training_view(cfg: DictConfig) -> dict[str, Any]:
    """The training-relevant part of ``cfg`` (resolved), as hashed by :func:`train_hash`."""
    full = _resolved(cfg)
    hashing = full["hashing"]
    view: dict[str, Any] = {}
    for key in hashing["train_keys"]:
        if key not in full:
            continue
        if key == "te" and not (isinstance(full[key], dict) and full[key].get("enabled")):
            continue
        value = full[key]
        if key == "trainer" and isinstance(value, dict):
            value = {k: v for k, v in value.items() if k not in hashing["trainer_exclude"]}
        if key == "pipeline" and isinstance(value, dict):
            value = {k: v for k, v in value.items() if k in hashing["pipeline_keys"]}
        if key == "data" and isinstance(value, dict):
            value = {k: v for k, v in value.items() if k not in hashing["data_exclude"]}
        view[key] = value
    fingerprint = data_fingerprint(cfg)
    if fingerprint is not None:
        view["data_fingerprint"] = fingerprint
    if wants_pretraining(cfg):  # the start is the pre-training run: its identity is part of this one's
        view["pretraining"] = train_hash(pretraining_config(cfg))
    return view


def train_hash(cfg: DictConfig) -> str:
    """Hash of the training-relevant config: the identity of a training run."""
    return digest(training_view(cfg))


def _resolved_key(cfg: DictConfig, key: str) -> Any:
    """``_resolved(cfg).get(key)`` without resolving the rest of ``cfg`` (a report resolves two configs per cell,
    and the whole config's resolution was most of a report's time)."""
    if OmegaConf.is_missing(cfg, key):  # before `in`, which is False for a missing value
        return "???"  # what to_container(throw_on_missing=False) leaves for it
    if key not in cfg:
        return None
    value = cfg[key]  # interpolations resolve against the whole config
    return OmegaConf.to_container(value, resolve=True, throw_on_missing=False) if OmegaConf.is_config(value) else value


def eval_view(cfg: DictConfig, trained: str) -> dict[str, Any]:
    """The eval-time part of ``cfg`` plus the hash of the training run ``trained`` it applies to."""
    view = {key: _resolved_key(cfg, key) for key in EVAL_KEYS}
    view["train_hash"] = trained
    return view


def eval_hash(cfg: DictConfig, trained: str) -> str:
    """Hash of (training run, decode settings, topology modes, output types)."""
    return digest(eval_view(cfg, trained))
