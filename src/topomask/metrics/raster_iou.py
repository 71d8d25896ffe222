"""Lane-raster IoU: how much of a frame's lane area a submission covers, on a BEV grid.

Not an OpenLane-V2 metric. DET_l needs a prediction within 1-3 m Fréchet distance of a whole GT lane,
so it stays at 0 while a model only roughly places its lanes; this graded measure shows that earlier
stage. Per frame, every GT centerline and every predicted centerline is drawn with OpenCV
(``cv2.polylines``, 8-connected) as a ``width_m`` wide band on a BEV grid in the ego frame; the frame's
score is ``|GT ∩ pred| / |GT ∪ pred|`` of the two union masks (1 when both are empty), and the result
is the mean over the GT frames. Confidences are ignored: every submitted lane counts.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from topomask.gt.ranges import get_range
from topomask.raster.grid import BevGrid
from topomask.raster.targets import rasterize_masks


def raster_iou_grid(range_name: str = "r50") -> BevGrid:
    """The grid the IoU is drawn on: the GT range box (:func:`topomask.gt.ranges.get_range`; r50: x ±50 m,
    y ±25 m) at 0.5 m cells, independent of any model's BEV grid."""
    box = get_range(range_name)
    return BevGrid(x_min=-box.half_x, x_max=box.half_x, y_min=-box.half_y, y_max=box.half_y, resolution=0.5)


def _union_mask(lanes: list[np.ndarray], grid: BevGrid, width_px: int) -> np.ndarray:
    """Bool ``(H, W)`` union of the lanes ``(K, >=2)`` (ego x, y metres) drawn ``width_px`` wide, with the
    target rasteriser (:func:`topomask.raster.targets.rasterize_masks`)."""
    if not lanes:
        return np.zeros(grid.shape, dtype=bool)
    rc = [grid.world_to_grid(np.asarray(points, dtype=np.float64)[:, :2]) for points in lanes]
    return rasterize_masks(rc, grid, width_px).any(axis=0)


def lane_raster_iou(gt: Mapping[Any, Mapping[str, Any]], pred: Mapping[str, Any], grid: BevGrid | None = None,
                    width_m: float = 2.0) -> float:
    """Mean per-frame IoU of the GT and predicted lane unions (see the module docstring).

    Args:
        gt: OpenLane-V2 GT ``{key: frame}`` (``frame["annotation"]["lane_centerline"][i]["points"]``).
        pred: an OpenLane-V2 submission (``pred["results"][key]["predictions"]["lane_centerline"]``).
        grid: the BEV grid to draw on (ego frame, metres); default :func:`raster_iou_grid` ``("r50")``.
        width_m: band width in metres (rounded to whole pixels, at least 1).

    Raises:
        KeyError: a GT frame has no entry in the submission (named).
    """
    if not gt:
        raise ValueError("lane_raster_iou: no GT frames")
    grid = grid or raster_iou_grid("r50")
    width_px = max(1, round(width_m / grid.resolution))
    results = pred["results"]
    scores = []
    for key, frame in gt.items():
        if key not in results:
            raise KeyError(f"lane_raster_iou: frame {key} has no entry in the submission's results")
        gt_mask = _union_mask([lane["points"] for lane in frame["annotation"]["lane_centerline"]], grid, width_px)
        lanes = [lane["points"] for lane in results[key]["predictions"]["lane_centerline"]]
        pred_mask = _union_mask(lanes, grid, width_px)
        union = np.logical_or(gt_mask, pred_mask).sum()
        scores.append(1.0 if union == 0 else float(np.logical_and(gt_mask, pred_mask).sum() / union))
    return float(np.mean(scores))
