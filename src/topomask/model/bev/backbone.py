"""Perspective-view image backbone: a torchvision ResNet-18/34/50 trunk and an FPN at strides 8, 16 and 32.

The paper uses ResNet-50 with PV features at 1/8, 1/16 and 1/32 (supplementary "Architecture Hyperparameters").
It cites torchvision's ResNet50 and scales the PV backbone's learning rate by 0.1 ("Optimization Parameters"),
which implies ImageNet-pretrained weights, so ``bev=paper`` loads torchvision's ``IMAGENET1K_V1`` (mmdet's
``torchvision://resnet50``, the ``pretrained`` of BEVDet's and TopoNet's R50 configs) through torchvision's own
weights API, or the same weights from a local ``state_dict`` file.
The FPN is torchvision's ``FeaturePyramidNetwork`` on ``layer2``/``layer3``/``layer4`` (top-down pathway with
lateral 1x1 and output 3x3 convolutions, as in Lin et al. and Mask2Former's / BEVDet's R50-FPN).
"""

from __future__ import annotations

import os
from collections import OrderedDict
from pathlib import Path
from urllib.parse import urlparse

import torch
from torch import Tensor, nn
from torchvision import models
from torchvision.models._utils import IntermediateLayerGetter
from torchvision.ops import FeaturePyramidNetwork

RESNETS = {
    "resnet18": (models.resnet18, models.ResNet18_Weights.IMAGENET1K_V1, (128, 256, 512)),
    "resnet34": (models.resnet34, models.ResNet34_Weights.IMAGENET1K_V1, (128, 256, 512)),
    "resnet50": (models.resnet50, models.ResNet50_Weights.IMAGENET1K_V1, (512, 1024, 2048)),
}
FPN_STRIDES = (8, 16, 32)
IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


class BackboneWeightsError(RuntimeError):
    """The ImageNet weights could not be fetched (no network and no cached file)."""


def imagenet_checkpoint_path(depth: str) -> Path:
    """Where torchvision caches (and looks for) the ``depth`` ImageNet file:
    ``$TORCH_HOME/hub/checkpoints/<file name of the weights URL>``."""
    _, imagenet, _ = RESNETS[depth]
    return Path(torch.hub.get_dir()) / "checkpoints" / Path(urlparse(imagenet.url).path).name


def _imagenet_resnet(depth: str) -> nn.Module:
    """``torchvision.models.<depth>(weights=IMAGENET1K_V1)``: downloads the file once into the torch hub cache.

    Raises:
        BackboneWeightsError: the download failed (``URLError`` / ``OSError`` without a network, or a
            ``RuntimeError`` from a truncated or corrupt file); the message names both ways to provide weights.
    """
    build, imagenet, _ = RESNETS[depth]
    try:
        return build(weights=imagenet)
    except (OSError, RuntimeError) as err:  # urllib's URLError is an OSError
        raise BackboneWeightsError(
            f"bev.weights=imagenet: could not fetch the torchvision {depth} ImageNet weights from {imagenet.url} "
            f"({type(err).__name__}: {err}). Either run where that URL can be downloaded or place the file at "
            f"{imagenet_checkpoint_path(depth)} ($TORCH_HOME/hub/checkpoints/), or pass a local file with "
            f"bev.weights=/path/to/{depth}_state_dict.pth (a torchvision {depth} state_dict); "
            "bev.weights=null trains from random weights."
        ) from err


