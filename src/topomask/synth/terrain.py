"""Terrain: a smooth analytic height field z = h(x, y) in a city's frame (metres).

h is a base height plus a sum of plane waves ``a_i sin(k_i . p + phi_i)``. Its gradient is bounded
by ``sum a_i |k_i|``, which we set to the city style's ``max_grade``: no slope anywhere exceeds it
(8 % for the hilly style). Roads lie on the terrain, so lanes get real z, grades and crests. The
same bound is the Lipschitz constant that makes sphere tracing of camera / LiDAR rays exact
(`raycast.py`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np


@dataclass(frozen=True)
class Terrain:
    """``waves`` (K, 4) float64 rows (amplitude m, kx rad/m, ky rad/m, phase rad); ``base_m``; ``lipschitz``."""

    waves: np.ndarray
    base_m: float
    lipschitz: float

    def height(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Ground z (metres) at city-frame ``x, y`` (any matching shapes)."""
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        z = np.full(np.broadcast(x, y).shape, self.base_m)
        for a, kx, ky, ph in self.waves:
            z = z + a * np.sin(kx * x + ky * y + ph)
        return z

    def gradient(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(dh/dx, dh/dy), dimensionless, at ``x, y``."""
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        gx = np.zeros(np.broadcast(x, y).shape)
        gy = np.zeros_like(gx)
        for a, kx, ky, ph in self.waves:
            c = a * np.cos(kx * x + ky * y + ph)
            gx = gx + c * kx
            gy = gy + c * ky
        return gx, gy


def make_terrain(rng: np.random.Generator, max_grade: float, wavelength_m: float) -> Terrain:
    """Half the slope budget to one long wave (2.5 x ``wavelength_m``: hills), half to three
    medium waves (0.6-1.2 x: crests and dips), so the steepest possible grade is ``max_grade``."""
    base = float(rng.uniform(20.0, 120.0))
    lams = [2.5 * wavelength_m] + [float(rng.uniform(0.6, 1.2)) * wavelength_m for _ in range(3)]
    shares = [0.5, 0.5 / 3, 0.5 / 3, 0.5 / 3]
    rows = []
    for lam, share in zip(lams, shares):
        k = 2.0 * np.pi / lam
        theta = float(rng.uniform(0, 2 * np.pi))
        amp = share * max_grade / k
        rows.append((amp, k * np.cos(theta), k * np.sin(theta), float(rng.uniform(0, 2 * np.pi))))
    waves = np.asarray(rows, dtype=np.float64)
    lip = float(np.sum(np.abs(waves[:, 0]) * np.hypot(waves[:, 1], waves[:, 2])))
    return Terrain(waves=waves, base_m=base, lipschitz=lip)


@numba.njit(cache=True, fastmath=False)
def terrain_height(waves: np.ndarray, base: float, x: float, y: float) -> float:
    """Scalar h(x, y) for the numba ray casters (same formula as `Terrain.height`)."""
    z = base
    for i in range(waves.shape[0]):
        z += waves[i, 0] * np.sin(waves[i, 1] * x + waves[i, 2] * y + waves[i, 3])
    return z


@numba.njit(cache=True, fastmath=False)
def terrain_gradient(waves: np.ndarray, x: float, y: float) -> tuple[float, float]:
    """Scalar (dh/dx, dh/dy) for the numba ray casters."""
    gx = 0.0
    gy = 0.0
    for i in range(waves.shape[0]):
        c = waves[i, 0] * np.cos(waves[i, 1] * x + waves[i, 2] * y + waves[i, 3])
        gx += c * waves[i, 1]
        gy += c * waves[i, 2]
    return gx, gy
