"""The BEV grid shared by the raster targets, the decoder and the Lift-Splat voxel pooling.

Conventions (ego frame: x forward, y left, z up, metres):

* Rows index x and run **forward to backward**: row 0 is the cell nearest ``x_max``.
  The paper calls x the *vertical* axis, so an 'up' lane (increasing x) moves towards row 0,
  as it would on a picture of the grid with the vehicle facing up.
* Columns index y and run **left to right**: column 0 is the cell nearest ``y_max``.
* Continuous grid coordinates ``(r, c)`` are in pixels and put the **centre** of cell
  ``(i, j)`` at ``(r, c) = (i, j)``; the cell covers ``[i - 0.5, i + 0.5) x [j - 0.5, j + 0.5)``.
  So ``x = x_max - (r + 0.5) * res`` and ``y = y_max - (c + 0.5) * res``.
* Z bins (voxel pooling only) run upwards from ``z_min`` in ``z_bins`` equal slices.

The paper's grid (supplementary "Architecture Hyperparameters") is 200 x 104 cells at 0.5 m,
i.e. x in [-50, 50] and y in [-26, 26] (the GT box is y in [-25, 25]; the grid keeps the
extra metre per side), with 20 Z bins over [-10, 10] m.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class BevGrid:
    """An axis-aligned BEV grid in the ego frame.

    Attributes:
        x_min, x_max: forward extent in metres (rows).
        y_min, y_max: lateral extent in metres (columns).
        resolution: cell size in metres (square cells).
        z_min, z_max: vertical extent in metres of the voxel grid.
        z_bins: number of vertical voxel bins.
    """

    x_min: float = -50.0
    x_max: float = 50.0
    y_min: float = -26.0
    y_max: float = 26.0
    resolution: float = 0.5
    z_min: float = -10.0
    z_max: float = 10.0
    z_bins: int = 20

    def __post_init__(self) -> None:
        if not self.resolution > 0:
            raise ValueError(f"BevGrid.resolution must be > 0 metres, got {self.resolution}")
        for lo, hi, name in ((self.x_min, self.x_max, "x"), (self.y_min, self.y_max, "y"),
                             (self.z_min, self.z_max, "z")):
            if not hi > lo:
                raise ValueError(f"BevGrid.{name}_max must exceed {name}_min, got [{lo}, {hi}]")
        for extent, name in ((self.x_max - self.x_min, "x"), (self.y_max - self.y_min, "y")):
            cells = extent / self.resolution
            if abs(cells - round(cells)) > 1e-6:
                raise ValueError(
                    f"BevGrid {name} extent {extent} m is not a whole number of {self.resolution} m cells"
                )
        if self.z_bins < 1:
            raise ValueError(f"BevGrid.z_bins must be >= 1, got {self.z_bins}")

    @classmethod
    def paper(cls) -> BevGrid:
        """The paper's +-50 m grid: 200 x 104 cells at 0.5 m, 20 Z bins over [-10, 10] m."""
        return cls()

    @classmethod
    def long_range(cls, resolution: float = 1.0) -> BevGrid:
        """A +-100 m grid (x in [-100, 100], y in [-52, 52]); 200 x 104 cells at the default 1 m."""
        return cls(x_min=-100.0, x_max=100.0, y_min=-52.0, y_max=52.0, resolution=resolution)

    @property
    def height(self) -> int:
        """Number of rows (H_bev, along x)."""
        return round((self.x_max - self.x_min) / self.resolution)

    @property
    def width(self) -> int:
        """Number of columns (W_bev, along y)."""
        return round((self.y_max - self.y_min) / self.resolution)

    @property
    def shape(self) -> tuple[int, int]:
        """``(H_bev, W_bev)``."""
        return self.height, self.width

    @property
    def z_resolution(self) -> float:
        """Height of one Z bin in metres."""
        return (self.z_max - self.z_min) / self.z_bins

    def world_to_grid(self, xy: np.ndarray) -> np.ndarray:
        """Ego-frame metres ``(..., 2)`` as ``(x, y)`` -> continuous grid pixels ``(..., 2)`` as ``(r, c)``."""
        xy = np.asarray(xy, dtype=np.float64)
        r = (self.x_max - xy[..., 0]) / self.resolution - 0.5
        c = (self.y_max - xy[..., 1]) / self.resolution - 0.5
        return np.stack([r, c], axis=-1)

    def grid_to_world(self, rc: np.ndarray) -> np.ndarray:
        """Continuous grid pixels ``(..., 2)`` as ``(r, c)`` -> ego-frame metres ``(..., 2)`` as ``(x, y)``."""
        rc = np.asarray(rc, dtype=np.float64)
        x = self.x_max - (rc[..., 0] + 0.5) * self.resolution
        y = self.y_max - (rc[..., 1] + 0.5) * self.resolution
        return np.stack([x, y], axis=-1)

    def matrix_grid_to_world(self) -> np.ndarray:
        """The 3 x 3 homogeneous matrix V^-1 mapping ``(r, c, 1)`` to ``(x, y, 1)``."""
        s = self.resolution
        return np.array(
            [[-s, 0.0, self.x_max - 0.5 * s], [0.0, -s, self.y_max - 0.5 * s], [0.0, 0.0, 1.0]]
        )

    def matrix_world_to_grid(self) -> np.ndarray:
        """The 3 x 3 homogeneous matrix V mapping ``(x, y, 1)`` to ``(r, c, 1)``."""
        return np.linalg.inv(self.matrix_grid_to_world())

    def cell_centres(self) -> np.ndarray:
        """Ego-frame ``(x, y)`` of every cell centre, shape ``(H_bev, W_bev, 2)`` in metres."""
        r, c = np.meshgrid(np.arange(self.height), np.arange(self.width), indexing="ij")
        return self.grid_to_world(np.stack([r, c], axis=-1).astype(np.float64))

    def z_to_bin(self, z: np.ndarray) -> np.ndarray:
        """Height in metres -> integer Z bin (values outside ``[z_min, z_max)`` fall outside ``[0, z_bins)``)."""
        return np.floor((np.asarray(z, dtype=np.float64) - self.z_min) / self.z_resolution).astype(np.int64)
