"""A miniature OpenLane-V2 Subset-A release in the official layout, for tests.

Written from the devkit's *documented* format, independently of ``topomask.gt.formats`` (whose writers it must
not share, so that a test reading this release checks our reader against the format rather than against our
own writer). Sources: OpenDriveLab/OpenLane-V2 ``data/README.md`` ("Hierarchy", "Meta Data", "Annotations"),
the output of its ``tutorials/Centerline.ipynb`` on the sample frame (train, 00492, 315970276749927222),
``openlanev2/centerline/preprocessing/collect.py`` and ``dataset/frame.py`` (read, not copied), summarised in
``docs/reference/data-formats.md`` ("OpenLane-V2 release layout" to "Collected pickles", "Argoverse 2 sensor logs").

Layout (``build_release``)::

    <root>/data_dict_subset_A.json                      {"train": {seg: ["<ts>.json", ...]}, "val": ..., "test": ...}
    <root>/<part>/<segment>/image/<camera>/<ts>.jpg     seven AV2 ring cameras, JPEG quality 80
    <root>/<part>/<segment>/info/<ts>.json              the frame, below

Info JSON (key order as in ``data/README.md``)::

    {version: str, segment_id: str, meta_data: {source: 'argoverse2', source_id: <AV2 log id>}, timestamp: int,
     sensor: {<camera>: {image_path: '<part>/<segment>/image/<camera>/<ts>.jpg',      # relative to <root>
                         extrinsic: {rotation 3x3, translation 3},                    # camera -> ego, metres
                         intrinsic: {K 3x3, distortion 3}}},                          # pixels; k1, k2, k3
     pose: {rotation 3x3, translation 3},                                              # ego -> city, metres
     annotation: {lane_centerline: [{id: str, points [201, 3], is_intersection_or_connector: bool}],
                  traffic_element: [{id: int, category: int, attribute: int, points [[x1, y1], [x2, y2]]}],
                  topology_lclc [n][n] 0/1, topology_lcte [n][t] 0/1}}

Frames: ego frame x forward, y left, z up; camera frame x right, y down, z forward (AV2). ``annotation`` is
written only in the parts of ``with_annotation_in`` (the public test split has none). Lane ids are strings, as
the notebook prints them (``data/README.md`` says int), stable along a segment; points lie in the ±50 m × ±25 m
box, 201 per line (what the devkit's val/test interval 20 turns into 11), rounded to 0.1 mm.
``version`` is ``"v2.0"``: no public info JSON shows the value (unverified).

Calibration: ``ring_front_center`` carries the sample frame's K, distortion and extrinsic (from the notebook's
output, the rotation as yaw/pitch/roll fitted to it); the six others plausible AV2 values (rounded from an AV2
Sensor log's calibration: ring layout, each camera looking outward). With ``image_scale`` < 1 the images shrink
and K scales with them, so that K still projects into the written image.

Timestamps (decided): the default segments take their real ones, the first ``frames_per_segment`` in time
order, when ``../shared/data/openlane-v2-split-defs`` is there (train 00492 / 00556 from
``data_dict_sample.json``, val 10000 / 10001 and test 20000 / 20001 from ``data_dict_subset_A.json``). Other
segment ids, and every segment where ``../shared`` is absent, get made-up 18-digit nanosecond timestamps
0.5 s apart, so the builder never needs ``../shared``. AV2 log ids are made up too (UUIDs derived from the
segment id, independent of the seed).

Scenes: per segment (and seed) a road of 1-3 forward and 0-2 oncoming lanes, bent by a constant curvature,
with a junction the ego drives towards at the segment's speed: every lane is cut into before / in / after
pieces with successor links, and a right turn (and sometimes a left turn) leaves the junction. Frames of a
segment see the junction at different distances, so the lanes change from frame to frame and with the seed.
Images: a vertical gradient plus low-resolution noise, with the lanes projected through K and the extrinsic.
Traffic elements (``traffic_elements`` per annotated frame, none by default): boxes in the upper half of the
original front image (pixels), drawn into it as filled rectangles, attribute 0..12 (category 1, a light, for
attributes 0-3, else 2, a sign, as the devkit's attribute list splits them), each linked to one centerline in
``topology_lcte``.

Pickles (``collect_pickles``): the unmodified devkit's ``collect()`` in its side venv, per part, as its
``data/OpenLane-V2/preprocess.py`` does (point interval 1 for train, 20 for val / test). ``collect()`` keeps
frames without ``annotation``: it converts their pose and calibration to arrays and leaves them otherwise as
read, so the test part's pickle holds every test frame, without an ``annotation`` key; a part without
segments gives a pickle of an empty dict.
"""

