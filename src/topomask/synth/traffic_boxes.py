"""Per-keyframe front-camera boxes of the visible traffic elements, and the log's side file.

A traffic element's box is the tight image box of its housing (light) or panel (sign) corners
projected by the log's ``ring_front_center`` pinhole (the image as written: pixel ``u`` spans
``[u, u + 1)``, x right, y down), clipped to the image. An element is dropped when

* any corner lies behind the camera, or its face is farther than ``MAX_RANGE_M`` (80 m);
* the camera is not in front of its face (more than ``MAX_VIEW_ANGLE_DEG`` off its facing direction:
  OpenLane-V2 labels the faces of lights and signs that address the ego);
* less than ``MIN_IN_IMAGE_FRACTION`` of the projected box lies inside the image, or the clipped box is
  narrower or lower than ``MIN_BOX_PX`` pixels;
* fewer than ``MIN_VISIBLE_FRACTION`` of the pixels whose centre ray meets its housing / lamp (or panel)
  see it first (every pixel of the box, or a regular grid of about ``MAX_OCCLUSION_SAMPLES`` of them): the
  scene's depth (``render.render_depth``, the same ray casting as the images, every object included) must
  not be nearer than the element's own hit by more than ``OCCLUSION_TOL_M``.

Side file ``<log>/topomask_traffic_elements.json`` (see ``docs/traffic-elements.md``)::

    {"format": "topomask-traffic-elements", "version": 1, "camera": "ring_front_center",
     "image_size": [W, H], "max_range_m": 80.0,
     "elements": [{"id", "category", "junction", "position_m": [x, y, z] (face centre, city frame),
                   "controls": [AV2 lane-segment ids]}],
     "frames": {"<timestamp_ns>": [{"id", "category", "attribute", "points": [[x1, y1], [x2, y2]]}]}}
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..io import write_json_atomic
from .raycast import NEAR, ray_box
from .sensors import Camera
from .traffic import CATEGORY_LIGHT, TrafficElement

SIDE_FILE = "topomask_traffic_elements.json"
SIDE_FORMAT = "topomask-traffic-elements"
SIDE_VERSION = 1
FRONT_CAMERA = "ring_front_center"
MAX_RANGE_M = 80.0
MAX_VIEW_ANGLE_DEG = 75.0
MIN_BOX_PX = 2.0
MIN_IN_IMAGE_FRACTION = 0.5
MIN_VISIBLE_FRACTION = 0.5
OCCLUSION_TOL_M = 0.05
MAX_OCCLUSION_SAMPLES = 400
"""Pixels tested per element at most (a regular stride over the box at high resolutions)."""


def _corners(row: np.ndarray) -> np.ndarray:
    """The 8 corners (8, 3) of box row ``row`` (12,), city metres."""
    c, s = np.cos(row[3]), np.sin(row[3])
    out = []
    for sx in (-1.0, 1.0):
        for sy in (-1.0, 1.0):
            for sz in (0.0, 1.0):
                out.append([row[0] + c * sx * row[4] - s * sy * row[5], row[1] + s * sx * row[4] + c * sy * row[5],
                            row[2] + sz * row[6]])
    return np.array(out)


def _parts(te: TrafficElement, timestamp_ns: int) -> list[np.ndarray]:
    """The rows that are the element's face: housing and lit lamp for a light, the panel for a sign."""
    if te.category == CATEGORY_LIGHT:
        return [te.face, te.objects_at(timestamp_ns)[-1]]
    return [te.face]


