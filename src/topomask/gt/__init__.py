"""OpenLane-V2 ground truth from Argoverse 2 HD maps, lane dividers, and geographic splits.

Entry points:
    build_dataset       AV2 logs (or a synthetic world) -> OpenLane-V2 collections for a range and split
                        (also ``python -m topomask.gt``).
    LogAnnotator        per-keyframe annotation of one log (ego frame) from its cached map geometry.
    formats             info JSON / data_dict / collected-pickle writers and readers, official-release reader.
    splits, zones       original / near / farA-C splits, released split JSONs, the overlap statistic.
"""

from topomask.gt.annotate import EVAL_POINT_INTERVAL, POINTS_PER_LINE, LogAnnotator
from topomask.gt.build import DatasetResult, GroundTruthBuildError, build_dataset, make_split, resolve_logs_root
from topomask.gt.formats import (
    OpenLaneFormatError,
    collect,
    read_collection,
    read_data_dict,
    read_info_json,
    read_openlane_release,
    validate_collection,
    write_collection,
    write_data_dict,
    write_info_json,
)
from topomask.gt.ranges import RANGES, RangeBox, get_range
from topomask.gt.splits import (
    SPLIT_NAMES,
    LogSummary,
    Split,
    overlap_statistic,
    read_lilja_lists,
    split_far,
    split_from_data_dict,
    split_from_log_lists,
    split_near,
    split_original,
)
from topomask.gt.zones import ZoneSet, read_zone_file

__all__ = [
    "EVAL_POINT_INTERVAL",
    "POINTS_PER_LINE",
    "RANGES",
    "SPLIT_NAMES",
    "DatasetResult",
    "GroundTruthBuildError",
    "LogAnnotator",
    "LogSummary",
    "OpenLaneFormatError",
    "RangeBox",
    "Split",
    "ZoneSet",
    "build_dataset",
    "collect",
    "get_range",
    "make_split",
    "overlap_statistic",
    "read_collection",
    "read_data_dict",
    "read_info_json",
    "read_lilja_lists",
    "read_openlane_release",
    "read_zone_file",
    "resolve_logs_root",
    "split_far",
    "split_from_data_dict",
    "split_from_log_lists",
    "split_near",
    "split_original",
    "validate_collection",
    "write_collection",
    "write_data_dict",
    "write_info_json",
]