from __future__ import annotations

import itertools
import json
import math
import subprocess
import uuid
import zlib
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

PARTS = ("train", "val", "test")
DATA_DICT_NAME = "data_dict_subset_A.json"
PICKLE_NAME = "data_dict_subset_A_{part}.pkl"
VERSION = "v2.0"
SOURCE = "argoverse2"
POINTS_PER_LANE = 201
BOX_X, BOX_Y = 50.0, 25.0  # metres, half extents of the released GT box
FRAME_STEP_NS = 500_000_000  # 2 Hz
JPEG_QUALITY = 80
FRONT_CAMERA = "ring_front_center"
TE_COLOURS = ((40, 40, 220), (40, 200, 40), (40, 200, 230), (230, 230, 230))  # BGR: red, green, yellow, white
DECIMALS = 4

SHARED_SPLIT_DEFS = Path(__file__).resolve().parents[2] / "shared" / "data" / "openlane-v2-split-defs"
DEFAULT_SEGMENTS: Mapping[str, tuple[str, ...]] = {
    "train": ("00492", "00556"), "val": ("10000", "10001"), "test": ("20000", "20001")}
#: part -> the shared file listing that part's default segments' real timestamps
REAL_TIMESTAMP_FILES = {"train": "data_dict_sample.json", "val": DATA_DICT_NAME, "test": DATA_DICT_NAME}

#: the sample frame (train, 00492, 315970276749927222): its ego pose as the notebook prints it
SAMPLE_SEGMENT = "00492"
SAMPLE_TIMESTAMP = 315970276749927222
SAMPLE_POSE_ROTATION = ((-0.03161852, 0.99932457, 0.01872611),
                        (-0.99904989, -0.03103652, -0.0305949),
                        (-0.02999304, -0.01967568, 0.99935644))
SAMPLE_POSE_TRANSLATION = (6657.19639943, 1842.86566032, 59.89421563)


@dataclass(frozen=True)
class CameraSpec:
    """One AV2 ring camera: image size (px), pinhole K entries (px), distortion (k1, k2, k3) and mounting.

    The mounting is camera -> ego: yaw (about ego z, left positive), pitch (down positive) and roll of the
    optical axis in degrees, and the camera centre in the ego frame (metres).
    """

    width: int
    height: int
    fx: float
    cx: float
    cy: float
    distortion: tuple[float, float, float]
    yaw_pitch_roll_deg: tuple[float, float, float]
    translation: tuple[float, float, float]


CAMERAS: Mapping[str, CameraSpec] = {
    "ring_front_center": CameraSpec(1550, 2048, 1777.53967, 777.762878, 1016.31311,
                                    (-0.24479243, -0.19577468, 0.30131747), (-0.05, -0.57, -0.07),
                                    (1.63315125, 0.00800013, 1.38385219)),
    "ring_front_left": CameraSpec(2048, 1550, 1687.5, 1031.4, 768.3, (-0.2818, -0.0373, 0.1046),
                                  (44.9, 2.8, -0.1), (1.546, 0.204, 1.394)),
    "ring_front_right": CameraSpec(2048, 1550, 1685.9, 1028.0, 766.2, (-0.2816, -0.0331, 0.0992),
                                   (-45.0, 3.0, 0.1), (1.551, -0.199, 1.398)),
    "ring_rear_left": CameraSpec(2048, 1550, 1683.9, 1029.0, 765.8, (-0.2755, -0.0539, 0.1188),
                                 (153.1, 0.1, 0.0), (1.090, 0.126, 1.419)),
    "ring_rear_right": CameraSpec(2048, 1550, 1689.2, 1027.0, 770.8, (-0.2788, -0.0467, 0.1128),
                                  (-152.8, 0.0, 0.0), (1.101, -0.127, 1.415)),
    "ring_side_left": CameraSpec(2048, 1550, 1688.2, 1027.7, 765.5, (-0.2852, -0.0250, 0.0927),
                                 (99.2, 2.8, -0.2), (1.306, 0.276, 1.407)),
    "ring_side_right": CameraSpec(2048, 1550, 1686.8, 1029.0, 764.8, (-0.2836, -0.0322, 0.0992),
                                  (-98.9, 3.0, -0.4), (1.306, -0.279, 1.396)),
}
#: camera axes (x right, y down, z forward) in the ego frame of a camera looking straight ahead
_CAMERA_BASE = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


