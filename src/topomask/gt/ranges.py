"""The ground-truth range boxes in the ego frame (x forward, y left, metres)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class RangeBox:
    """An axis-aligned box ``|x| <= half_x``, ``|y| <= half_y`` in the ego frame (metres); z is unbounded."""

    name: str
    half_x: float
    half_y: float

    def as_list(self) -> list[float]:
        """``[x_min, x_max, y_min, y_max]`` (the OpenLane-V2 ``BEV_RANGE`` order)."""
        return [-self.half_x, self.half_x, -self.half_y, self.half_y]


RANGES: dict[str, RangeBox] = {
    "r50": RangeBox("r50", 50.0, 25.0),
    "r100": RangeBox("r100", 100.0, 50.0),
}
"""``r50``: OpenLane-V2 Subset-A (x in [-50, 50], y in [-25, 25]); ``r100``: the paper's long-range variant."""


def get_range(name: str) -> RangeBox:
    """The :class:`RangeBox` called ``name``; ``ValueError`` listing the valid names otherwise."""
    try:
        return RANGES[name]
    except KeyError:
        raise ValueError(f"unknown range {name!r}; valid ranges: {', '.join(RANGES)}") from None
