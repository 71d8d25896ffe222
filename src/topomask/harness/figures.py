"""Pictures of one frame: GT against predictions in BEV, and the same lanes in the seven cameras.

BEV panels follow the ego frame as seen from above with x (forward) up and y (left) to the left;
lanes are coloured by height z (metres, shared colour scale), with an arrow at the middle of each
lane for its direction and dashed grey arrows from three quarters along a lane to a quarter along
each successor (topology: an end-to-start arrow would have zero length).
Camera panels project the ego-frame lane points through each camera's calibration
(``frame['sensor'][camera]``: camera -> ego extrinsic, intrinsic K; AV2 camera axes x right, y down,
z forward) onto its image: GT in green, predictions in magenta.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np

GT_BGR = (60, 200, 60)
PRED_BGR = (220, 40, 220)
MIN_DEPTH_M = 0.5


def lanes_of(frame: Mapping[str, Any]) -> tuple[list[np.ndarray], np.ndarray]:
    """(polylines (K, 3) ego metres, successor matrix (L, L)) of a GT frame or a prediction frame."""
    body = frame.get("annotation") or frame.get("predictions") or {}
    lanes = [np.asarray(lane["points"], dtype=np.float64) for lane in body.get("lane_centerline", [])]
    topology = np.asarray(body.get("topology_lclc", np.zeros((len(lanes), len(lanes)))), dtype=np.float64)
    return lanes, topology


def project(points_ego: np.ndarray, rotation: np.ndarray, translation: np.ndarray, K: np.ndarray) -> tuple:
    """Ego points (N, 3) -> pixel coordinates (N, 2) and a mask of points in front of the camera.

    ``rotation`` / ``translation`` map camera to ego (``p_ego = R p_cam + t``).
    """
    cam = (np.asarray(points_ego, dtype=np.float64) - np.asarray(translation)) @ np.asarray(rotation)
    in_front = cam[:, 2] > MIN_DEPTH_M
    uv = (cam @ np.asarray(K, dtype=np.float64).T)[:, :2] / np.maximum(cam[:, 2:3], MIN_DEPTH_M)
    return uv, in_front


def draw_bev(gt: Mapping[str, Any], pred: Mapping[str, Any], path: Path, title: str = "",
             extent_m: tuple[float, float, float, float] = (-50.0, 50.0, -25.0, 25.0),
             topology_threshold: float = 0.5) -> Path:
    """Two BEV panels (GT, predictions) for one frame; returns ``path`` (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection

    panels = [("ground truth", *lanes_of(gt)), ("prediction", *lanes_of(pred))]
    all_z = np.concatenate([lane[:, 2] for _, lanes, _ in panels for lane in lanes] or [np.zeros(1)])
    norm = plt.Normalize(float(all_z.min()), float(max(all_z.max(), all_z.min() + 1e-3)))
    x_min, x_max, y_min, y_max = extent_m
    fig, axes = plt.subplots(1, 2, figsize=(7.5, 7.0), sharey=True)
    for ax, (name, lanes, topology) in zip(axes, panels):
        for lane in lanes:
            segments = np.stack([lane[:-1, [1, 0]], lane[1:, [1, 0]]], axis=1)
            collection = LineCollection(segments, cmap="viridis", norm=norm, linewidths=2)
            collection.set_array(0.5 * (lane[:-1, 2] + lane[1:, 2]))
            ax.add_collection(collection)
            mid = len(lane) // 2
            tail, head = lane[max(mid - 1, 0)], lane[min(mid + 1, len(lane) - 1)]
            ax.annotate("", xy=(head[1], head[0]), xytext=(tail[1], tail[0]),
                        arrowprops={"arrowstyle": "->", "color": "black", "lw": 1})
        for i, j in zip(*np.nonzero(topology >= topology_threshold)):
            if i < len(lanes) and j < len(lanes):
                a, b = lanes[i][(3 * len(lanes[i])) // 4], lanes[j][len(lanes[j]) // 4]
                ax.annotate("", xy=(b[1], b[0]), xytext=(a[1], a[0]),
                            arrowprops={"arrowstyle": "->", "color": "0.6", "lw": 0.8, "linestyle": "--"})
        ax.set_xlim(y_max, y_min)
        ax.set_ylim(x_min, x_max)
        ax.set_aspect("equal")
        ax.set_title(f"{name} ({len(lanes)} lanes)", fontsize=9)
        ax.set_xlabel("y (m, left)")
        ax.plot([0], [0], marker="^", color="red")
    axes[0].set_ylabel("x (m, forward)")
    fig.colorbar(plt.cm.ScalarMappable(norm=norm, cmap="viridis"), ax=axes, shrink=0.6, label="z (m)")
    fig.suptitle(title, fontsize=7, wrap=True)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _draw_lanes(image: np.ndarray, lanes: Sequence[np.ndarray], calib: Mapping[str, Any], colour: tuple) -> None:
    rotation = np.asarray(calib["extrinsic"]["rotation"])
    translation = np.asarray(calib["extrinsic"]["translation"])
    K = np.asarray(calib["intrinsic"]["K"])
    for lane in lanes:
        uv, ok = project(lane, rotation, translation, K)
        for a, b, keep in zip(uv[:-1], uv[1:], ok[:-1] & ok[1:]):
            if keep:
                cv2.line(image, tuple(int(v) for v in np.round(a)), tuple(int(v) for v in np.round(b)), colour, 2,
                         cv2.LINE_AA)


def draw_cameras(frame: Mapping[str, Any], pred: Mapping[str, Any], data_root: Path, path: Path) -> Path:
    """The frame's camera images (a grid) with GT and predicted lanes projected; returns ``path``."""
    gt_lanes, _ = lanes_of(frame)
    pred_lanes, _ = lanes_of(pred)
    tiles = []
    from topomask.model.bev import RING_CAMERAS

    cameras = sorted(frame["sensor"], key=lambda c: RING_CAMERAS.index(c) if c in RING_CAMERAS else len(RING_CAMERAS))
    for camera in cameras:
        calib = frame["sensor"][camera]
        image_path = Path(data_root) / calib["image_path"]
        image = cv2.imread(str(image_path))
        if image is None:
            raise FileNotFoundError(f"{image_path}: camera image of {camera} not found or unreadable")
        _draw_lanes(image, gt_lanes, calib, GT_BGR)
        _draw_lanes(image, pred_lanes, calib, PRED_BGR)
        cv2.putText(image, camera, (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 255), 1, cv2.LINE_AA)
        tiles.append(image)
    height = max(t.shape[0] for t in tiles)
    tiles = [cv2.resize(t, (int(t.shape[1] * height / t.shape[0]), height)) for t in tiles]
    columns = 4
    width = max(t.shape[1] for t in tiles)
    rows = [tiles[i : i + columns] for i in range(0, len(tiles), columns)]
    canvas = np.zeros((height * len(rows), width * columns, 3), dtype=np.uint8)
    for r, row in enumerate(rows):
        for c, tile in enumerate(row):
            canvas[r * height : (r + 1) * height, c * width : c * width + tile.shape[1]] = tile
    path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), canvas):
        raise OSError(f"{path}: could not write the camera picture")
    return path