@dataclass(frozen=True)
class ReleaseInfo:
    """What ``build_release`` wrote.

    Attributes:
        root: the release root.
        data_dict: part -> segment id -> frame timestamps (str, time order), as in ``data_dict_subset_A.json``.
        log_ids: segment id -> its AV2 log id (``meta_data.source_id``).
        cameras: camera names, in the order of every frame's ``sensor``.
        image_sizes: camera -> (width, height) of its written images, px.
        annotated: the parts whose frames carry ``annotation``.
    """

    root: Path
    data_dict: Mapping[str, Mapping[str, tuple[str, ...]]]
    log_ids: Mapping[str, str]
    cameras: tuple[str, ...]
    image_sizes: Mapping[str, tuple[int, int]]
    annotated: tuple[str, ...]

    def part_of(self, segment_id: str) -> str:
        """The release part (train / val / test) holding ``segment_id``."""
        for part, segments in self.data_dict.items():
            if segment_id in segments:
                return part
        raise KeyError(f"segment {segment_id!r} is not in the release at {self.root}")

    def info_path(self, part: str, segment_id: str, timestamp: str) -> Path:
        """``<root>/<part>/<segment>/info/<ts>.json``."""
        return self.root / part / segment_id / "info" / f"{timestamp}.json"

    def image_path(self, part: str, segment_id: str, camera: str, timestamp: str) -> Path:
        """``<root>/<part>/<segment>/image/<camera>/<ts>.jpg``."""
        return self.root / image_relpath(part, segment_id, camera, timestamp)


def image_relpath(part: str, segment_id: str, camera: str, timestamp: str | int) -> str:
    """The ``image_path`` field: POSIX, relative to the release root."""
    return f"{part}/{segment_id}/image/{camera}/{timestamp}.jpg"


# ----------------------------------------------------------------------------------------------- geometry


def _rot_z(angle: float) -> np.ndarray:
    """(3, 3) rotation by ``angle`` radians about z (x towards y)."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _rot_y(angle: float) -> np.ndarray:
    """(3, 3) rotation by ``angle`` radians about y (z towards x: positive tips a forward axis down)."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _rot_x(angle: float) -> np.ndarray:
    """(3, 3) rotation by ``angle`` radians about x (y towards z)."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def camera_rotation(spec: CameraSpec) -> np.ndarray:
    """(3, 3) camera -> ego rotation: columns are the camera's x (right), y (down), z (forward) in the ego frame."""
    yaw, pitch, roll = np.radians(spec.yaw_pitch_roll_deg)
    return _rot_z(yaw) @ _rot_y(pitch) @ _rot_x(roll) @ _CAMERA_BASE


def camera_matrix(spec: CameraSpec, scale: float) -> np.ndarray:
    """(3, 3) K of the camera's image resized by ``scale`` (square pixels: fy = fx)."""
    f = spec.fx * scale
    return np.array([[f, 0.0, spec.cx * scale], [0.0, f, spec.cy * scale], [0.0, 0.0, 1.0]])


def _resample(points: np.ndarray, n: int) -> np.ndarray:
    """(n, 3) points equally spaced in arc length along the polyline ``points`` (K, 3)."""
    step = np.linalg.norm(np.diff(points, axis=0), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(step)])
    target = np.linspace(0.0, arc[-1], n)
    return np.stack([np.interp(target, arc, points[:, d]) for d in range(3)], axis=1)


def _inside_prefix(points: np.ndarray) -> np.ndarray:
    """The points of ``points`` (K, 3) before the polyline first leaves the GT box."""
    inside = (np.abs(points[:, 0]) <= BOX_X) & (np.abs(points[:, 1]) <= BOX_Y)
    leave = np.flatnonzero(~inside)
    return points if leave.size == 0 else points[: leave[0]]


