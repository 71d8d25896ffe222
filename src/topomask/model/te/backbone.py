"""The TE branch's own image backbone (never shared with the lane branch; paper: distinct ResNet50s).

* ``resnet18`` / ``resnet34`` / ``resnet50``: a torchvision ResNet trunk (``bev.backbone.load_resnet``,
  ``weights`` ``None`` | ``"imagenet"`` | a state_dict path), its ``layer4`` (stride 32) output, as DAB-DETR's
  single-scale C5 feature;
* ``small``: a ResNet-style stack of torchvision ``BasicBlock`` stages with few channels for CPU-size runs, a
  stride-2 stem and one stride-2 stage per entry of ``channels`` (stride ``2 ** (1 + len(channels))``): the tiny
  world's front image is 128 px high and its traffic elements a few pixels, so stride 32 would leave nothing.

Input ``(B, 3, H, W)``, ``uint8`` as the loaders ship it or float in ``[0, 1]``; ImageNet normalisation is applied
here (torchvision's mean / std).
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import Tensor, nn
from torchvision.models.resnet import BasicBlock

from topomask.model.bev.backbone import IMAGENET_MEAN, IMAGENET_STD, RESNETS, load_resnet
from topomask.model.bev.image_transform import to_unit_float


def _stage(in_ch: int, out_ch: int) -> nn.Sequential:
    down = nn.Sequential(nn.Conv2d(in_ch, out_ch, 1, stride=2, bias=False), nn.BatchNorm2d(out_ch))
    return nn.Sequential(BasicBlock(in_ch, out_ch, stride=2, downsample=down), BasicBlock(out_ch, out_ch))


class TeBackbone(nn.Module):
    """Image -> one feature map ``(B, out_channels, H / stride, W / stride)``.

    Args:
        depth: ``"small"``, ``"resnet18"``, ``"resnet34"`` or ``"resnet50"``.
        weights: ResNet weights (see :func:`load_resnet`); must be ``None`` for ``small``.
        channels: ``small`` only: channels of its stages (the stem has ``channels[0]``).
    """

    def __init__(self, depth: str = "resnet50", weights: str | None = None,
                 channels: Sequence[int] = (16, 32, 64)) -> None:
        super().__init__()
        self.register_buffer("mean", torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(IMAGENET_STD).view(1, 3, 1, 1), persistent=False)
        if depth == "small":
            if weights is not None:
                raise ValueError("te.backbone.depth=small has no pretrained weights; set te.backbone.weights=null")
            if not channels:
                raise ValueError("te.backbone.channels must list at least one stage width for depth=small")
            chans = [int(c) for c in channels]
            stem = nn.Sequential(nn.Conv2d(3, chans[0], 3, stride=2, padding=1, bias=False),
                                 nn.BatchNorm2d(chans[0]), nn.ReLU(inplace=True))
            stages = [_stage(a, b) for a, b in zip([chans[0], *chans[:-1]], chans)]
            self.body: nn.Module = nn.Sequential(stem, *stages)
            self.out_channels = chans[-1]
            self.stride = 2 ** (1 + len(chans))
        elif depth in RESNETS:
            trunk = load_resnet(depth, weights)
            self.body = nn.Sequential(trunk.conv1, trunk.bn1, trunk.relu, trunk.maxpool, trunk.layer1, trunk.layer2,
                                      trunk.layer3, trunk.layer4)
            self.out_channels = RESNETS[depth][2][-1]
            self.stride = 32
        else:
            raise ValueError(f"te.backbone.depth must be 'small' or one of {sorted(RESNETS)}, got {depth!r}")

    def forward(self, images: Tensor) -> Tensor:
        return self.body((to_unit_float(images) - self.mean) / self.std)
