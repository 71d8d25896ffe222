"""Ground texture of a city: an RGBA raster (RGB albedo, A = LiDAR reflectivity x 255).

Drawn with OpenCV (anti-aliased, sub-pixel ``shift``) straight from the HD map: grass/soil with
fixed low-frequency variation, sidewalks and curbs along the road edges, asphalt with repair
patches over every drivable area, then lane paint from each lane segment's boundary and mark
type (solid / dashed / double, white / yellow), crosswalks and stop lines. Paint therefore lies
exactly on the map's boundaries. A mip pyramid (``cv2.pyrDown``) lets the renderer filter far
ground instead of aliasing it.

Raster convention: column = x, row = y (both increasing), cell (r, c) centred at
``(x0 + (c + 0.5) res, y0 + (r + 0.5) res)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from .geometry import arc_length, left_normals
from .lanes import CityMap
from .styles import CityStyle

SHIFT = 3
PAINT_WIDTH_M = 0.15
DOUBLE_GAP_M = 0.12
REFL_GRASS, REFL_SIDEWALK, REFL_CURB, REFL_ASPHALT, REFL_WHITE, REFL_YELLOW = 0.16, 0.2, 0.24, 0.06, 0.62, 0.5
WHITE = (232, 232, 226)
YELLOW = (222, 178, 48)


@dataclass
class GroundTexture:
    """Mip pyramid packed for numba: ``data`` uint8 flat, ``meta`` int64 (L, 3) = (offset, rows, cols).

    The raster is axis-aligned in a frame rotated by ``angle`` about (``ox``, ``oy``) (the city's
    grid rotation, so the raster hugs the city): local = R(-angle) (p - o), cell (r, c) centred at
    local ((c + 0.5) res, (r + 0.5) res).
    """

    data: np.ndarray
    meta: np.ndarray
    ox: float
    oy: float
    angle: float
    res: float
    base_rgba: np.ndarray  # (4,) uint8 outside the raster

    def level0(self) -> np.ndarray:
        off, rows, cols = self.meta[0]
        return self.data[off : off + rows * cols * 4].reshape(rows, cols, 4)

    def to_local(self, xy: np.ndarray) -> np.ndarray:
        """City xy (P, 2) -> raster-frame metres (P, 2)."""
        c, s = np.cos(self.angle), np.sin(self.angle)
        d = np.asarray(xy)[:, :2] - [self.ox, self.oy]
        return np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]], axis=1)


class _Canvas:
    def __init__(self, tex_frame: tuple[float, float, float], res: float, rows: int, cols: int) -> None:
        self.ox, self.oy, self.angle = tex_frame
        self.res = res
        self.img = np.zeros((rows, cols, 4), dtype=np.uint8)

    def pix(self, xy: np.ndarray) -> np.ndarray:
        c, s = np.cos(self.angle), np.sin(self.angle)
        d = np.asarray(xy)[:, :2] - [self.ox, self.oy]
        loc = np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]], axis=1)
        return np.round((loc / self.res - 0.5) * (1 << SHIFT)).astype(np.int32)

    def poly(self, polys: list[np.ndarray], rgb: tuple[int, int, int], refl: float) -> None:
        for p in polys:
            cv2.fillPoly(self.img, [self.pix(p)], (*rgb, int(refl * 255)), lineType=cv2.LINE_AA, shift=SHIFT)

    def line(self, lines: list[np.ndarray], rgb: tuple[int, int, int], refl: float, width_m: float) -> None:
        if lines:
            thick = max(1, round(width_m / self.res))
            pts = [self.pix(p) for p in lines]
            cv2.polylines(self.img, pts, False, (*rgb, int(refl * 255)), thick, lineType=cv2.LINE_AA, shift=SHIFT)


def _ribbon(line: np.ndarray, width: float) -> np.ndarray:
    """Polygon (2P, 2) of a ``width`` m wide band centred on the 2D polyline."""
    nrm = left_normals(line[:, :2])
    return np.concatenate([line[:, :2] + nrm * width / 2, (line[:, :2] - nrm * width / 2)[::-1]])


def _offset(line: np.ndarray, off: float) -> np.ndarray:
    return line[:, :2] + left_normals(line[:, :2]) * off


def _dashes(line: np.ndarray, phase: float, dash: float, gap: float) -> list[np.ndarray]:
    """Pieces of ``line`` where ``(phase + s) mod (dash + gap) < dash``."""
    s = arc_length(line[:, :2])
    period = dash + gap
    out = []
    k0 = int(np.floor((phase + 0.0) / period))
    k1 = int(np.ceil((phase + s[-1]) / period))
    for k in range(k0, k1 + 1):
        a, b = k * period - phase, k * period - phase + dash
        a, b = max(a, 0.0), min(b, s[-1])
        if b - a < 0.2:
            continue
        sv = np.concatenate([[a], s[(s > a) & (s < b)], [b]])
        out.append(np.stack([np.interp(sv, s, line[:, 0]), np.interp(sv, s, line[:, 1])], axis=1))
    return out


def _paint_boundary(
    line: np.ndarray, mark: str, phase: float, style: CityStyle
) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """White and yellow paint polygons for one boundary with AV2 mark type ``mark``."""
    if mark in ("NONE", "UNKNOWN"):
        return [], []
    colour = "YELLOW" if "YELLOW" in mark else "WHITE"
    kinds = {
        "SOLID": ["S"], "DASHED": ["D"], "DOUBLE_SOLID": ["S", "S"], "DOUBLE_DASH": ["D", "D"],
        "DASH_SOLID": ["D", "S"], "SOLID_DASH": ["S", "D"],
    }[mark.rsplit("_", 1)[0]]
    offs = [0.0] if len(kinds) == 1 else [DOUBLE_GAP_M / 2 + PAINT_WIDTH_M / 2, -(DOUBLE_GAP_M / 2 + PAINT_WIDTH_M / 2)]
    polys = []
    for kind, off in zip(kinds, offs):
        ln = _offset(line, off) if off else line[:, :2]
        pieces = [ln] if kind == "S" else _dashes(ln, phase, style.dash_m, style.gap_m)
        polys += [_ribbon(p, PAINT_WIDTH_M) for p in pieces if len(p) >= 2]
    return (polys, []) if colour == "WHITE" else ([], polys)


def _noise(rng: np.random.Generator, rows: int, cols: int, cell: int) -> np.ndarray:
    """Smooth noise (rows, cols) float32, unit-ish amplitude, features ~``cell`` pixels."""
    small = rng.normal(0.0, 1.0, size=(rows // cell + 2, cols // cell + 2)).astype(np.float32)
    return cv2.resize(small, (cols, rows), interpolation=cv2.INTER_LINEAR)


def build_texture(cmap: CityMap, style: CityStyle, frame: tuple[float, float, float], size_m: tuple[float, float],
                  res: float, rng: np.random.Generator) -> GroundTexture:
    """Rasterise the city ground: raster frame ``frame`` = (ox, oy, angle), extent ``size_m`` (m), ``res`` m/cell."""
    cols, rows = int(np.ceil(size_m[0] / res)), int(np.ceil(size_m[1] / res))
    cv = _Canvas(frame, res, rows, cols)
    # ground: colour variation at ~6 m and ~0.8 m, built at 1/4 resolution then upsampled (uint8 throughout)
    q_rows, q_cols = rows // 4 + 1, cols // 4 + 1
    shade = 1.0 + 0.12 * _noise(rng, q_rows, q_cols, 16) + 0.05 * _noise(rng, q_rows, q_cols, 2)
    small = np.empty((q_rows, q_cols, 4), np.uint8)
    small[..., :3] = np.clip(np.asarray(style.ground_rgb, np.float32) * shade[..., None], 0, 255)
    small[..., 3] = int(REFL_GRASS * 255)
    cv.img[:] = cv2.resize(small, (cols, rows), interpolation=cv2.INTER_LINEAR)

    cv.line(cmap.curbs, style.sidewalk_rgb, REFL_SIDEWALK, 2 * style.sidewalk_m)
    cv.line(cmap.curbs, tuple(min(255, c + 30) for c in style.sidewalk_rgb), REFL_CURB, 0.5)  # type: ignore[arg-type]
    cv.poly([a[:, :2] for a in cmap.drivable_areas.values()], style.asphalt_rgb, REFL_ASPHALT)
    _patches(cv, cmap, style, rng)
    grain = np.clip(128 + 10 * _noise(rng, q_rows, q_cols, 1), 0, 255).astype(np.uint8)
    grain = cv2.resize(grain, (cols, rows), interpolation=cv2.INTER_LINEAR)
    for ch in range(3):
        cv.img[..., ch] = cv2.multiply(cv.img[..., ch], grain, scale=1.0 / 128)

    white: list[np.ndarray] = []
    yellow: list[np.ndarray] = []
    for lane in cmap.lanes.values():
        for line, mark, paint in ((lane.left, lane.left_mark, lane.paint_left),
                                  (lane.right, lane.right_mark, lane.paint_right)):
            if paint:
                w, y = _paint_boundary(line, mark, lane.dash_phase_m, style)
                white += w
                yellow += y
    cv.poly(white, WHITE, REFL_WHITE)
    cv.poly(yellow, YELLOW, REFL_YELLOW)
    for e1, e2 in cmap.crossings.values():
        _crosswalk(cv, e1[:, :2], e2[:, :2], style)
    for sl in cmap.stop_lines:
        cv.poly([_ribbon(sl, 0.4)], WHITE, REFL_WHITE)

    levels = [cv.img]
    while min(levels[-1].shape[:2]) > 64 and len(levels) < 7:
        levels.append(cv2.pyrDown(levels[-1]))
    meta, chunks, off = [], [], 0
    for lv in levels:
        meta.append((off, lv.shape[0], lv.shape[1]))
        chunks.append(lv.reshape(-1))
        off += lv.size
    base = np.array([*style.ground_rgb, int(REFL_GRASS * 255)], np.uint8)
    return GroundTexture(np.concatenate(chunks), np.array(meta, np.int64), frame[0], frame[1], frame[2], res, base)


def _patches(cv: _Canvas, cmap: CityMap, style: CityStyle, rng: np.random.Generator) -> None:
    """Darker asphalt repair patches, fixed per city (part of what makes a place recognisable)."""
    frames = cmap.streets
    for f in frames:
        for _ in range(int((f.b - f.a) / 40)):
            s = rng.uniform(f.a, f.b)
            off = rng.uniform(-f.half_width * 0.8, f.half_width * 0.8)
            i = int(np.searchsorted(f.s, s).clip(1, len(f.s) - 1))
            c = f.centre[i] + f.normals[i] * off
            t = f.centre[i] - f.centre[i - 1]
            ang = float(np.degrees(np.arctan2(t[1], t[0])))
            size = (rng.uniform(1.0, 4.0), rng.uniform(0.8, 2.5))
            box = cv2.boxPoints(((float(c[0]), float(c[1])), size, ang))
            dark = tuple(int(x * rng.uniform(0.75, 0.9)) for x in style.asphalt_rgb)
            cv.poly([box], dark, REFL_ASPHALT * 0.9)  # type: ignore[arg-type]


def _crosswalk(cv: _Canvas, e1: np.ndarray, e2: np.ndarray, style: CityStyle) -> None:
    """Zebra (bars along traffic) or two transverse lines, between crossing edges ``e1``, ``e2`` (2, 2).

    Lane lines stop at the crossing (the area is repainted with asphalt first), as on real roads;
    the map's lane boundaries run on through it, as in AV2.
    """
    cv.poly([np.array([e1[0], e1[1], e2[1], e2[0]])], style.asphalt_rgb, REFL_ASPHALT)
    if style.crosswalk_style == "lines":
        cv.poly([_ribbon(e1, 0.3), _ribbon(e2, 0.3)], WHITE, REFL_WHITE)
        return
    across = e1[1] - e1[0]
    width = float(np.linalg.norm(across))
    u = across / width
    n_bars = int(width / 1.1)
    start = (width - (n_bars * 1.1 - 0.6)) / 2
    for k in range(n_bars):
        a = start + k * 1.1
        p = np.array([e1[0] + u * a, e1[0] + u * (a + 0.5), e2[0] + u * (a + 0.5), e2[0] + u * a])
        cv.poly([p], WHITE, REFL_WHITE)
