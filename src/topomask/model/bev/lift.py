"""Lift: per-pixel categorical depth distribution and context features (LSS ``CamEncode``, BEVDet ``DepthNet``)."""

from __future__ import annotations

from torch import Tensor, nn


class DepthContextHead(nn.Module):
    """``(B*N, C_in, h, w)`` PV features -> depth probabilities ``(B*N, D, h, w)`` (softmax over ``D``) and
    context features ``(B*N, C_ctx, h, w)``.

    One 3x3 conv + BN + ReLU (BEVDet's ``DepthNet.reduce_conv``), then a 1x1 conv to ``D + C_ctx`` channels
    (LSS's ``CamEncode.depthnet``).
    """

    def __init__(self, in_channels: int, depth_bins: int, context_channels: int, mid_channels: int | None = None):
        super().__init__()
        mid = mid_channels or in_channels
        self.depth_bins = depth_bins
        self.context_channels = context_channels
        self.reduce = nn.Sequential(
            nn.Conv2d(in_channels, mid, 3, padding=1, bias=False), nn.BatchNorm2d(mid), nn.ReLU(inplace=True)
        )
        self.head = nn.Conv2d(mid, depth_bins + context_channels, 1)

    def forward(self, features: Tensor) -> tuple[Tensor, Tensor]:
        out = self.head(self.reduce(features))
        depth = out[:, : self.depth_bins].softmax(dim=1)
        return depth, out[:, self.depth_bins:]