@dataclass(frozen=True)
class _Scene:
    """One segment's road in the ego frame (metres): lanes y = offset + curvature x^2 / 2, z = grade x.

    ``junction`` is the x where the junction begins at the segment's first frame; the ego approaches it at
    ``speed`` m/s, and it wraps to the far end of a 60 m window once passed (the next block).
    """

    offsets: tuple[float, ...]  # lateral offset of each forward lane, right to left
    oncoming: tuple[float, ...]  # lateral offset of each oncoming lane
    curvature: float  # 1/m
    grade: float
    speed: float  # m/s
    junction: float
    junction_length: float
    right_radius: float
    left_radius: float | None  # None: no left turn

    def junction_at(self, seconds: float) -> float:
        """The junction's entry x after ``seconds`` of driving, in [-35, 25)."""
        return -35.0 + (self.junction + 35.0 - self.speed * seconds) % 60.0


def _scene(rng: np.random.Generator) -> _Scene:
    width = float(rng.uniform(3.2, 3.8))
    n_forward, n_oncoming = int(rng.integers(1, 4)), int(rng.integers(0, 3))
    right = -int(rng.integers(0, n_forward)) * width + float(rng.normal(0.0, 0.3))
    offsets = tuple(right + i * width for i in range(n_forward))
    oncoming = tuple(right + (n_forward + j) * width for j in range(n_oncoming))
    widest = max(abs(o) for o in offsets + oncoming)
    bend = min(0.004, (BOX_Y - 1.0 - widest) / (0.5 * BOX_X**2))
    return _Scene(offsets=offsets, oncoming=oncoming, curvature=float(rng.uniform(-bend, bend)),
                  grade=float(rng.uniform(-0.02, 0.02)), speed=float(rng.uniform(4.0, 12.0)),
                  junction=float(rng.uniform(-35.0, 25.0)), junction_length=float(rng.uniform(8.0, 14.0)),
                  right_radius=float(rng.uniform(6.0, 10.0)),
                  left_radius=float(rng.uniform(8.0, 12.0)) if rng.random() < 0.5 else None)


def _road(scene: _Scene, offset: float, x0: float, x1: float) -> np.ndarray:
    """(201, 3) centreline of the lane at ``offset`` from x0 to x1 (driving direction x0 -> x1)."""
    x = np.linspace(x0, x1, 400)
    dense = np.stack([x, offset + 0.5 * scene.curvature * x**2, scene.grade * x], axis=1)
    return _resample(dense, POINTS_PER_LANE)


def _turn(scene: _Scene, offset: float, start_x: float, radius: float, side: int) -> np.ndarray:
    """(201, 3) a 90-degree turn (side +1 left, -1 right) from the lane at ``offset``, then straight to the box edge."""
    heading = math.atan(scene.curvature * start_x)
    arc = np.linspace(0.0, math.pi / 2, 60)
    local_arc = np.stack([radius * np.sin(arc), side * radius * (1.0 - np.cos(arc))], axis=1)
    run = np.linspace(0.0, 2 * BOX_Y + 10.0, 600)[1:]
    local_run = np.stack([np.full_like(run, radius), side * (radius + run)], axis=1)
    local = np.concatenate([local_arc, local_run])
    c, s = math.cos(heading), math.sin(heading)
    start = np.array([start_x, offset + 0.5 * scene.curvature * start_x**2])
    xy = local @ np.array([[c, s], [-s, c]]) + start
    dense = np.concatenate([xy, scene.grade * xy[:, :1]], axis=1)
    return _resample(_inside_prefix(dense), POINTS_PER_LANE)


