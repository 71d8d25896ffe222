"""Per-frame TE training targets, read from an OpenLane-V2 annotation."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch import Tensor

from topomask.model.te.image import boxes_from_pixels

#: OpenLane-V2 traffic-element attributes 0..12 (0 unknown, 1 red, 2 green, 3 yellow, 4 go_straight, ...)
NUM_ATTRIBUTES = 13
#: attributes of traffic lights (unknown, red, green, yellow); 4..12 are road signs (OpenLane-V2)
LIGHT_ATTRIBUTES = (0, 1, 2, 3)
CATEGORY_LIGHT, CATEGORY_SIGN = 1, 2


def category_of(attribute: int) -> int:
    """OpenLane-V2 ``category`` of an ``attribute``: 1 traffic light (0..3), 2 road sign (4..12)."""
    return CATEGORY_LIGHT if int(attribute) in LIGHT_ATTRIBUTES else CATEGORY_SIGN


@dataclass
class TeTargets:
    """TE ground truth of one frame.

    Attributes:
        boxes: ``(T, 4)`` float32 normalised ``(cx, cy, w, h)`` of the front image (:mod:`topomask.model.te.image`).
        labels: ``(T,)`` int64 attribute 0..12.
        lcte: ``(L, T)`` float32 {0, 1}: lane ``l`` (in the lane targets' order) is controlled by TE ``t``.
    """

    boxes: Tensor
    labels: Tensor
    lcte: Tensor

    def __post_init__(self) -> None:
        t = self.labels.shape[0]
        if self.boxes.shape != (t, 4):
            raise ValueError(f"TeTargets.boxes must be ({t}, 4), got {tuple(self.boxes.shape)}")
        if self.lcte.dim() != 2 or self.lcte.shape[1] != t:
            raise ValueError(f"TeTargets.lcte must be (L, {t}), got {tuple(self.lcte.shape)}")

    def __len__(self) -> int:
        return int(self.labels.shape[0])

    def to(self, device: torch.device | str) -> TeTargets:
        return TeTargets(self.boxes.to(device), self.labels.to(device), self.lcte.to(device))

    def pin_memory(self) -> TeTargets:
        return TeTargets(self.boxes.pin_memory(), self.labels.pin_memory(), self.lcte.pin_memory())

    @classmethod
    def from_annotation(cls, annotation: Mapping[str, Any], n_lanes: int, width: int, height: int,
                        where: str) -> TeTargets:
        """Targets from ``annotation['traffic_element']`` / ``['topology_lcte']`` (absent or empty: no TEs).

        Args:
            annotation: an OpenLane-V2 frame's ``annotation``; TE ``points`` in original front-image pixels.
            n_lanes: centerlines of the frame (rows of ``topology_lcte``).
            width, height: the original front image's size in pixels.
            where: the frame, for error messages.

        Raises:
            ValueError: a malformed element (names the frame, the element and the field) or an lcte matrix whose
                shape is not ``(n_lanes, T)``.
        """
        elements = annotation.get("traffic_element") or []
        points, labels = [], []
        for k, item in enumerate(elements):
            box = np.asarray(item.get("points", ()), dtype=np.float64)
            attr = item.get("attribute")
            if box.shape != (2, 2) or not np.all(np.isfinite(box)) or not np.all(box[1] > box[0]):
                raise ValueError(f"frame {where}: traffic_element[{k}].points must be [[x1, y1], [x2, y2]] with "
                                 f"x1 < x2, y1 < y2 (front-image pixels), got {box.tolist()}")
            if not isinstance(attr, (int, np.integer)) or not 0 <= int(attr) < NUM_ATTRIBUTES:
                raise ValueError(f"frame {where}: traffic_element[{k}].attribute must be an integer in 0..12, "
                                 f"got {attr!r}")
            points.append(box)
            labels.append(int(attr))
        t = len(points)
        lcte = np.asarray(annotation.get("topology_lcte", np.zeros((n_lanes, t))), dtype=np.float32)
        if t == 0 and lcte.size == 0:
            lcte = np.zeros((n_lanes, 0), dtype=np.float32)
        if lcte.shape != (n_lanes, t):
            raise ValueError(f"frame {where}: topology_lcte must be ({n_lanes}, {t}) (centerlines x traffic "
                             f"elements), got {lcte.shape}")
        boxes = boxes_from_pixels(np.asarray(points).reshape(t, 2, 2), width, height)
        return cls(torch.as_tensor(boxes, dtype=torch.float32), torch.as_tensor(labels, dtype=torch.int64),
                   torch.as_tensor(lcte, dtype=torch.float32))
