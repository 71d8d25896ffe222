"""Choosing the 2 Hz keyframes of a log, and matching logs to OpenLane-V2 segments.

OpenLane-V2 frame names are the ``ring_front_center`` camera timestamps of the AV2 log (nanoseconds),
two per second. For a real log listed in a ``data_dict`` (the OpenLane-V2 split file or a re-split of
it), the keyframes are that segment's frames: a segment belongs to a log when every one of its frame
timestamps is one of the log's pose timestamps (other segments recorded at the same time share only a
few stray timestamps). Logs in no ``data_dict`` get keyframes every 0.5 s from their front-camera,
LiDAR or pose timestamps (the first that exists), and their segment id is the log id.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from topomask.av2 import SensorLog

KEYFRAME_PERIOD_NS = 500_000_000
KEYFRAME_TOLERANCE_NS = 25_000_000
"""A timestamp this much early still counts as the next 0.5 s keyframe (half a 20 Hz camera period)."""

DataDict = Mapping[str, Mapping[str, list[int]]]
"""``{part: {segment_id: [timestamp_ns, ...]}}`` (parsed ``data_dict`` JSON, see ``formats.read_data_dict``)."""


@dataclass(frozen=True)
class Segment:
    """The keyframes of one OpenLane-V2 segment.

    Attributes:
        segment_id: OpenLane-V2 segment id (``"10073"``) or, for logs in no data_dict, the log id.
        timestamps_ns: the keyframe timestamps, sorted.
        part: the data_dict section it came from (``train``/``val``/``test``), ``None`` for 2 Hz keyframes.
    """

    segment_id: str
    timestamps_ns: tuple[int, ...]
    part: str | None = None


def every_period(timestamps_ns: np.ndarray, period_ns: int, tolerance_ns: int) -> np.ndarray:
    """Greedy subsequence of sorted timestamps: the first, then each first one >= previous + period - tolerance."""
    chosen: list[int] = []
    for t in np.asarray(timestamps_ns, dtype=np.int64):
        if not chosen or t >= chosen[-1] + period_ns - tolerance_ns:
            chosen.append(int(t))
    return np.array(chosen, dtype=np.int64)


def every_half_second(timestamps_ns: np.ndarray) -> np.ndarray:
    """The 2 Hz keyframe subsequence: the first timestamp, then each first one >= previous + 0.5 s - 25 ms."""
    return every_period(timestamps_ns, KEYFRAME_PERIOD_NS, KEYFRAME_TOLERANCE_NS)


def match_segments(pose_timestamps_ns: np.ndarray, data_dict: DataDict) -> list[Segment]:
    """The data_dict segments all of whose frames are pose timestamps of this log, by segment id."""
    stamps = set(np.asarray(pose_timestamps_ns).tolist())
    found = []
    for part, segments in data_dict.items():
        for segment_id, frames in segments.items():
            if frames and frames[0] in stamps and all(t in stamps for t in frames):
                found.append(Segment(segment_id, tuple(sorted(frames)), part))
    return sorted(found, key=lambda s: s.segment_id)


def log_segments(log: SensorLog, data_dict: DataDict | None = None) -> list[Segment]:
    """The segments (keyframes) of ``log``: data_dict matches if any, else one 2 Hz segment named after the log."""
    if data_dict:
        matched = match_segments(log.poses.timestamps_ns, data_dict)
        if matched:
            return matched
    for source in (log.camera_timestamps("ring_front_center"), log.lidar_timestamps(), log.poses.timestamps_ns):
        if len(source) >= 2:
            return [Segment(log.log_id, tuple(every_half_second(source).tolist()))]
    return [Segment(log.log_id, tuple(int(t) for t in log.poses.timestamps_ns))]
