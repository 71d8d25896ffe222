"""Per-image training targets as tensors, and point sampling shared by the matcher and criterion."""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import TYPE_CHECKING

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor

if TYPE_CHECKING:
    from topomask.raster import FrameTargets


@dataclass
class LaneTargets:
    """Ground truth of one image for ``L`` centerlines on an ``H x W`` BEV grid.

    Attributes:
        labels: ``(L,)`` int64 quad direction (``topomask.raster.QuadDirection``; 0..3).
        masks: ``(L, H, W)`` float {0, 1} centerline masks.
        offsets: ``(L, 2, H, W)`` float pixels ``(dr, dc)`` to the closest curve point.
        heights: ``(L, H, W)`` float normalised height of the closest curve point.
        fg: ``(L, H, W)`` bool supervision band ``M_fg`` (``||O|| < 4`` px).
        beziers: ``(L, N, 3)`` float normalised control points.
        topology: ``(L, L)`` float {0, 1} lane-lane successor adjacency (row -> column).
    """

    labels: Tensor
    masks: Tensor
    offsets: Tensor
    heights: Tensor
    fg: Tensor
    beziers: Tensor
    topology: Tensor

    def __post_init__(self) -> None:
        n = self.labels.shape[0]
        for f in fields(self):
            value = getattr(self, f.name)
            if value.shape[0] != n:
                raise ValueError(f"LaneTargets.{f.name} has {value.shape[0]} lanes, labels has {n}")
        if self.topology.shape != (n, n):
            raise ValueError(f"LaneTargets.topology must be ({n}, {n}), got {tuple(self.topology.shape)}")

    def __len__(self) -> int:
        return int(self.labels.shape[0])

    def to(self, device: torch.device | str) -> LaneTargets:
        """A copy on ``device``."""
        return LaneTargets(**{f.name: getattr(self, f.name).to(device) for f in fields(self)})

    def pin_memory(self) -> LaneTargets:
        """A copy in pinned host memory (called by DataLoader when ``pin_memory=True``)."""
        return LaneTargets(**{f.name: getattr(self, f.name).pin_memory() for f in fields(self)})

    @classmethod
    def from_frame_targets(cls, frame_targets: FrameTargets, topology: np.ndarray) -> LaneTargets:
        """Convert ``topomask.raster.FrameTargets`` (numpy) plus the ``topology_lclc`` matrix."""
        return cls(
            labels=torch.as_tensor(np.asarray(frame_targets.labels), dtype=torch.int64),
            masks=torch.as_tensor(np.asarray(frame_targets.masks), dtype=torch.float32),
            offsets=torch.as_tensor(np.asarray(frame_targets.offsets), dtype=torch.float32),
            heights=torch.as_tensor(np.asarray(frame_targets.heights), dtype=torch.float32),
            fg=torch.as_tensor(np.asarray(frame_targets.fg), dtype=torch.bool),
            beziers=torch.as_tensor(np.asarray(frame_targets.beziers), dtype=torch.float32),
            topology=torch.as_tensor(np.asarray(topology), dtype=torch.float32),
        )


def point_sample(maps: Tensor, points: Tensor) -> Tensor:
    """Bilinearly sample ``maps (N, C, H, W)`` at normalised ``points (N, P, 2)`` ``(u, v)`` in ``[0, 1]``.

    Uses ``align_corners=False`` as Mask2Former's ``point_sample``, but border padding instead of zeros:
    centerlines run off the BEV grid edge, and zero padding would fade their masks within half a cell of it.
    Returns ``(N, C, P)``.
    """
    grid = (2.0 * points - 1.0)[:, :, None, :]
    return F.grid_sample(maps, grid, mode="bilinear", padding_mode="border", align_corners=False).squeeze(-1)
