"""Raw network outputs -> OpenLane-V2 submissions, for the three output types of the paper.

* ``mask``: the mask path, decoded by :func:`topomask.raster.decode_with_options` from the mask
  probabilities, quad-direction labels and (when used) offsets and heights;
* ``bezier``: the Bezier path, ``N`` points of the denormalised control points
  (:func:`topomask.raster.bezier_sample`);
* ``fusion``: the element-wise mean of the two (:func:`topomask.raster.fuse`).

Each query above ``min_score`` becomes one lane with its class confidence; a mask-path query whose
mask is empty at ``tau`` is dropped (fusion keeps its Bezier path, as ``fuse`` does). The lane-lane
scores are the topology head's sigmoid probabilities between the kept queries.

Traffic elements come from the TE branch when the raw outputs carry them (``te_boxes``, ``te.enabled``): every
kept TE query (``te_top_k``) becomes one element with its confidence (max attribute probability), ``attribute``
its argmax, ``category`` from the attribute (1 traffic light for 0..3, 2 road sign), ``points`` in the original
front image's pixels (:func:`topomask.model.te.boxes_to_pixels`); ``topology_lcte`` holds the lane-TE head's
probabilities, rows the kept lanes, columns the elements. Without them (lane-only) ``traffic_element`` is empty
and ``topology_lcte`` is ``(lanes, 0)``.
"""

from __future__ import annotations

from collections.abc import Hashable, Mapping
from typing import Any

import numpy as np

from topomask.model.te import boxes_to_pixels
from topomask.model.te.targets import category_of
from topomask.raster import BevGrid, DecodeOptions, bezier_sample, decode_with_options, denormalize_bezier, fuse

OUTPUT_TYPES = ("bezier", "mask", "fusion")
NO_OBJECT = 4
#: the meta keys the OpenLane-V2 devkit's ``check_results`` asks of a submission (V1.x; the V0.1 set had
#: ``affiliation`` / ``description`` instead)
SUBMISSION_META_KEYS = ("method", "e2e", "team", "authors", "e-mail", "institution / company", "country / region")


def submission_meta(method: str, team: str = "", authors: tuple[str, ...] | list[str] = (), e_mail: str = "",
                    institution: str = "", country: str = "", e2e: bool = True) -> dict[str, Any]:
    """The devkit's submission meta fields (:data:`SUBMISSION_META_KEYS`, with the devkit's key names)."""
    return {"method": method, "e2e": bool(e2e), "team": team, "authors": list(authors), "e-mail": e_mail,
            "institution / company": institution, "country / region": country}


def decode_options(decode: Mapping[str, Any]) -> tuple[DecodeOptions, bool, bool]:
    """``conf/decode`` keys (``tau, proposals, postprocess, num_points, fit_axis, z_fallback, use_offset,
    use_height``; missing keys take the paper's defaults) -> ``(DecodeOptions, use_offset, use_height)``."""
    options = DecodeOptions(variant=str(decode.get("postprocess", "p4_arc")), tau=float(decode.get("tau", 0.95)),
                            proposal=str(decode.get("proposals", "multiple")),
                            n_points=int(decode.get("num_points", 11)), fit_axis=str(decode.get("fit_axis", "label")),
                            z_fallback=float(decode.get("z_fallback", 0.0)))
    return options, bool(decode.get("use_offset", True)), bool(decode.get("use_height", True))


def frame_predictions(raw: Mapping[str, np.ndarray], grid: BevGrid, output_type: str, options: DecodeOptions,
                      use_offset: bool = True, use_height: bool = True, min_score: float = 0.0) -> dict[str, Any]:
    """The ``predictions`` dict of one frame from its raw outputs (:func:`topomask.lit.module.raw_frame_outputs`).

    Raises:
        ValueError: unknown output type, or a Bezier output type without Bezier outputs.
    """
    if output_type not in OUTPUT_TYPES:
        raise ValueError(f"output type must be one of {OUTPUT_TYPES}, got {output_type!r}")
    if output_type != "mask" and "beziers" not in raw:
        raise ValueError(f"output type {output_type!r} needs the Bezier head's outputs (heads.bezier=true)")
    scores = np.asarray(raw["scores"], dtype=np.float64)
    keep = scores >= min_score
    labels = np.where(keep, np.asarray(raw["labels"], dtype=np.int64), NO_OBJECT)
    if output_type in ("mask", "fusion"):
        offsets = np.asarray(raw["offsets"], dtype=np.float32) if use_offset and "offsets" in raw else None
        heights = np.asarray(raw["heights"], dtype=np.float32) if use_height and "heights" in raw else None
        mask_points, mask_valid = decode_with_options(np.asarray(raw["masks"], dtype=np.float32), labels, offsets,
                                                      heights, grid, options)
    if output_type in ("bezier", "fusion"):
        ctrl = denormalize_bezier(np.asarray(raw["beziers"], dtype=np.float64), grid)
        bezier_points = np.asarray(bezier_sample(ctrl, options.n_points), dtype=np.float32)
    if output_type == "mask":
        points, selected = mask_points, keep & mask_valid
    elif output_type == "bezier":
        points, selected = bezier_points, keep
    else:
        points, selected = fuse(mask_points, bezier_points, mask_valid), keep
    index = np.flatnonzero(selected)
    topology = np.asarray(raw["topology"], dtype=np.float64)[np.ix_(index, index)]
    elements: list[dict[str, Any]] = []
    lcte = np.zeros((len(index), 0), dtype=np.float64)
    if "te_boxes" in raw:
        elements = traffic_elements(raw, first_id=len(scores))
        lcte = np.clip(np.asarray(raw["lcte"], dtype=np.float64)[index], 0.0, 1.0)
    return {
        "lane_centerline": [{"id": int(i), "points": points[i].astype(np.float32), "confidence": float(scores[i])}
                            for i in index],
        "traffic_element": elements,
        "topology_lclc": np.clip(topology, 0.0, 1.0),
        "topology_lcte": lcte,
    }


def traffic_elements(raw: Mapping[str, np.ndarray], first_id: int) -> list[dict[str, Any]]:
    """The OpenLane-V2 ``traffic_element`` list of one frame's raw TE outputs, in their order, with ids
    ``first_id, first_id + 1, ...`` (after the lane queries' ids: a frame's ids are unique across both)."""
    width, height = (int(v) for v in np.asarray(raw["te_image_size"]).reshape(2))
    boxes = boxes_to_pixels(np.asarray(raw["te_boxes"], dtype=np.float64), width, height)
    scores = np.asarray(raw["te_scores"], dtype=np.float64)
    labels = np.asarray(raw["te_labels"], dtype=np.int64)
    return [{"id": first_id + k, "category": category_of(int(labels[k])), "attribute": int(labels[k]),
             "points": boxes[k].astype(np.float32), "confidence": float(scores[k])} for k in range(len(scores))]


def submission(raw: Mapping[Hashable, Mapping[str, np.ndarray]], grid: BevGrid, output_type: str,
               options: DecodeOptions, use_offset: bool = True, use_height: bool = True,
               min_score: float = 0.0) -> dict[str, Any]:
    """An OpenLane-V2 submission dict (``{method, e2e, ..., results: {key: {predictions}}}``) for all frames."""
    results = {key: {"predictions": frame_predictions(frame, grid, output_type, options, use_offset, use_height,
                                                      min_score)}
               for key, frame in raw.items()}
    return {**submission_meta(f"TopoMaskV3 ({output_type})"), "results": results}
