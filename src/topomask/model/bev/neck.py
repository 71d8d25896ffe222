"""BEV neck: ``F_BEV`` at scale 1 -> a three-level pyramid at scales 1, 1/2 and 1/4 (paper: "BEV scales 1, 1/2
and 1/4"). The paper is silent on its layers; this follows BEVDet's ``CustomResNet`` + ``FPN_LSS`` in spirit
(strided residual stages, then a top-down merge), kept to one residual block per level so the 200 x 104 x 256
paper map stays affordable on a CPU.
"""

from __future__ import annotations

import torch.nn.functional as F
from torch import Tensor, nn
from torchvision.models.resnet import BasicBlock


def conv_bn_relu(in_ch: int, out_ch: int, kernel: int = 3, stride: int = 1) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(in_ch, out_ch, kernel, stride=stride, padding=kernel // 2, bias=False),
        nn.BatchNorm2d(out_ch),
        nn.ReLU(inplace=True),
    )


def _down_block(channels: int) -> BasicBlock:
    shortcut = nn.Sequential(nn.Conv2d(channels, channels, 1, stride=2, bias=False), nn.BatchNorm2d(channels))
    return BasicBlock(channels, channels, stride=2, downsample=shortcut)


class BevNeck(nn.Module):
    """``(B, C, H, W)`` -> ``[(B, C, H, W), (B, C, H/2, W/2), (B, C, H/4, W/4)]`` (``H``, ``W`` divisible by 4).

    Bottom-up: ``c2 = block_s2(c1)``, ``c4 = block_s2(c2)``. Top-down: ``p4 = smooth(c4)``,
    ``p2 = smooth(c2 + up(p4))``, ``p1 = c1 + up(p2)`` followed by a 1x1 conv (a 3x3 at scale 1 would be the
    most expensive layer of the encoder at paper size).
    """

    def __init__(self, channels: int) -> None:
        super().__init__()
        self.down2 = _down_block(channels)
        self.down4 = _down_block(channels)
        self.smooth4 = conv_bn_relu(channels, channels)
        self.smooth2 = conv_bn_relu(channels, channels)
        self.smooth1 = conv_bn_relu(channels, channels, kernel=1)

    def forward(self, bev: Tensor) -> list[Tensor]:
        height, width = bev.shape[-2:]
        if height % 4 or width % 4:
            raise ValueError(f"BevNeck needs a BEV map divisible by 4, got {height} x {width}")
        c2 = self.down2(bev)
        c4 = self.down4(c2)
        p4 = self.smooth4(c4)
        p2 = self.smooth2(c2 + F.interpolate(p4, size=c2.shape[-2:], mode="bilinear", align_corners=False))
        p1 = self.smooth1(bev + F.interpolate(p2, size=bev.shape[-2:], mode="bilinear", align_corners=False))
        return [p1, p2, p4]