def _lanes(scene: _Scene, seconds: float, shift: float) -> tuple[list[np.ndarray], list[bool], list[tuple[int, int]]]:
    """The frame's centrelines (201, 3), their intersection flags and successor links (i, j): i ends where j starts.

    ``seconds`` since the segment's first frame; ``shift`` a lateral offset of the whole road (the ego's drift).
    """
    begin = scene.junction_at(seconds)
    end = begin + scene.junction_length
    lines: list[np.ndarray] = []
    flags: list[bool] = []
    links: list[tuple[int, int]] = []

    def chain(offset: float, stations: tuple[float, ...]) -> int:
        first = len(lines)
        for k, (a, b) in enumerate(itertools.pairwise(stations)):
            lines.append(_road(scene, offset + shift, a, b))
            flags.append(k == 1)
            if k:
                links.append((first + k - 1, first + k))
        return first

    approaches = [chain(o, (-BOX_X, begin, end, BOX_X)) for o in scene.offsets]
    for o in scene.oncoming:
        chain(o, (BOX_X, end, begin, -BOX_X))
    turns = [(approaches[0], scene.offsets[0], scene.right_radius, -1)]
    if scene.left_radius is not None:
        turns.append((approaches[-1], scene.offsets[-1], scene.left_radius, 1))
    for approach, offset, radius, side in turns:
        lines.append(_turn(scene, offset + shift, begin, radius, side))
        flags.append(True)
        links.append((approach, len(lines) - 1))
    return lines, flags, links


def _ego_pose(segment_id: str, rng: np.random.Generator, speed: float, stamps: Sequence[int]
              ) -> list[tuple[np.ndarray, np.ndarray]]:
    """(rotation (3, 3), translation (3,)) ego -> city per timestamp: driving straight at ``speed`` m/s.

    The sample segment passes through the sample frame's real pose, at its real timestamp where the segment
    has its real timestamps (else at its first frame).
    """
    if segment_id == SAMPLE_SEGMENT:
        anchor_rot, anchor_t = np.array(SAMPLE_POSE_ROTATION), np.array(SAMPLE_POSE_TRANSLATION)
        anchor_ns = SAMPLE_TIMESTAMP if abs(SAMPLE_TIMESTAMP - stamps[0]) < 60 * 10**9 else stamps[0]
    else:
        anchor_rot = _rot_z(float(rng.uniform(-math.pi, math.pi)))
        anchor_t = np.array([rng.uniform(500.0, 9000.0), rng.uniform(500.0, 5000.0), rng.uniform(10.0, 80.0)])
        anchor_ns = stamps[0]
    yaw_rate = float(rng.uniform(-0.02, 0.02))
    poses = []
    for ts in stamps:
        seconds = (ts - anchor_ns) / 1e9
        poses.append((_rot_z(yaw_rate * seconds) @ anchor_rot, anchor_t + speed * seconds * anchor_rot[:, 0]))
    return poses


# ----------------------------------------------------------------------------------------------- timestamps


def _real_timestamps(part: str, segment_id: str) -> list[int] | None:
    """The segment's real timestamps (time order) from ``../shared``; None where absent or not listed there."""
    if segment_id not in DEFAULT_SEGMENTS.get(part, ()):
        return None
    path = SHARED_SPLIT_DEFS / REAL_TIMESTAMP_FILES[part]
    if not path.is_file():
        return None
    names = json.loads(path.read_text()).get(part, {}).get(segment_id)
    return sorted(int(name.split(".")[0]) for name in names) if names else None


def made_up_timestamps(segment_id: str, count: int) -> list[int]:
    """``count`` 18-digit nanosecond timestamps 0.5 s apart; each segment starts at its own time."""
    key = int(segment_id) if segment_id.isdigit() else zlib.crc32(segment_id.encode()) % 100_000
    start = 315_966_000_000_000_000 + key * 60 * 1_000_000_000 + 49_927_210
    return [start + k * FRAME_STEP_NS for k in range(count)]


def _timestamps(part: str, segment_id: str, count: int) -> list[int]:
    """The segment's first ``count`` timestamps (ns): real where ``../shared`` lists them, else made up."""
    real = _real_timestamps(part, segment_id)
    if real is None:
        return made_up_timestamps(segment_id, count)
    if len(real) < count:
        raise ValueError(f"segment {segment_id} has {len(real)} frames, {count} asked for")
    return real[:count]


def log_id_of(segment_id: str) -> str:
    """The made-up AV2 log id (a UUID string, as AV2's) of a segment."""
    return str(uuid.uuid5(uuid.NAMESPACE_URL, f"topomask-olv2-release/{segment_id}"))


# ----------------------------------------------------------------------------------------------- writing


