"""Write Argoverse 2 sensor-log files, byte-format-compatible with the real ones.

Checked against the real AV2 test logs (``docs/reference/data-formats.md``, "Real test data"): uncompressed
Feather V2 with pandas metadata; poses ``timestamp_ns`` int64 + ``qw qx qy qz tx_m ty_m tz_m`` float64;
extrinsics ``sensor_name`` + the same float64 columns (sensor->ego); intrinsics ``fx_px fy_px
cx_px cy_px k1 k2 k3`` float64 and ``height_px width_px`` uint16; LiDAR ``x y z`` float16 (ego
frame), ``intensity laser_number`` uint8, ``offset_ns`` int32; map JSON with AV2's key order
and coordinates rounded to 1 cm; ``{"R": [4], "t": [2], "s": 3.33}`` Sim(2) (city -> raster at
0.3 m per cell: ``pixel = s (p_city + t)``) and a float16 ground-height raster indexed
``[row = y, col = x]``.
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.feather as feather

from .lanes import CityMap
from .render import LidarSweep
from .sensors import LIDAR_NAME, Camera, Lidar, quat_wxyz
from .terrain import Terrain

GROUND_RES_M = 0.3


def _write_feather(df: pd.DataFrame, path: Path) -> None:
    """Uncompressed Feather V2 with pandas metadata; text columns as ``string`` (not pandas 3's ``large_string``)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    table = pa.Table.from_pandas(df, preserve_index=False)
    fields = [pa.field(f.name, pa.string()) if pa.types.is_large_string(f.type) else f for f in table.schema]
    table = table.cast(pa.schema(fields, metadata=table.schema.metadata))
    feather.write_feather(table, str(path), compression="uncompressed")


def write_poses(log_dir: Path, timestamps_ns: np.ndarray, rotations: np.ndarray, translations: np.ndarray) -> None:
    """``city_SE3_egovehicle.feather``: ego->city poses (T,), (T, 3, 3), (T, 3)."""
    q = np.array([quat_wxyz(R) for R in rotations])
    df = pd.DataFrame({
        "timestamp_ns": timestamps_ns.astype(np.int64),
        "qw": q[:, 0], "qx": q[:, 1], "qy": q[:, 2], "qz": q[:, 3],
        "tx_m": translations[:, 0], "ty_m": translations[:, 1], "tz_m": translations[:, 2],
    })
    _write_feather(df, log_dir / "city_SE3_egovehicle.feather")


def write_calibration(log_dir: Path, cams: list[Camera], lidar: Lidar) -> None:
    """``calibration/egovehicle_SE3_sensor.feather`` (sensor->ego) and ``calibration/intrinsics.feather``."""
    rows = [(c.name, c.R, c.t) for c in cams] + [(LIDAR_NAME, lidar.R, lidar.t)]
    q = np.array([quat_wxyz(R) for _, R, _ in rows])
    t = np.array([tr for _, _, tr in rows])
    ext = pd.DataFrame({
        "sensor_name": [n for n, _, _ in rows],
        "qw": q[:, 0], "qx": q[:, 1], "qy": q[:, 2], "qz": q[:, 3],
        "tx_m": t[:, 0], "ty_m": t[:, 1], "tz_m": t[:, 2],
    })
    _write_feather(ext, log_dir / "calibration" / "egovehicle_SE3_sensor.feather")
    intr = pd.DataFrame({
        "sensor_name": [c.name for c in cams],
        "fx_px": [c.fx for c in cams], "fy_px": [c.fy for c in cams],
        "cx_px": [c.cx for c in cams], "cy_px": [c.cy for c in cams],
        "k1": 0.0, "k2": 0.0, "k3": 0.0,
        "height_px": np.array([c.height for c in cams], np.uint16),
        "width_px": np.array([c.width for c in cams], np.uint16),
    })
    _write_feather(intr, log_dir / "calibration" / "intrinsics.feather")


def _pts(a: np.ndarray) -> list[dict[str, float]]:
    """AV2 point records, rounded to 1 cm as in the real map files."""
    return [{"x": x, "y": y, "z": z} for x, y, z in np.round(np.asarray(a, np.float64), 2).tolist()]


def crop_ids(cmap: CityMap, centres: dict[int, np.ndarray], route_xy: np.ndarray,
             radius: float) -> dict[str, list[int]]:
    """Ids of map elements with a point within ``radius`` m of the route (P, 2), as AV2's per-log crops."""
    def near(points: np.ndarray) -> bool:
        d = np.linalg.norm(points[:, None, :2] - route_xy[None], axis=2)
        return bool(d.min() < radius)

    return {
        "lane_segments": [i for i in sorted(cmap.lanes) if near(centres[i][:: max(1, len(centres[i]) // 8)])],
        "drivable_areas": [i for i in sorted(cmap.drivable_areas) if near(cmap.drivable_areas[i])],
        "pedestrian_crossings": [i for i in sorted(cmap.crossings) if near(np.concatenate(cmap.crossings[i]))],
    }


def write_map(log_dir: Path, log_id: str, city_code: str, map_number: int, cmap: CityMap,
              ids: dict[str, list[int]]) -> Path:
    """``map/log_map_archive_<log>____<CITY>_city_<n>.json`` for the cropped element ids."""
    crossings = {}
    for i in ids["pedestrian_crossings"]:
        e1, e2 = cmap.crossings[i]
        crossings[str(i)] = {"edge1": _pts(e1), "edge2": _pts(e2), "id": i}
    lanes = {}
    for i in ids["lane_segments"]:
        ln = cmap.lanes[i]
        lanes[str(i)] = {
            "id": i, "is_intersection": ln.is_intersection, "lane_type": ln.lane_type,
            "left_lane_boundary": _pts(ln.left), "left_lane_mark_type": ln.left_mark,
            "right_lane_boundary": _pts(ln.right), "right_lane_mark_type": ln.right_mark,
            "successors": list(ln.successors), "predecessors": list(ln.predecessors),
            "right_neighbor_id": ln.right_neighbor, "left_neighbor_id": ln.left_neighbor,
        }
    areas = {str(i): {"area_boundary": _pts(cmap.drivable_areas[i]), "id": i} for i in ids["drivable_areas"]}
    doc = {"pedestrian_crossings": crossings, "lane_segments": lanes, "drivable_areas": areas}
    path = log_dir / "map" / f"log_map_archive_{log_id}____{city_code}_city_{map_number}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(doc))
    return path


def write_ground_height(log_dir: Path, log_id: str, city_code: str, terrain: Terrain, route_xy: np.ndarray,
                        margin: float) -> None:
    """``map/<log>___img_Sim2_city.json`` and ``map/<log>_ground_height_surface____<CITY>.npy`` around the route."""
    lo = np.floor((route_xy.min(axis=0) - margin) / GROUND_RES_M) * GROUND_RES_M
    hi = route_xy.max(axis=0) + margin
    cols, rows = (np.ceil((hi - lo) / GROUND_RES_M)).astype(int)
    xs = lo[0] + (np.arange(cols) + 0.5) * GROUND_RES_M
    ys = lo[1] + (np.arange(rows) + 0.5) * GROUND_RES_M
    grid = terrain.height(xs[None, :], ys[:, None]).astype(np.float16)
    mdir = log_dir / "map"
    mdir.mkdir(parents=True, exist_ok=True)
    sim2 = {"R": [1.0, 0.0, 0.0, 1.0], "t": [-float(lo[0]), -float(lo[1])], "s": 1.0 / GROUND_RES_M}
    (mdir / f"{log_id}___img_Sim2_city.json").write_text(json.dumps(sim2))
    np.save(mdir / f"{log_id}_ground_height_surface____{city_code}.npy", grid)


def write_lidar(log_dir: Path, timestamp_ns: int, sweep: LidarSweep) -> None:
    """``sensors/lidar/<timestamp_ns>.feather`` (ego frame)."""
    df = pd.DataFrame({
        "x": sweep.xyz[:, 0].astype(np.float16), "y": sweep.xyz[:, 1].astype(np.float16),
        "z": sweep.xyz[:, 2].astype(np.float16), "intensity": sweep.intensity, "laser_number": sweep.laser_number,
        "offset_ns": sweep.offset_ns,
    })
    _write_feather(df, log_dir / "sensors" / "lidar" / f"{timestamp_ns}.feather")


def write_image(log_dir: Path, camera: str, timestamp_ns: int, rgb: np.ndarray, quality: int) -> None:
    """``sensors/cameras/<camera>/<timestamp_ns>.jpg`` from an RGB uint8 (H, W, 3) image."""
    ok, buf = cv2.imencode(".jpg", np.ascontiguousarray(rgb[..., ::-1]), [cv2.IMWRITE_JPEG_QUALITY, quality])
    if not ok:
        raise RuntimeError(f"JPEG encoding failed for {camera} at {timestamp_ns}")
    path = log_dir / "sensors" / "cameras" / camera / f"{timestamp_ns}.jpg"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(buf.tobytes())
