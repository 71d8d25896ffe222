"""Map, poses, calibration, images and LiDAR agree: everything read back from the written files."""

from __future__ import annotations

import itertools
from pathlib import Path

import cv2
import numpy as np
from scipy.spatial import cKDTree

from topomask.av2 import RING_CAMERAS, SensorLog

SOLID = {"SOLID_WHITE", "SOLID_YELLOW", "DOUBLE_SOLID_YELLOW", "DOUBLE_SOLID_WHITE"}


def _dense(poly: np.ndarray, step: float = 0.1) -> np.ndarray:
    seg = np.linalg.norm(np.diff(poly, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    t = np.arange(0.0, s[-1], step)
    return np.stack([np.interp(t, s, poly[:, d]) for d in range(3)], axis=1)


def _paint_and_asphalt(sl: SensorLog) -> tuple[np.ndarray, np.ndarray]:
    """City points (N, 3) on solid painted boundaries, and on lane centres (asphalt)."""
    paint, centre = [], []
    for lane in sl.map.lane_segments.values():
        for b, mark in ((lane.left_boundary, lane.left_mark_type), (lane.right_boundary, lane.right_mark_type)):
            if mark in SOLID:
                paint.append(_dense(b))
        if not lane.is_intersection and len(lane.left_boundary) == len(lane.right_boundary):
            centre.append(_dense(0.5 * (lane.left_boundary + lane.right_boundary)))
    return np.concatenate(paint or [np.zeros((0, 3))]), np.concatenate(centre)


def _project(sl: SensorLog, cam: str, ts: int, pts_city: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    c = sl.calibration[cam]
    city_SE3_cam = sl.poses.at(ts).compose(c.ego_SE3_sensor)
    p = city_SE3_cam.inverse().transform_points(pts_city)
    keep = (p[:, 2] > 4.0) & (p[:, 2] < 15.0)
    uvw = p[keep] @ c.K.T
    uv = uvw[:, :2] / uvw[:, 2:]
    inside = (uv[:, 0] >= 0) & (uv[:, 1] >= 0) & (uv[:, 0] < c.width - 1) & (uv[:, 1] < c.height - 1)
    return uv[inside], p[keep][inside, 2]


def test_projected_paint_lands_on_bright_pixels(log_dirs: list[Path]) -> None:
    hits_paint = hits_road = n_paint = n_road = 0
    for log in log_dirs:
        sl = SensorLog(log)
        paint, centre = _paint_and_asphalt(sl)
        for ts in sl.lidar_timestamps()[::2]:
            for cam in RING_CAMERAS:
                img = cv2.imread(str(sl.camera_path(cam, int(ts))), cv2.IMREAD_GRAYSCALE).astype(np.float64)
                uv_p, _ = _project(sl, cam, int(ts), paint)
                uv_r, _ = _project(sl, cam, int(ts), centre)
                if len(uv_r) < 20:
                    continue
                road = img[uv_r[:, 1].astype(int), uv_r[:, 0].astype(int)]
                bright = np.median(road) + 40.0
                if len(uv_p):
                    val = img[np.round(uv_p[:, 1]).astype(int), np.round(uv_p[:, 0]).astype(int)]
                    hits_paint += int(np.sum(val > bright))
                    n_paint += len(val)
                hits_road += int(np.sum(road > bright))
                n_road += len(road)
    assert n_paint > 500 and n_road > 500
    paint_rate, road_rate = hits_paint / n_paint, hits_road / n_road
    assert paint_rate > 0.3, paint_rate  # ~0.45-0.6: lines are 1-2 px wide; cars and crossings hide some
    assert paint_rate > 10 * max(road_rate, 0.005), (paint_rate, road_rate)


def test_lidar_intensity_peaks_on_paint(log_dirs: list[Path]) -> None:
    on_paint, on_asphalt = [], []
    for log in log_dirs:
        sl = SensorLog(log)
        paint, centre = _paint_and_asphalt(sl)
        if len(paint) == 0:  # a city style with dashed centre lines and no edge lines
            continue
        paint_tree, centre_tree = cKDTree(paint[:, :2]), cKDTree(centre[:, :2])
        for ts in sl.lidar_timestamps():
            from topomask.av2 import read_lidar_sweep

            pts = read_lidar_sweep(sl.lidar_path(int(ts))).astype(np.float64)
            city = sl.poses.at(int(ts)).transform_points(pts[:, :3])
            near = np.hypot(pts[:, 0], pts[:, 1]) < 40
            d_paint, _ = paint_tree.query(city[near, :2])
            d_centre, _ = centre_tree.query(city[near, :2])
            inten = pts[near, 3]
            on_paint.append(inten[d_paint < 0.05])
            on_asphalt.append(inten[(d_centre < 0.3) & (d_paint > 1.0)])
    paint_i, asphalt_i = np.concatenate(on_paint), np.concatenate(on_asphalt)
    assert len(paint_i) > 100 and len(asphalt_i) > 1000
    assert np.median(paint_i) > 4 * np.median(asphalt_i), (np.median(paint_i), np.median(asphalt_i))


def test_lidar_returns_ground_and_objects_to_long_range(log_dirs: list[Path]) -> None:
    from topomask.av2 import read_lidar_sweep

    ranges, heights = [], []
    for log in log_dirs:
        sl = SensorLog(log)
        for ts in sl.lidar_timestamps()[:2]:
            pts = read_lidar_sweep(sl.lidar_path(int(ts))).astype(np.float64)
            ranges.append(np.linalg.norm(pts[:, :2], axis=1))
            heights.append(pts[:, 2])
    r, z = np.concatenate(ranges), np.concatenate(heights)
    assert r.max() > 150.0  # long range returns (walls, vehicles)
    assert np.sum(z > 2.0) > 0.05 * len(z)  # objects above the ground
    density = [np.sum((r >= a) & (r < a + 10)) / (np.pi * ((a + 10) ** 2 - a**2)) for a in (5, 25, 50, 90)]
    assert all(x > y for x, y in itertools.pairwise(density))  # points per m^2 fall with distance