def _draw(image: np.ndarray, lines: Sequence[np.ndarray], rotation: np.ndarray, translation: np.ndarray,
          K: np.ndarray) -> None:
    """Draw the ego-frame polylines (K, 3) projected into the camera (in place), where they are in front of it."""
    height, width = image.shape[:2]
    thickness = max(1, round(width / 256))
    for line in lines:
        cam = (line - translation) @ rotation
        front = cam[:, 2] > 1.0
        uv = cam[:, :2] / np.where(front, cam[:, 2], 1.0)[:, None] * K[0, 0] + K[:2, 2]
        visible = np.flatnonzero(front & (np.abs(uv[:, 0]) < 4 * width) & (np.abs(uv[:, 1]) < 4 * height))
        for run in np.split(visible, np.flatnonzero(np.diff(visible) > 1) + 1):
            if len(run) > 1:
                cv2.polylines(image, [np.round(uv[run]).astype(np.int32)], False, (235, 235, 235), thickness)


def _image(rng: np.random.Generator, width: int, height: int) -> np.ndarray:
    """(height, width, 3) uint8 BGR: a sky-to-road vertical gradient plus noise, drawn at 1/32 and upsampled."""
    rows, cols = height // 32 + 2, width // 32 + 2
    sky, road = rng.uniform(120, 220, 3), rng.uniform(40, 110, 3)
    t = np.linspace(0.0, 1.0, rows)[:, None, None]
    small = sky * (1 - t) + road * t + rng.uniform(0, 36, (rows, cols, 3))
    return cv2.resize(small.astype(np.uint8), (width, height), interpolation=cv2.INTER_LINEAR)


def _matrix(value: np.ndarray) -> list:
    """A float array as nested lists of floats (JSON), rounded to 1e-10."""
    return np.round(np.asarray(value, dtype=np.float64), 10).tolist()


def _traffic_elements(rng: np.random.Generator, count: int, width: int, height: int, lanes: int
                      ) -> tuple[list[dict[str, Any]], list[list[int]]]:
    """``count`` traffic elements in a ``width x height`` front image and the ``(lanes, count)`` lcte links (element
    ``k`` to centerline ``k % lanes``)."""
    elements = []
    for k in range(count):
        w, h = rng.uniform(0.02, 0.05) * width, rng.uniform(0.03, 0.08) * height
        x1, y1 = rng.uniform(0.1, 0.85) * width, rng.uniform(0.05, 0.4) * height
        attribute = int(rng.integers(0, 13))
        elements.append({"id": 2000 + k, "category": 1 if attribute < 4 else 2, "attribute": attribute,
                         "points": [[round(x1, 2), round(y1, 2)], [round(x1 + w, 2), round(y1 + h, 2)]]})
    lcte = [[int(lanes and k % lanes == i) for k in range(count)] for i in range(lanes)]
    return elements, lcte


def _frame_json(part: str, segment_id: str, log_id: str, ts: int, pose: tuple[np.ndarray, np.ndarray],
                calibration: Mapping[str, tuple[np.ndarray, np.ndarray, np.ndarray]],
                lanes: tuple[list[np.ndarray], list[bool], list[tuple[int, int]]] | None,
                traffic: tuple[list[dict[str, Any]], list[list[int]]] = ([], [])) -> dict[str, Any]:
    """The info JSON dict of one frame; ``lanes`` None writes no ``annotation``; ``traffic`` is the frame's
    ``(traffic_element, topology_lcte)``."""
    sensor = {cam: {"image_path": image_relpath(part, segment_id, cam, ts),
                    "extrinsic": {"rotation": _matrix(rot), "translation": _matrix(trans)},
                    "intrinsic": {"K": _matrix(K), "distortion": list(CAMERAS[cam].distortion)}}
              for cam, (rot, trans, K) in calibration.items()}
    frame: dict[str, Any] = {"version": VERSION, "segment_id": segment_id,
                             "meta_data": {"source": SOURCE, "source_id": log_id}, "timestamp": ts,
                             "sensor": sensor, "pose": {"rotation": _matrix(pose[0]), "translation": _matrix(pose[1])}}
    if lanes is not None:
        lines, flags, links = lanes
        lclc = [[0] * len(lines) for _ in lines]
        for i, j in links:
            lclc[i][j] = 1
        frame["annotation"] = {
            "lane_centerline": [{"id": str(1000 + i), "points": np.round(p, DECIMALS).tolist(),
                                 "is_intersection_or_connector": flag}
                                for i, (p, flag) in enumerate(zip(lines, flags))],
            "traffic_element": traffic[0], "topology_lclc": lclc,
            "topology_lcte": traffic[1] if traffic[0] else [[] for _ in lines]}
    return frame


