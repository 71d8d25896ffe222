"""Build the TopoMaskV3 LightningModule from the composed Hydra config.

Config groups read here (``conf/``):

* ``model`` (``tiny`` | ``paper``): ``decoder`` sizes, ``loss`` (points, no-object weight, λ),
  ``optim`` (AdamW, warm-up + poly), ``predict_top_k``;
* ``attention`` (``ma`` | ``bda``): ``name`` and, for BDA, ``points`` per control point;
* ``matcher`` (``mm`` | ``ml1m``): ``name`` and the cost weights;
* ``heads``: ``offset``, ``height``, ``bezier`` switches (``heads=topobda``: Bezier on, offset / height off);
  the class and mask heads are always built: every matcher costs the predicted masks (Mask2Former's matcher,
  and TopoBDA's instance-mask auxiliary with ML1M), so a Bezier-only model keeps the mask head for training
  and leaves it out of its outputs instead (``arch=topobda`` sets ``output=bezier``; TopoBDA);
* ``bev`` / ``sensor`` (the BEV encoder's groups): ``bev.preset`` and ``sensor.use_lidar``;
* ``te`` (``off`` | ``on``, optional): the traffic-element branch when ``te.enabled`` (:func:`te_branch_from_config`);
  absent or off, nothing of it is built.

Invalid combinations (BDA or ML1M without the Bezier head) raise ``ValueError`` naming the keys.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from torch import nn

from topomask.lit.module import TopoMaskModule
from topomask.lit.optim import OptimSettings
from topomask.model.criterion import LossWeights, SetCriterion
from topomask.model.matcher import build_matcher
from topomask.model.te import TeBranch, TeLossWeights
from topomask.model.te.backbone import TeBackbone
from topomask.model.te.criterion import TeCriterion, TeMatcher
from topomask.model.te.detector import TeDetector
from topomask.model.te.dn import DnSettings
from topomask.model.topomaskv3 import TopoMaskV3, resolve_bezier_head


def _plain(node: Any) -> dict[str, Any]:
    if node is None:
        return {}
    if hasattr(node, "items"):
        try:
            from omegaconf import OmegaConf

            if OmegaConf.is_config(node):
                return OmegaConf.to_container(node, resolve=True)  # type: ignore[return-value]
        except ImportError:
            pass
        return dict(node)
    raise TypeError(f"expected a mapping, got {type(node).__name__}")


def check_switches(attention: str, matcher: str, bezier_head: bool | None) -> None:
    """Raise ``ValueError`` for switch combinations the method cannot run.

    ``bezier_head=None`` means "on exactly when attention=bda needs it" (:func:`resolve_bezier_head`).
    """
    if bezier_head is False and attention == "bda":
        raise ValueError("attention=bda needs the Bezier head, but heads.bezier=false; "
                         "use heads.bezier=true or attention=ma")
    if attention not in ("ma", "bda"):
        raise ValueError(f"attention={attention!r} is not a valid choice; valid choices: ma, bda")
    if matcher not in ("mm", "ml1m"):
        raise ValueError(f"matcher={matcher!r} is not a valid choice; valid choices: mm, ml1m")
    if not resolve_bezier_head(attention, bezier_head) and matcher == "ml1m":
        raise ValueError("matcher=ml1m adds a Bezier L1 cost and needs the Bezier head, but heads.bezier=false; "
                         "use heads.bezier=true or matcher=mm")


def decoder_from_config(model: Mapping, attention: Mapping, heads: Mapping, in_channels: list[int]) -> TopoMaskV3:
    """The lane decoder for the ``model`` preset, ``attention`` kind and ``heads`` switches."""
    kwargs = dict(_plain(model).get("decoder", {}))
    attention, heads = _plain(attention), _plain(heads)
    if "points" in attention:
        kwargs["bda_points"] = int(attention["points"])
    return TopoMaskV3(in_channels, attention=attention["name"], offset_head=bool(heads.get("offset", True)),
                      height_head=bool(heads.get("height", True)), bezier_head=heads.get("bezier"), **kwargs)


def criterion_from_config(model: Mapping, matcher: Mapping) -> SetCriterion:
    """The set criterion (and its matcher) of the ``model`` preset with the ``matcher`` kind."""
    loss, matcher = _plain(model).get("loss", {}), _plain(matcher)
    num_points = int(loss.get("num_points", 12544))
    costs = {k: float(matcher[k]) for k in ("cost_class", "cost_mask", "cost_dice", "cost_reg") if k in matcher}
    hungarian = build_matcher(matcher["name"], num_points=num_points, **costs)
    return SetCriterion(hungarian, LossWeights(**loss.get("weights", {})),
                        no_object_weight=float(loss.get("no_object_weight", 0.1)), num_points=num_points,
                        oversample_ratio=float(loss.get("oversample_ratio", 3.0)),
                        importance_ratio=float(loss.get("importance_ratio", 0.75)))


def bev_channels(encoder: nn.Module) -> list[int]:
    """Channels of the three BEV scales of ``topomask.model.bev.BevEncoder`` (``C_BEV`` each)."""
    return [int(encoder.collapse[1].num_features)] * 3


def bev_encoder_from_config(cfg: Mapping) -> nn.Module:
    """The BEV encoder of ``cfg.bev``.

    Either its ``_target_`` form (``conf/bev/*.yaml``, instantiated by Hydra; ``cfg`` resolved) or
    ``{preset, overrides}``: ``topomask.model.bev.build_encoder(preset, use_lidar=sensor.use_lidar, **overrides)``.
    """
    bev, sensor = _plain(cfg["bev"]), _plain(cfg.get("sensor"))
    if "_target_" in bev:
        from hydra.utils import instantiate

        return instantiate(bev)
    from topomask.model.bev import build_encoder

    return build_encoder(bev["preset"], use_lidar=bool(sensor.get("use_lidar", False)), **bev.get("overrides", {}))


def te_branch_from_config(te: Mapping, lane_dim: int) -> TeBranch:
    """The traffic-element branch of ``te`` (``conf/te/on.yaml``): ``sizes[size]`` (backbone, widths, layers,
    queries, topology projection), ``dn``, ``matcher`` costs, ``loss.weights``, ``backbone_lr_mult`` and
    ``lr_mult``.

    Raises:
        ValueError: ``te.size`` is not one of ``te.sizes``.
    """
    te = _plain(te)
    sizes = te.get("sizes", {})
    if te.get("size") not in sizes:
        raise ValueError(f"te.size={te.get('size')!r} is not one of te.sizes: {sorted(sizes)}")
    size = dict(sizes[te["size"]])
    backbone = dict(size.pop("backbone"))
    topology_dim = int(size.pop("topology_dim"))
    detector = TeDetector(TeBackbone(backbone["depth"], backbone.get("weights"), backbone.get("channels") or ()),
                          dn=DnSettings(**te.get("dn", {})), **{k: int(v) for k, v in size.items()})
    criterion = TeCriterion(TeMatcher(**te.get("matcher", {})), TeLossWeights(**te.get("loss", {}).get("weights", {})))
    return TeBranch(detector, lane_dim, topology_dim, criterion, float(te.get("backbone_lr_mult", 0.1)),
                    float(te.get("lr_mult", 1.0)))


def module_from_config(cfg: Mapping, bev_encoder: nn.Module | None = None, val_scorer: Any = None) -> TopoMaskModule:
    """The LightningModule of ``cfg``; ``bev_encoder`` defaults to the one ``cfg.bev`` / ``cfg.sensor`` describe."""
    heads = _plain(cfg["heads"])
    check_switches(_plain(cfg["attention"])["name"], _plain(cfg["matcher"])["name"], heads.get("bezier"))
    encoder = bev_encoder if bev_encoder is not None else bev_encoder_from_config(cfg)
    model = _plain(cfg["model"])
    decoder = decoder_from_config(model, cfg["attention"], heads, bev_channels(encoder))
    criterion = criterion_from_config(model, cfg["matcher"])
    optim = model.get("optim", {})
    if "betas" in optim:
        optim["betas"] = tuple(optim["betas"])
    te_cfg = _plain(cfg.get("te"))
    te = None
    if te_cfg.get("enabled"):
        te = te_branch_from_config(te_cfg, decoder.decoder.query_feat.embedding_dim)
    return TopoMaskModule(encoder, decoder, criterion, OptimSettings(**optim),
                          predict_top_k=model.get("predict_top_k"), val_scorer=val_scorer, te=te,
                          te_top_k=te_cfg.get("predict_top_k"))
