"""Render one keyframe: seven camera images and one LiDAR sweep, from a city, a pose and a visit.

Cameras: linear radiance from `raycast.render_camera`, then the log's exposure and white
balance, a partial auto-exposure (real cameras meter each frame), lens vignetting and sensor
noise, quantised to 8 bits. LiDAR: a return is detected when the received power
``rho cos(theta) / (r / 100 m)^2`` beats a noisy threshold, so dark asphalt at grazing angles
fades out beyond ~60 m while paint, vehicles and walls return to 150-200 m; intensity is the
reflectivity scaled to AV2's 0-255 range (asphalt ~10-15, paint ~90-150); ranges get 2 cm noise.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .city import City
from .raycast import cast_lidar, render_camera
from .sensors import Camera, Lidar
from .visits import Visit

CAMERA_RANGE_M = 250.0
DETECTION_POWER = 0.0025
RANGE_NOISE_M = 0.02


@dataclass
class LidarSweep:
    """Points in the ego frame: ``xyz`` (N, 3) float32 metres, ``intensity`` / ``laser_number`` uint8,
    ``offset_ns`` int32 (time of the firing within the 100 ms rotation)."""

    xyz: np.ndarray
    intensity: np.ndarray
    laser_number: np.ndarray
    offset_ns: np.ndarray


def _tex_args(city: City) -> tuple:
    tex = city.texture
    frame = np.array([tex.ox, tex.oy, np.cos(tex.angle), np.sin(tex.angle), tex.res])
    return tex.data, tex.meta, frame, tex.base_rgba.astype(np.float64)


def nearby_objects(objects: np.ndarray, centre: np.ndarray, radius: float) -> np.ndarray:
    """Rows of ``objects`` (M, 12) whose footprint comes within ``radius`` m of ``centre`` (2,)."""
    if len(objects) == 0:
        return objects
    d = np.hypot(objects[:, 0] - centre[0], objects[:, 1] - centre[1]) - np.hypot(objects[:, 4], objects[:, 5])
    return np.ascontiguousarray(objects[d < radius])


def render_images(city: City, cams: list[Camera], ego_R: np.ndarray, ego_t: np.ndarray, objects: np.ndarray,
                  visit: Visit, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """RGB uint8 images (H, W, 3) per camera name, for the ego pose (``ego_R``, ``ego_t``: ego->city)."""
    data, meta, frame, base = _tex_args(city)
    objs = nearby_objects(objects, ego_t[:2], CAMERA_RANGE_M)
    light = visit.light()
    t = city.terrain
    out = {}
    for cam in cams:
        R = ego_R @ cam.R
        o = ego_R @ cam.t + ego_t
        img, _ = render_camera(R, o, cam.fx, cam.fy, cam.cx, cam.cy, cam.width, cam.height, t.waves, t.base_m,
                               t.lipschitz, *city.height_grid, data, meta, frame, base, objs, light, CAMERA_RANGE_M)
        out[cam.name] = _develop(img, visit, rng)
    return out


def render_depth(city: City, cam: Camera, ego_R: np.ndarray, ego_t: np.ndarray, objects: np.ndarray,
                 visit: Visit) -> np.ndarray:
    """Depth (H, W) float32 of camera ``cam`` (metres along each pixel's ray, ``raycast.INF`` = sky), the same
    ray casting as `render_images` (used for the traffic elements' occlusion test; draws no random numbers)."""
    data, meta, frame, base = _tex_args(city)
    objs = nearby_objects(objects, ego_t[:2], CAMERA_RANGE_M)
    light = visit.light()
    t = city.terrain
    _, depth = render_camera(ego_R @ cam.R, ego_R @ cam.t + ego_t, cam.fx, cam.fy, cam.cx, cam.cy, cam.width,
                             cam.height, t.waves, t.base_m, t.lipschitz, *city.height_grid, data, meta, frame, base,
                             objs, light, CAMERA_RANGE_M)
    return depth


@lru_cache(maxsize=8)
def _vignette(h: int, w: int) -> np.ndarray:
    """Lens fall-off (h, w, 1) float32: 12 % darker in the corners."""
    yy, xx = np.mgrid[0:h, 0:w]
    r2 = ((xx - w / 2) / (w / 2)) ** 2 + ((yy - h / 2) / (h / 2)) ** 2
    return (1.0 - 0.12 * r2).astype(np.float32)[..., None]


def _develop(img: np.ndarray, visit: Visit, rng: np.random.Generator) -> np.ndarray:
    """Exposure, white balance, vignetting and noise: linear float (H, W, 3) -> uint8 RGB."""
    luma = float(np.mean(img @ np.array([0.3, 0.59, 0.11], np.float32)))
    auto = (0.45 / max(luma, 1e-3)) ** 0.5
    gain = visit.exposure * np.clip(auto, 0.7, 1.6) * np.asarray(visit.white_balance, np.float32)
    out = img * gain * _vignette(*img.shape[:2]) + rng.normal(0.0, 0.012, size=img.shape).astype(np.float32)
    return np.clip(out * 255.0 + 0.5, 0, 255).astype(np.uint8)


def render_lidar(city: City, lidar: Lidar, ego_R: np.ndarray, ego_t: np.ndarray, objects: np.ndarray,
                 rng: np.random.Generator) -> LidarSweep:
    """One sweep for the ego pose; points in the ego frame."""
    data, meta, frame, base = _tex_args(city)
    objs = nearby_objects(objects, ego_t[:2], lidar.max_range_m)
    R = ego_R @ lidar.R
    o = ego_R @ lidar.t + ego_t
    t = city.terrain
    rng_m, refl, cosi = cast_lidar(R, o, lidar.elevations, lidar.azimuth_steps, t.waves, t.base_m, t.lipschitz,
                                   *city.height_grid, data, meta, frame, base, objs, lidar.max_range_m)
    na = rng_m.shape[1]
    power = refl * cosi / np.maximum(rng_m / 100.0, 1e-3) ** 2
    threshold = DETECTION_POWER * np.exp(0.35 * rng.normal(size=rng_m.shape))
    keep = (rng_m > 0) & (power > threshold)
    r = rng_m + RANGE_NOISE_M * rng.normal(size=rng_m.shape)
    b_idx, a_idx = np.nonzero(keep.T)[1], np.nonzero(keep.T)[0]  # azimuth-major order, as a spinning sensor fires
    el = lidar.elevations[b_idx]
    az = -np.pi + 2 * np.pi * (a_idx + 0.5) / na
    rr = r[b_idx, a_idx]
    p_sensor = np.stack([rr * np.cos(el) * np.cos(az), rr * np.cos(el) * np.sin(az), rr * np.sin(el)], axis=1)
    xyz = p_sensor @ lidar.R.T + lidar.t
    inten = 255.0 * refl[b_idx, a_idx] * (0.55 + 0.45 * cosi[b_idx, a_idx]) * (1 + 0.08 * rng.normal(size=len(rr)))
    offset = (2_600_000 + a_idx.astype(np.int64) * 100_000_000 // na + b_idx * 2_304).astype(np.int32)
    return LidarSweep(xyz.astype(np.float32), np.clip(inten, 0, 255).astype(np.uint8), b_idx.astype(np.uint8), offset)