def _write_segment(root: Path, part: str, segment_id: str, stamps: list[int], seed: int, annotated: bool,
                   calibration: Mapping[str, tuple[np.ndarray, np.ndarray, np.ndarray]],
                   sizes: Mapping[str, tuple[int, int]], traffic_elements: int = 0) -> None:
    """Write one segment's images and info JSONs; ``calibration`` is camera -> (rotation, translation, K);
    ``traffic_elements`` per annotated frame in the front camera."""
    key = int(segment_id) if segment_id.isdigit() else zlib.crc32(segment_id.encode())
    rng = np.random.default_rng([seed, key])
    scene = _scene(rng)
    poses = _ego_pose(segment_id, rng, scene.speed, stamps)
    for k, (ts, pose) in enumerate(zip(stamps, poses)):
        frame_rng = np.random.default_rng([seed, key, k])
        lanes = _lanes(scene, (ts - stamps[0]) / 1e9, float(frame_rng.normal(0.0, 0.1)))
        count = traffic_elements if annotated else 0
        traffic = _traffic_elements(np.random.default_rng([seed, key, k, 1]), count, *sizes[FRONT_CAMERA],
                                    len(lanes[0]))
        for cam, (rot, trans, K) in calibration.items():
            image = _image(frame_rng, *sizes[cam])
            _draw(image, lanes[0], rot, trans, K)
            for element in traffic[0] if cam == FRONT_CAMERA else ():
                (x1, y1), (x2, y2) = element["points"]
                cv2.rectangle(image, (round(x1), round(y1)), (round(x2), round(y2)),
                              TE_COLOURS[element["attribute"] % len(TE_COLOURS)], -1)
            path = root / image_relpath(part, segment_id, cam, ts)
            path.parent.mkdir(parents=True, exist_ok=True)
            if not cv2.imwrite(str(path), image, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY]):
                raise OSError(f"cv2 could not write {path}")
        info = root / part / segment_id / "info" / f"{ts}.json"
        info.parent.mkdir(parents=True, exist_ok=True)
        frame = _frame_json(part, segment_id, log_id_of(segment_id), ts, pose, calibration,
                            lanes if annotated else None, traffic)
        info.write_text(json.dumps(frame))


def build_release(root: Path, segments: Mapping[str, Sequence[str]] | None = None, frames_per_segment: int = 2,
                  seed: int = 0, with_annotation_in: Iterable[str] = ("train", "val"),
                  image_scale: float = 1.0, traffic_elements: int = 0) -> ReleaseInfo:
    """Write a miniature OpenLane-V2 Subset-A release under ``root`` (layout and format: module docstring).

    Args:
        root: the release root (created).
        segments: part -> segment ids; default train 00492 / 00556, val 10000 / 10001, test 20000 / 20001.
        frames_per_segment: frames written per segment (the first ones in time).
        seed: lanes, poses of made-up segments and images; two seeds give different releases.
        with_annotation_in: the parts whose info JSONs carry ``annotation``.
        image_scale: image size relative to AV2's (K scales with it); 1.0 writes the real sizes.
        traffic_elements: traffic elements in each annotated frame's front image (0: the ``traffic_element``
            lists stay empty).

    Returns:
        What was written.
    """
    segments = DEFAULT_SEGMENTS if segments is None else segments
    unknown = set(segments) - set(PARTS)
    if unknown:
        raise ValueError(f"unknown parts {sorted(unknown)}: expected a subset of {PARTS}")
    if frames_per_segment < 1 or not 0.0 < image_scale <= 1.0 or traffic_elements < 0:
        raise ValueError("frames_per_segment must be >= 1, image_scale in (0, 1] and traffic_elements >= 0")
    annotated = tuple(p for p in PARTS if p in set(with_annotation_in))
    sizes = {cam: (max(8, round(s.width * image_scale)), max(8, round(s.height * image_scale)))
             for cam, s in CAMERAS.items()}
    calibration = {cam: (camera_rotation(s), np.array(s.translation), camera_matrix(s, sizes[cam][0] / s.width))
                   for cam, s in CAMERAS.items()}
    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    data_dict: dict[str, dict[str, tuple[str, ...]]] = {part: {} for part in PARTS}
    for part in PARTS:
        for segment_id in segments.get(part, ()):
            stamps = _timestamps(part, segment_id, frames_per_segment)
            _write_segment(root, part, segment_id, stamps, seed, part in annotated, calibration, sizes,
                           traffic_elements)
            data_dict[part][segment_id] = tuple(str(ts) for ts in stamps)
    listing = {part: {seg: [f"{ts}.json" for ts in stamps] for seg, stamps in segs.items()}
               for part, segs in data_dict.items()}
    (root / DATA_DICT_NAME).write_text(json.dumps(listing, indent=1))  # as upstream's file
    log_ids = {seg: log_id_of(seg) for segs in data_dict.values() for seg in segs}
    return ReleaseInfo(root=root, data_dict=data_dict, log_ids=log_ids, cameras=tuple(CAMERAS),
                       image_sizes=sizes, annotated=annotated)