def element_box(te: TrafficElement, timestamp_ns: int, cam: Camera, R: np.ndarray, origin: np.ndarray,
                depth: np.ndarray) -> list[list[float]] | None:
    """The element's box ``[[x1, y1], [x2, y2]]`` (front-image pixels) or None where it is dropped.

    ``R`` (3, 3) camera -> city, ``origin`` (3,) the camera centre (city metres), ``depth`` (H, W) the rendered
    scene depth of this camera (metres along each pixel's ray).
    """
    corners = _corners(te.face)
    centre = corners.mean(axis=0)
    to_cam = origin[:2] - centre[:2]
    dist = float(np.linalg.norm(centre - origin))
    if dist > MAX_RANGE_M:
        return None
    facing = -te.heading
    cos_view = float(to_cam @ facing) / max(float(np.linalg.norm(to_cam)), 1e-9)
    if cos_view < np.cos(np.radians(MAX_VIEW_ANGLE_DEG)):
        return None
    cam_pts = (corners - origin) @ R
    if np.any(cam_pts[:, 2] <= NEAR):
        return None
    u = cam.fx * cam_pts[:, 0] / cam_pts[:, 2] + cam.cx
    v = cam.fy * cam_pts[:, 1] / cam_pts[:, 2] + cam.cy
    x1, x2, y1, y2 = float(u.min()), float(u.max()), float(v.min()), float(v.max())
    cx1, cx2 = max(x1, 0.0), min(x2, float(cam.width))
    cy1, cy2 = max(y1, 0.0), min(y2, float(cam.height))
    if cx2 - cx1 < MIN_BOX_PX or cy2 - cy1 < MIN_BOX_PX:
        return None
    if (cx2 - cx1) * (cy2 - cy1) < MIN_IN_IMAGE_FRACTION * (x2 - x1) * (y2 - y1):
        return None
    parts = _parts(te, timestamp_ns)
    hits = visible = 0
    rows, cols = range(int(np.floor(cy1)), int(np.ceil(cy2))), range(int(np.floor(cx1)), int(np.ceil(cx2)))
    stride = max(1, int(np.ceil(np.sqrt(len(rows) * len(cols) / MAX_OCCLUSION_SAMPLES))))
    for row in rows[::stride]:
        for col in cols[::stride]:
            d = R @ np.array([(col + 0.5 - cam.cx) / cam.fx, (row + 0.5 - cam.cy) / cam.fy, 1.0])
            d /= np.linalg.norm(d)
            ts = [ray_box(p, origin[0], origin[1], origin[2], d[0], d[1], d[2])[0] for p in parts]
            ts = [t for t in ts if t > 0]
            if not ts:
                continue
            hits += 1
            visible += int(depth[row, col] >= min(ts) - OCCLUSION_TOL_M)
    if hits == 0 or visible < MIN_VISIBLE_FRACTION * hits:
        return None
    return [[cx1, cy1], [cx2, cy2]]


def frame_elements(elements: list[TrafficElement], timestamp_ns: int, cam: Camera, ego_R: np.ndarray,
                   ego_t: np.ndarray, depth: np.ndarray) -> list[dict[str, Any]]:
    """The visible elements of one keyframe as side-file entries (element order), ego pose ego -> city."""
    R = ego_R @ cam.R
    origin = ego_R @ cam.t + ego_t
    out = []
    for te in elements:
        if np.hypot(te.face[0] - origin[0], te.face[1] - origin[1]) > MAX_RANGE_M + 1.0:
            continue  # cheap pre-filter; element_box applies the exact 3D range of the face centre
        points = element_box(te, timestamp_ns, cam, R, origin, depth)
        if points is not None:
            out.append({"id": te.id, "category": te.category, "attribute": te.attribute_at(timestamp_ns),
                        "points": [[round(x, 3) for x in p] for p in points]})
    return out


def write_side_file(log_dir: Path, elements: list[TrafficElement], cam: Camera,
                    frames: dict[int, list[dict[str, Any]]]) -> Path:
    """Write ``<log_dir>/topomask_traffic_elements.json`` (elements seen in any frame, and every keyframe)."""
    seen = {e["id"] for entries in frames.values() for e in entries}
    doc = {
        "format": SIDE_FORMAT,
        "version": SIDE_VERSION,
        "camera": FRONT_CAMERA,
        "image_size": [cam.width, cam.height],
        "max_range_m": MAX_RANGE_M,
        "elements": [{"id": te.id, "category": te.category, "junction": te.junction,
                      "position_m": [round(float(x), 3) for x in _corners(te.face).mean(axis=0)],
                      "controls": [int(x) for x in te.controls]} for te in elements if te.id in seen],
        "frames": {str(ts): entries for ts, entries in sorted(frames.items())},
    }
    return write_json_atomic(log_dir / SIDE_FILE, doc)
