"""Argoverse 2 sensor-log reader (pyarrow / json; no ``av2`` dependency).

Frames: *city* (AV2 map frame, metres), *ego* (x forward, y left, z up, metres), *sensor*.
Transforms are named ``target_SE3_source``.
"""

from topomask.av2.calibration import SensorCalibration, read_calibration
from topomask.av2.errors import Av2FormatError
from topomask.av2.geometry import SE3, quat_to_rotation, rotation_to_quat
from topomask.av2.interpolate import NUM_CENTERLINE_INTERP_PTS, compute_midpoint_line, interp_arc, polyline_lengths
from topomask.av2.lidar import read_lidar_sweep
from topomask.av2.log import RING_CAMERAS, SensorLog, find_logs, is_log_dir
from topomask.av2.map import ArgoverseMap, LaneSegment, find_map_file, parse_map_file, read_map
from topomask.av2.poses import PoseTable, read_poses

__all__ = [
    "NUM_CENTERLINE_INTERP_PTS",
    "RING_CAMERAS",
    "SE3",
    "ArgoverseMap",
    "Av2FormatError",
    "LaneSegment",
    "PoseTable",
    "SensorCalibration",
    "SensorLog",
    "compute_midpoint_line",
    "find_logs",
    "find_map_file",
    "interp_arc",
    "is_log_dir",
    "parse_map_file",
    "polyline_lengths",
    "quat_to_rotation",
    "read_calibration",
    "read_lidar_sweep",
    "read_map",
    "read_poses",
    "rotation_to_quat",
]