def write_split_file(path: Path, assignment: Mapping[str, Iterable[str]], release: ReleaseInfo) -> Path:
    """Write a geographic split JSON in the TopoMaskV3 fork's format and return its path.

    The fork's ``data/Subset-A-<split>/data_dict_subset_A_<split>.json`` (artest08/OpenLane-V2, branch
    ``different_splits``; ``docs/reference/data-formats.md``, "The geographic splits (TopoMaskV3 fork)"): the
    data_dict format dumped with ``indent=4``, always with the three keys (far splits have ``"test": {}``), each
    segment whole with its release frames, wherever in the release it lies.

    Args:
        path: the file to write (parents created).
        assignment: split part (train / val / test) -> segment ids of ``release``.
        release: the release the segments come from.

    Raises:
        ValueError: an unknown part, or a segment listed twice.
        KeyError: a segment not in the release.
    """
    unknown = set(assignment) - set(PARTS)
    if unknown:
        raise ValueError(f"unknown split parts {sorted(unknown)}: expected a subset of {PARTS}")
    out: dict[str, dict[str, list[str]]] = {part: {} for part in PARTS}
    seen: set[str] = set()
    for part in PARTS:
        for segment_id in assignment.get(part, ()):
            if segment_id in seen:
                raise ValueError(f"segment {segment_id!r} is assigned twice")
            seen.add(segment_id)
            stamps = release.data_dict[release.part_of(segment_id)][segment_id]
            out[part][segment_id] = [f"{ts}.json" for ts in stamps]
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=4))
    return path


#: run by the devkit's side venv: its own collect(), per part, as data/OpenLane-V2/preprocess.py calls it
_COLLECT_SCRIPT = """
import json, sys
from openlanev2.centerline.preprocessing import collect
root, name = sys.argv[1], sys.argv[2]
with open(f"{root}/{name}") as fh:
    data_dict = json.load(fh)
for split, segments in data_dict.items():
    collect(root, {split: segments}, f"{name.split('.')[0]}_{split}", point_interval=1 if split == "train" else 20)
"""


def collect_pickles(release: ReleaseInfo, python: Path, timeout_s: float = 600.0) -> dict[str, Path]:
    """Write ``<root>/data_dict_subset_A_<part>.pkl`` with the unmodified devkit's ``collect()``.

    Args:
        release: a release from :func:`build_release`.
        python: the devkit side venv's interpreter (``.cache/devkit-venv/bin/python``).
        timeout_s: limit for the devkit's run, seconds.

    Returns:
        part -> its pickle, for all three parts (a part without segments gets a pickle of ``{}``; the test
        part's frames are there without ``annotation``: see the module docstring).

    Raises:
        RuntimeError: the devkit failed (the message ends with its stderr).
    """
    run = subprocess.run([str(python), "-c", _COLLECT_SCRIPT, str(release.root), DATA_DICT_NAME],
                         capture_output=True, text=True, timeout=timeout_s)
    if run.returncode != 0:
        raise RuntimeError(f"the devkit's collect failed ({python}):\n{run.stderr[-3000:]}")
    return {part: release.root / PICKLE_NAME.format(part=part) for part in PARTS}
