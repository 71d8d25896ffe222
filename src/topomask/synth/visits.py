"""Per-log "visit" conditions: time of day, lighting, camera exposure, haze and traffic.

A revisit of the same street at another time changes exactly these, never the place itself.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

# name: (sun elevation deg range, zenith RGB, horizon RGB, sun RGB, sun strength, ambient, haze m)
_TIMES = {
    "morning": ((12, 30), (0.45, 0.62, 0.85), (0.80, 0.82, 0.85), (1.00, 0.93, 0.82), 0.75, 0.42, 900.0),
    "noon": ((50, 70), (0.35, 0.55, 0.88), (0.75, 0.82, 0.92), (1.00, 1.00, 0.97), 0.80, 0.40, 1500.0),
    "afternoon": ((25, 45), (0.40, 0.58, 0.86), (0.78, 0.82, 0.88), (1.00, 0.96, 0.88), 0.78, 0.42, 1200.0),
    "dusk": ((3, 10), (0.28, 0.32, 0.55), (0.92, 0.62, 0.42), (1.00, 0.72, 0.50), 0.55, 0.32, 600.0),
    "overcast": ((30, 60), (0.62, 0.64, 0.68), (0.78, 0.79, 0.80), (0.92, 0.93, 0.95), 0.25, 0.65, 500.0),
}
TIMES_OF_DAY = tuple(_TIMES)


@dataclass(frozen=True)
class Visit:
    time_of_day: str
    sun_elevation_deg: float
    sun_azimuth_deg: float
    exposure: float
    white_balance: tuple[float, float, float]
    traffic: int
    speed_factor: float
    starts_stopped: bool

    def to_dict(self) -> dict:
        return asdict(self)

    def light(self) -> np.ndarray:
        """The ``light`` vector of `raycast.render_camera` (15,)."""
        el, az = np.radians(self.sun_elevation_deg), np.radians(self.sun_azimuth_deg)
        _, zen, hor, sun, strength, ambient, haze = _TIMES[self.time_of_day]
        d = [np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)]
        return np.array([*d, strength, ambient, *zen, *hor, haze, *sun], dtype=np.float64)


def sample_visit(rng: np.random.Generator) -> Visit:
    name = TIMES_OF_DAY[int(rng.integers(len(TIMES_OF_DAY)))]
    lo, hi = _TIMES[name][0]
    return Visit(
        time_of_day=name,
        sun_elevation_deg=float(rng.uniform(lo, hi)),
        sun_azimuth_deg=float(rng.uniform(0, 360)),
        exposure=float(rng.uniform(0.9, 1.15)),
        white_balance=tuple(float(x) for x in rng.uniform(0.94, 1.06, size=3)),  # type: ignore[arg-type]
        traffic=int(rng.integers(2, 16)),
        speed_factor=float(rng.uniform(0.8, 1.05)),
        starts_stopped=bool(rng.uniform() < 0.2),
    )
