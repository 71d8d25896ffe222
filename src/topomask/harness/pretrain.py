"""Synthetic pre-training: the stronger start of ``bev.weights=synthetic``.

The paper's backbones start from ImageNet weights; at CPU scale nothing comparable exists offline. So the start
is made the way a detector is pre-trained on another dataset before it is fine-tuned: the same model, trained with
the same losses (the job's own recipe), on a synthetic world that shares nothing with the one it is then trained
and scored on but the six style archetypes' ranges (as ImageNet shares image statistics with driving images). The
node ``pretrain`` of ``conf/run.yaml``, merged over the fine-tuning job's own config, is the pre-training job's
config: by default the world of cities 6-11 (codes GLN .. LRS, ``data.world.first_city=6``) instead of 0-5
(AVN .. FRN), so every road network, drive, lane id and log id differs (``tests/harness/test_pretrain.py``
checks it), seed 0, random weights, the recipe's 1,500 steps.

It is a training run like any other (``runs/train/<hash>``, its own record, evaluation on its own world's val and
checkpoint), made on first use by the first job that asks for it and reused by every later one: seeds 0-2 of a
fine-tune share one. Its training hash enters the hash of every job that starts from it
(:func:`topomask.harness.hashing.training_view`), so a change to the pre-training is a new fine-tune. Every
parameter and buffer of the fine-tuning model whose name and shape match the pre-trained one's is loaded before
the first step (all of them when the two share the architecture: the pre-training inherits the job's sensors,
model and traffic-element branch); a resumed fine-tune reads its own checkpoint instead.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

from omegaconf import DictConfig, OmegaConf

if TYPE_CHECKING:
    from torch import nn

SYNTHETIC_WEIGHTS = "synthetic"


def wants_pretraining(cfg: DictConfig) -> bool:
    """Whether ``cfg`` starts from the synthetic pre-training (``bev.weights=synthetic``)."""
    bev = cfg.get("bev")
    return bev is not None and bev.get("weights") == SYNTHETIC_WEIGHTS


def pretraining_config(cfg: DictConfig) -> DictConfig:
    """The pre-training job's config for the fine-tuning job ``cfg``: ``cfg`` with ``cfg.pretrain`` merged over it.

    Raises:
        ValueError: ``cfg`` does not train on the synthetic world, has no ``pretrain`` node, or the node leaves
            ``bev.weights=synthetic`` (a pre-training that would need itself).
    """
    if cfg.data.get("source") != "synth":
        raise ValueError(f"bev.weights=synthetic: the pre-training world is synthetic, but data.source="
                         f"{cfg.data.get('source')!r}; valid: data=synthetic or data=synthetic_tiny, or bev.weights="
                         "null | imagenet | /path/to/resnet_state_dict.pth")
    node = cfg.get("pretrain")
    if not node:
        raise ValueError("bev.weights=synthetic needs the `pretrain` node of conf/run.yaml (the pre-training job's "
                         "settings, merged over this job's config); it is missing from this config")
    base = cfg.copy()
    OmegaConf.set_struct(base, False)  # the node may add keys (data.world) that the composed config lacks
    merged = OmegaConf.merge(base, node)
    OmegaConf.set_struct(merged, True)
    if wants_pretraining(merged):
        raise ValueError("pretrain.bev.weights must not be `synthetic` (the pre-training would start from itself); "
                         "valid: null | imagenet | /path/to/resnet_state_dict.pth")
    return merged


def pretrained_run(cfg: DictConfig, overrides: list[str] | None = None) -> Path:
    """The folder of ``cfg``'s synthetic pre-training run, trained first if no record of it exists (a training
    job like any other: ``topomask.harness.tasks.train``, which skips a finished run)."""
    from topomask.harness.tasks import train

    return train(pretraining_config(cfg), overrides).trained_dir


def load_pretrained(module: nn.Module, trained_dir: Path) -> dict[str, Any]:
    """Load into ``module`` every entry of the pre-training run ``trained_dir``'s ``checkpoints/last.ckpt`` state
    whose name and shape match; returns the facts for the record (the run, counts, what was left out).

    Raises:
        FileNotFoundError: the run has no checkpoint; ValueError: the file is not a Lightning checkpoint.
    """
    ckpt = trained_dir / "checkpoints" / "last.ckpt"
    if not ckpt.is_file():
        raise FileNotFoundError(f"{ckpt}: the synthetic pre-training run has no checkpoint to start from; delete "
                                f"{trained_dir} to pre-train it again")
    import torch  # here, not at import: validation reads wants_pretraining before torch is loaded

    try:
        state = torch.load(ckpt, map_location="cpu", weights_only=True)["state_dict"]
    except Exception as err:  # truncated file, not a checkpoint, no state_dict
        raise ValueError(f"{ckpt}: not a readable Lightning checkpoint with a state_dict ({err}); delete "
                         f"{trained_dir} to pre-train it again") from err
    own = module.state_dict()
    matched = {k: v for k, v in state.items() if k in own and tuple(own[k].shape) == tuple(v.shape)}
    module.load_state_dict(matched, strict=False)
    left_out = sorted(set(own) - set(matched))
    return {"run": str(trained_dir), "train_hash": trained_dir.name, "loaded": len(matched), "entries": len(own),
            "left_out": left_out}