def load_resnet(depth: str, weights: str | os.PathLike[str] | None) -> nn.Module:
    """A torchvision ResNet with ``weights``: ``None`` (random init), ``"imagenet"`` (torchvision download), a
    path to a local ``state_dict`` file (a torchvision ResNet checkpoint; ``fc.*`` keys may be absent), or
    ``"synthetic"``: random init here, the whole model's state then loaded from its synthetic pre-training run by
    the harness before the first step (:mod:`topomask.harness.pretrain`).

    Raises:
        ValueError: unknown ``depth``; FileNotFoundError: the weights file does not exist;
        RuntimeError: the file's keys do not match the ResNet trunk;
        BackboneWeightsError: ``"imagenet"`` could not be downloaded (see :func:`_imagenet_resnet`).
    """
    if depth not in RESNETS:
        raise ValueError(f"backbone depth must be one of {sorted(RESNETS)}, got {depth!r}")
    build, _, _ = RESNETS[depth]
    if weights is None or weights == "synthetic":
        return build(weights=None)
    if weights == "imagenet":
        return _imagenet_resnet(depth)
    path = Path(weights)
    if not path.is_file():
        raise FileNotFoundError(f"backbone weights file {path} does not exist (expected a {depth} state_dict)")
    net = build(weights=None)
    state = torch.load(path, map_location="cpu", weights_only=True)
    if isinstance(state, dict) and "state_dict" in state:
        state = state["state_dict"]
    try:
        missing, unexpected = net.load_state_dict(state, strict=False)
    except RuntimeError as err:  # shape mismatches (e.g. a ResNet-18 file for a ResNet-50)
        raise RuntimeError(f"backbone weights {path} do not fit {depth}: {str(err)[:300]}") from None
    missing = [k for k in missing if not k.startswith("fc.")]
    if missing or unexpected:
        raise RuntimeError(
            f"backbone weights {path} do not fit {depth}: missing {missing[:5]}, unexpected {list(unexpected)[:5]}"
        )
    return net


class ResNetFPN(nn.Module):
    """ResNet trunk + FPN. Input ``(B, 3, H, W)`` ImageNet-normalised; output ``{8, 16, 32}`` stride -> features
    ``(B, out_channels, H / s, W / s)``.

    ``body`` is the (optionally pretrained) ResNet trunk, the "PV backbone" of the paper's learning-rate rule;
    ``fpn`` is the randomly initialised neck (mmdet's ``img_neck``), see :mod:`topomask.lit.optim`.

    Args:
        depth: ``"resnet18"``, ``"resnet34"`` or ``"resnet50"``.
        weights: ``None``, ``"imagenet"`` or a local state_dict path (see :func:`load_resnet`).
        out_channels: FPN channels (256 at paper scale).
        frozen_stages: mmdet's ``frozen_stages``: 0 trains the whole trunk; 1 freezes the stem (``conv1``, ``bn1``)
            and ``layer1``; ``k`` freezes up to ``layer<k>``. Frozen layers keep no activations for backward.
        norm_eval: the trunk's BatchNorm layers stay in eval mode (running statistics frozen) with their affine
            parameters frozen, as TopoNet trains its ResNet-50 (``norm_eval=True``, ``norm_cfg=dict(type='BN',
            requires_grad=False)``).
    """

    def __init__(self, depth: str = "resnet50", weights: str | None = None, out_channels: int = 256,
                 frozen_stages: int = 0, norm_eval: bool = False) -> None:
        super().__init__()
        if not 0 <= frozen_stages <= 4:
            raise ValueError(f"frozen_stages must be in 0..4 (stem + layer1..layer4), got {frozen_stages}")
        trunk = load_resnet(depth, weights)
        self.body = IntermediateLayerGetter(trunk, return_layers={"layer2": "8", "layer3": "16", "layer4": "32"})
        self.fpn = FeaturePyramidNetwork(list(RESNETS[depth][2]), out_channels)
        self.out_channels = out_channels
        self.frozen_stages, self.norm_eval = frozen_stages, norm_eval
        for module in self._frozen_modules():
            module.requires_grad_(False)
        if norm_eval:
            for module in self._trunk_norms():
                module.requires_grad_(False)
        self.train()

    def _frozen_modules(self) -> list[nn.Module]:
        """The stem and ``layer1..layer<frozen_stages>`` (none at 0)."""
        names = (["conv1", "bn1"] if self.frozen_stages else []) + [
            f"layer{i}" for i in range(1, self.frozen_stages + 1)]
        return [self.body[name] for name in names]

    def _trunk_norms(self) -> list[nn.Module]:
        return [m for m in self.body.modules() if isinstance(m, nn.modules.batchnorm._BatchNorm)]

    def train(self, mode: bool = True) -> ResNetFPN:
        """As ``nn.Module.train``, with the trunk's BatchNorm layers (``norm_eval``) and the frozen stages in eval
        mode whatever ``mode``."""
        super().train(mode)
        if mode:
            for module in self._frozen_modules():
                module.eval()
            if self.norm_eval:
                for module in self._trunk_norms():
                    module.eval()
        return self

    def forward(self, images: Tensor) -> dict[int, Tensor]:
        feats = self.body(images)
        pyramid = self.fpn(OrderedDict((k, feats[k]) for k in ("8", "16", "32")))
        return {int(k): v for k, v in pyramid.items()}
