"""Traffic-element parity fixtures: small OpenLane-V2 cases with traffic elements, scored by the official devkit.

    .venv/bin/python benchmarks/make_te_fixtures.py              # build, score, write tests/fixtures/olv2-te/
    .venv/bin/python benchmarks/make_te_fixtures.py --no-score   # only (re)write gt.pkl / pred.pkl / case.json
    .venv/bin/python benchmarks/make_te_fixtures.py --out DIR [--devkit-venv PATH]

Each case is a folder ``<case>/{gt.pkl, pred.pkl, case.json, official_v11.json, official_remap.json,
official_fixed.json}`` in the layout of the devkit's reference cases (``docs/reference/openlane-v2-metrics.md``,
"Reference cases"): the GT as the devkit's ``collect()`` writes it (11 float32 points per centerline,
``traffic_element`` boxes float32 (2, 2) in front-camera pixels, int8 ``topology_lclc`` / ``topology_lcte``), the
submission as its ``check_results`` accepts it, and what the **unmodified** devkit (``openlanev2==2.1.0``,
NumPy 1.23.5, in its side venv, through ``benchmarks/_devkit_runner.py``) returns for it in three topology modes:

* ``official_v11.json``: as shipped (ranking threshold 0.5, penalty 0.5 + eps32);
* ``official_remap.json``: every predicted topology confidence (lclc and lcte) remapped P -> P + 1[P > 0.05];
* ``official_fixed.json``: ranking threshold 0.01, penalty 0.01 + eps32, emulated without touching the devkit by
  the order-preserving map sending (0.01, 1] onto (0.5, 1] and [0, 0.01] onto [0, 0.5]; exact because no
  predicted confidence lies within 1e-6 of 0.01 except 0.01 itself (the emulated penalty is 0.01 + 2.4e-7).

Every JSON has ``frames, DET_l, DET_t, TOP_ll, TOP_lt, OLS`` (the devkit's ``score``), ``DET_l_per_threshold``,
``DET_l_ch`` (the TopoBDA / TopoMaskV3 authors' Chamfer AP, with the devkit's functions) and ``OLS_l``
(= (DET_l + DET_l_ch + sqrt(TOP_ll)) / 3 from those numbers); values are fractions in [0, 1].

Cases (the builder is deterministic: a fixed seed per case, no tied confidences anywhere, so no result
depends on the devkit's unstable sort):

* ``te_mixed``: lanes with successor chains and traffic lights / signs of every attribute family, noisy
  lane and box predictions, wrong-attribute and false-positive boxes, lane-TE topology of varied confidence.
* ``te_edges``: a frame without TE GT but with TE predictions, a frame with TEs but no lanes (GT and
  predictions), a frame with TE GT but no TE predictions, a frame with no predictions at all, predicted
  boxes at IoU exactly 0.25 (distance 0.75: no match, the threshold is strict) and just inside / outside it,
  only wrong-attribute predictions for one element, attributes with GT only, predictions only and neither,
  and topology confidences exactly at 0.5, 0.05 and 0.01.
* ``te_perfect``: the GT submitted as predictions (confidence by order, topology = GT): every score is 1.
* ``te_float16``: frames like ``te_mixed`` with every predicted array (boxes, lanes, topology) in float16.
* ``te_float64``: float64 predicted boxes within ~1e-8 of IoU distance 0.75 from their float32 GT, where the
  devkit's per-scalar dtypes (not a whole-array promotion) decide the match.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import pickle
import subprocess
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from topomask.gt.formats import write_collection
from topomask.metrics import write_submission

REPO = Path(__file__).resolve().parents[1]
OUT_DIR = REPO / "tests" / "fixtures" / "olv2-te"
RUNNER = REPO / "benchmarks" / "_devkit_runner.py"
IMAGE_SIZE = (1550, 2048)
"""Front-camera image (width, height) in pixels: AV2's portrait ring_front_center, as OpenLane-V2 Subset-A."""
LIGHT, SIGN = 1, 2
LIGHT_ATTRIBUTES = (0, 1, 2, 3)
SIGN_ATTRIBUTES = tuple(range(4, 13))
FIXED_THRESHOLD = 0.01
THRESHOLD_GUARD = 1e-6
"""No predicted topology confidence lies this close to 0.5, 0.05 or 0.01 (except exactly on them)."""
META = {"method": "topomask-te-fixtures", "authors": ["topomask"], "e-mail": "none@example.com",
        "institution / company": "none", "country / region": "DE", "team": "topomask", "e2e": True}
MODE_FILES = {"v1.1": "official_v11.json", "remapped": "official_remap.json", "fixed": "official_fixed.json"}

Frame = dict[str, Any]


class Confidences:
    """Distinct confidences in (0.02, 0.98): a pool drawn once per case, handed out without replacement, so no
    two predictions of a case (lanes or traffic elements) tie."""

    def __init__(self, rng: np.random.Generator, size: int = 4000) -> None:
        self._pool = iter(rng.permutation(np.linspace(0.02, 0.98, size)).tolist())

    def take(self) -> float:
        return float(next(self._pool))


def token(case_seed: int, frame: int) -> tuple[str, str, str]:
    """A frame key ``(split, segment_id, timestamp)`` as the devkit's ``collect()`` writes it."""
    return "val", f"{20000 + case_seed:05d}", str(315970000000000000 + 100_000_000 * frame)


def lane_chain(rng: np.random.Generator, n: int) -> tuple[list[np.ndarray], np.ndarray]:
    """``n`` centerlines, (11, 3) float32 each, ego frame (x forward, y left, metres), within +-50 x +-25 m, and
    their int8 (n, n) successor matrix: lanes come in chains whose next lane starts where the previous ends."""
    lanes, lclc = [], np.zeros((n, n), np.int8)
    while len(lanes) < n:
        start = rng.uniform([-45.0, -22.0], [10.0, 22.0])
        heading = rng.uniform(-0.4, 0.4) + (np.pi if rng.random() < 0.2 else 0.0)
        for k in range(int(min(rng.integers(1, 4), n - len(lanes)))):
            length = rng.uniform(8.0, 18.0)
            s = np.linspace(0.0, length, 11)
            theta = heading + rng.uniform(-0.02, 0.02) * s
            xy = start + np.stack([np.cos(theta), np.sin(theta)], 1) * s[:, None]
            z = rng.uniform(-0.3, 0.3) + 0.01 * s
            lanes.append(np.concatenate([xy, z[:, None]], 1).astype(np.float32))
            if k:
                lclc[len(lanes) - 2, len(lanes) - 1] = 1
            start, heading = xy[-1], theta[-1]
    return lanes, lclc


def random_box(rng: np.random.Generator) -> np.ndarray:
    """A (2, 2) float32 box ``[[x1, y1], [x2, y2]]`` inside the front image, 24-160 px wide."""
    w, h = rng.uniform(24.0, 160.0), rng.uniform(24.0, 120.0)
    x, y = rng.uniform(0.0, IMAGE_SIZE[0] - w), rng.uniform(0.0, IMAGE_SIZE[1] * 0.6)
    return np.array([[x, y], [x + w, y + h]], np.float32)


def jitter_box(rng: np.random.Generator, box: np.ndarray, scale: float) -> np.ndarray:
    """``box`` with each corner moved by up to ``scale`` x its size (kept ordered and inside the image)."""
    size = box[1] - box[0]
    moved = box + rng.uniform(-scale, scale, (2, 2)) * size
    lo = np.clip(moved[0], 0.0, np.array(IMAGE_SIZE) - 2.0)
    hi = np.clip(np.maximum(moved[1], lo + 2.0), 0.0, np.array(IMAGE_SIZE, dtype=np.float64))
    return np.array([lo, hi], np.float32)


def traffic_elements(rng: np.random.Generator, n: int, first_id: int) -> list[dict[str, Any]]:
    """``n`` GT traffic elements: lights (attributes 0-3) and signs (4-12), boxes in front-image pixels."""
    out = []
    for k in range(n):
        category = LIGHT if rng.random() < 0.5 else SIGN
        attribute = int(rng.choice(LIGHT_ATTRIBUTES if category == LIGHT else SIGN_ATTRIBUTES))
        out.append({"id": first_id + k, "category": category, "attribute": attribute, "points": random_box(rng)})
    return out


def lane_te_topology(rng: np.random.Generator, n_lanes: int, n_te: int) -> np.ndarray:
    """int8 (n_lanes, n_te): each element controls one to three lanes (rows may be empty)."""
    lcte = np.zeros((n_lanes, n_te), np.int8)
    for t in range(n_te if n_lanes else 0):
        lcte[rng.choice(n_lanes, int(min(n_lanes, rng.integers(1, 4))), replace=False), t] = 1
    return lcte


def guarded(value: float) -> float:
    """``value`` moved out of the 1e-6 neighbourhood of the ranking thresholds 0.5, 0.05 and 0.01."""
    for threshold in (0.5, 0.05, FIXED_THRESHOLD):
        if 0 < abs(value - threshold) < THRESHOLD_GUARD:
            value = threshold + math.copysign(2 * THRESHOLD_GUARD, value - threshold)
    return value


def topology_scores(rng: np.random.Generator, truth: np.ndarray, rows: list[int | None],
                    cols: list[int | None], shape: tuple[int, int], hit: float) -> np.ndarray:
    """Predicted float32 confidences of ``shape``: where prediction (r, c) stands for GT (rows[r], cols[c]) a GT
    edge scores high with probability ``hit`` (else low) and a non-edge low; everything else is background."""
    scores = np.empty(shape, np.float64)
    for r in range(shape[0]):
        for c in range(shape[1]):
            g_r, g_c = rows[r], cols[c]
            edge = g_r is not None and g_c is not None and truth[g_r, g_c] == 1
            if edge and rng.random() < hit:
                value = rng.uniform(0.35, 0.99)
            elif edge:
                value = rng.uniform(0.0, 0.45)
            else:
                value = rng.uniform(0.0, 0.6) if rng.random() < 0.3 else rng.uniform(0.0, 0.08)
            scores[r, c] = guarded(float(value))
    return scores.astype(np.float32)


def predict_lanes(rng: np.random.Generator, lanes: list[np.ndarray], conf: Confidences, recall: float,
                  n_fp: int) -> tuple[list[dict[str, Any]], list[int | None]]:
    """Noisy copies of the GT lanes (kept with probability ``recall``, 0.1-1.8 m of noise so that the 1, 2 and
    3 m thresholds differ) plus ``n_fp`` random lanes; returns the instances and each one's GT index."""
    preds, source = [], []
    for i, lane in enumerate(lanes):
        if rng.random() < recall:
            shift = rng.normal(0.0, rng.uniform(0.1, 1.8), 3) * np.array([1.0, 1.0, 0.3])
            wobble = rng.normal(0.0, 0.15, lane.shape)
            preds.append((lane + shift + wobble).astype(np.float32))
            source.append(i)
    for _ in range(n_fp):
        fake, _ = lane_chain(rng, 1)
        preds.append(fake[0])
        source.append(None)
    order = rng.permutation(len(preds))
    instances = [{"id": k, "points": preds[j], "confidence": conf.take()} for k, j in enumerate(order)]
    return instances, [source[j] for j in order]


def predict_elements(rng: np.random.Generator, elements: list[dict[str, Any]], conf: Confidences, first_id: int,
                     recall: float, wrong_attribute: float, n_fp: int) -> tuple[list[dict[str, Any]], list[int | None]]:
    """Jittered copies of the GT boxes (IoU from ~0.3 to ~0.95), a wrong attribute of the same family with
    probability ``wrong_attribute``, plus ``n_fp`` random boxes; returns the instances and each one's GT index."""
    preds, source = [], []
    for i, element in enumerate(elements):
        if rng.random() >= recall:
            continue
        attribute = element["attribute"]
        if rng.random() < wrong_attribute:
            family = LIGHT_ATTRIBUTES if element["category"] == LIGHT else SIGN_ATTRIBUTES
            attribute = int(rng.choice([a for a in family if a != attribute]))
        preds.append({"category": element["category"], "attribute": attribute,
                      "points": jitter_box(rng, element["points"], rng.uniform(0.02, 0.3))})
        source.append(i)
    for _ in range(n_fp):
        category = LIGHT if rng.random() < 0.5 else SIGN
        attribute = int(rng.choice(LIGHT_ATTRIBUTES if category == LIGHT else SIGN_ATTRIBUTES))
        preds.append({"category": category, "attribute": attribute, "points": random_box(rng)})
        source.append(None)
    order = rng.permutation(len(preds))
    instances = [{"id": first_id + k, **preds[j], "confidence": conf.take()} for k, j in enumerate(order)]
    return instances, [source[j] for j in order]


def gt_annotation(lanes: list[np.ndarray], lclc: np.ndarray, elements: list[dict[str, Any]],
                  lcte: np.ndarray) -> Frame:
    """A GT frame ``{'annotation': ...}`` in the devkit's collected format."""
    return {"annotation": {
        "lane_centerline": [{"id": 100 + i, "points": p, "is_intersection_or_connector": False}
                            for i, p in enumerate(lanes)],
        "traffic_element": elements,
        "topology_lclc": lclc.astype(np.int8),
        "topology_lcte": lcte.astype(np.int8).reshape(len(lanes), len(elements)),
    }}


def predicted_frame(rng: np.random.Generator, gt: Frame, conf: Confidences, *, lane_recall: float = 0.85,
                    lane_fp: int = 2, te_recall: float = 0.85, wrong_attribute: float = 0.15, te_fp: int = 1,
                    hit: float = 0.8) -> Frame:
    """Predictions ``{'predictions': ...}`` for one GT frame."""
    ann = gt["annotation"]
    lanes = [x["points"] for x in ann["lane_centerline"]]
    lane_preds, lane_src = predict_lanes(rng, lanes, conf, lane_recall, lane_fp)
    te_preds, te_src = predict_elements(rng, ann["traffic_element"], conf, 1000, te_recall, wrong_attribute, te_fp)
    n_l, n_t = len(lane_preds), len(te_preds)
    return {"predictions": {
        "lane_centerline": lane_preds,
        "traffic_element": te_preds,
        "topology_lclc": topology_scores(rng, ann["topology_lclc"], lane_src, lane_src, (n_l, n_l), hit),
        "topology_lcte": topology_scores(rng, ann["topology_lcte"], lane_src, te_src, (n_l, n_t), hit),
    }}


def random_gt(rng: np.random.Generator, n_lanes: int, n_te: int) -> Frame:
    lanes, lclc = lane_chain(rng, n_lanes) if n_lanes else ([], np.zeros((0, 0), np.int8))
    elements = traffic_elements(rng, n_te, 500)
    return gt_annotation(lanes, lclc, elements, lane_te_topology(rng, n_lanes, n_te))


def case_te_mixed(rng: np.random.Generator) -> tuple[dict, dict, dict]:
    """10 frames, 4-9 lanes and 1-5 traffic elements each, ordinary noisy predictions."""
    conf = Confidences(rng)
    gt, results = {}, {}
    for f in range(10):
        key = token(1, f)
        gt[key] = random_gt(rng, int(rng.integers(4, 10)), int(rng.integers(1, 6)))
        results[key] = predicted_frame(rng, gt[key], conf)
    return gt, results, {"normal": 10}


def _box(x1: float, y1: float, x2: float, y2: float) -> np.ndarray:
    return np.array([[x1, y1], [x2, y2]], np.float32)


def _with_elements(frame: Frame, elements: list[dict[str, Any]], lcte: np.ndarray) -> Frame:
    ann = frame["annotation"]
    lanes = [x["points"] for x in ann["lane_centerline"]]
    return gt_annotation(lanes, ann["topology_lclc"], elements, lcte)


def case_te_edges(rng: np.random.Generator) -> tuple[dict, dict, dict]:
    """8 frames, one per edge kind (see the module docstring)."""
    conf = Confidences(rng)
    gt, results, kinds = {}, {}, {}

    def add(kind: str, frame_gt: Frame, frame_pred: Frame) -> None:
        key = token(2, len(gt))
        gt[key], results[key] = frame_gt, frame_pred
        kinds[kind] = kinds.get(kind, 0) + 1

    # No TE GT, but TE predictions (all false positives; TOP_lt skips the frame).
    frame = random_gt(rng, 5, 0)
    pred = predicted_frame(rng, frame, conf)
    fakes, _ = predict_elements(rng, [], conf, 1000, 1.0, 0.0, 3)
    lanes_p = len(pred["predictions"]["lane_centerline"])
    pred["predictions"]["traffic_element"] = fakes
    pred["predictions"]["topology_lcte"] = rng.uniform(0.0, 0.9, (lanes_p, len(fakes))).astype(np.float32)
    add("no_te_gt_with_te_predictions", frame, pred)

    # Traffic elements but no lanes, in the GT and in the predictions (DET_t only; TOP_ll / TOP_lt skip it).
    frame = random_gt(rng, 0, 3)
    pred = predicted_frame(rng, frame, conf, lane_fp=0, te_recall=1.0, wrong_attribute=0.0)
    add("te_without_lanes", frame, pred)

    # Traffic elements but no lanes in the GT; predicted lanes are all false positives.
    frame = random_gt(rng, 0, 2)
    add("te_without_gt_lanes", frame, predicted_frame(rng, frame, conf, lane_fp=3))

    # TE GT but no TE predictions (their GT rows / columns score 0 in TOP_lt).
    frame = random_gt(rng, 6, 3)
    pred = predicted_frame(rng, frame, conf, te_recall=0.0, te_fp=0)
    add("te_gt_without_te_predictions", frame, pred)

    # No predictions at all.
    frame = random_gt(rng, 4, 2)
    empty = {"predictions": {"lane_centerline": [], "traffic_element": [],
                             "topology_lclc": np.zeros((0, 0), np.float32),
                             "topology_lcte": np.zeros((0, 0), np.float32)}}
    add("no_predictions", frame, empty)

    # Boxes at the IoU threshold: a 100 x 100 px GT and a same-size prediction shifted by s px along x has
    # IoU (100 - s) / (100 + s): exactly 0.25 at s = 60 (distance 0.75: not < 0.75, so no match), a match at
    # s = 59.9 and none at s = 60.1. Every attribute of the frame has one GT box and one shifted prediction.
    base = random_gt(rng, 5, 0)
    shifts = {4: 60.0, 5: 59.9, 6: 60.1, 1: 0.0}
    elements, boxes = [], []
    for k, (attribute, s) in enumerate(shifts.items()):
        x, y = 120.0 + 300.0 * k, 400.0
        elements.append({"id": 500 + k, "category": LIGHT if attribute < 4 else SIGN, "attribute": attribute,
                         "points": _box(x, y, x + 100.0, y + 100.0)})
        boxes.append(_box(x + s, y, x + s + 100.0, y + 100.0))
    frame = _with_elements(base, elements, lane_te_topology(rng, 5, len(elements)))
    pred = predicted_frame(rng, frame, conf, te_recall=0.0, te_fp=0)
    pred["predictions"]["traffic_element"] = [
        {"id": 1000 + k, "category": e["category"], "attribute": e["attribute"], "points": b,
         "confidence": conf.take()} for k, (e, b) in enumerate(zip(elements, boxes))]
    lanes_p = len(pred["predictions"]["lane_centerline"])
    pred["predictions"]["topology_lcte"] = np.array(
        [[guarded(v) for v in row] for row in rng.uniform(0.0, 1.0, (lanes_p, len(boxes)))], np.float32)
    add("iou_threshold_edge", frame, pred)

    # One element predicted only with wrong attributes (a miss in its class, FPs in two others); attribute 0
    # (unknown) has GT only, 9 (u_turn) predictions only; topology confidences exactly on 0.5, 0.05 and 0.01.
    base = random_gt(rng, 6, 0)
    elements = [{"id": 500, "category": SIGN, "attribute": 7, "points": _box(300.0, 300.0, 380.0, 380.0)},
                {"id": 501, "category": LIGHT, "attribute": 0, "points": _box(700.0, 200.0, 740.0, 290.0)},
                {"id": 502, "category": LIGHT, "attribute": 2, "points": _box(900.0, 220.0, 940.0, 310.0)}]
    frame = _with_elements(base, elements, lane_te_topology(rng, 6, 3))
    pred = predicted_frame(rng, frame, conf, te_recall=0.0, te_fp=0)
    pred["predictions"]["traffic_element"] = [
        {"id": 1000, "category": SIGN, "attribute": 8, "points": _box(302.0, 301.0, 381.0, 379.0),
         "confidence": conf.take()},
        {"id": 1001, "category": SIGN, "attribute": 10, "points": _box(299.0, 303.0, 378.0, 382.0),
         "confidence": conf.take()},
        {"id": 1002, "category": LIGHT, "attribute": 2, "points": _box(901.0, 221.0, 941.0, 309.0),
         "confidence": conf.take()},
        {"id": 1003, "category": SIGN, "attribute": 9, "points": random_box(rng), "confidence": conf.take()},
    ]
    lanes_p = len(pred["predictions"]["lane_centerline"])
    lcte = np.array([[guarded(v) for v in row] for row in rng.uniform(0.0, 1.0, (lanes_p, 4))], np.float32)
    on_threshold = np.array([0.5, 0.05, FIXED_THRESHOLD], np.float32)
    lcte.flat[: min(lcte.size, 3)] = on_threshold[: min(lcte.size, 3)]
    lclc = pred["predictions"]["topology_lclc"]
    lclc.flat[: min(lclc.size, 3)] = on_threshold[: min(lclc.size, 3)]
    pred["predictions"]["topology_lcte"] = lcte
    add("wrong_attribute_and_threshold_scores", frame, pred)

    # A normal frame, so every metric has matches to rank.
    frame = random_gt(rng, 7, 4)
    add("normal", frame, predicted_frame(rng, frame, conf))
    return gt, results, kinds


def case_te_perfect(rng: np.random.Generator) -> tuple[dict, dict, dict]:
    """4 frames whose predictions are the GT itself (confidence by list order, topology = GT as float32)."""
    gt, results = {}, {}
    for f in range(4):
        key = token(3, f)
        gt[key] = random_gt(rng, int(rng.integers(3, 8)), int(rng.integers(1, 5)))
        ann = gt[key]["annotation"]
        n_l, n_t = len(ann["lane_centerline"]), len(ann["traffic_element"])
        lanes = [{"id": x["id"], "points": x["points"].copy(), "confidence": 0.9 - 0.01 * i - 0.1 * f}
                 for i, x in enumerate(ann["lane_centerline"])]
        elements = [{"id": x["id"], "category": x["category"], "attribute": x["attribute"],
                     "points": x["points"].copy(), "confidence": 0.95 - 0.01 * i - 0.1 * f}
                    for i, x in enumerate(ann["traffic_element"])]
        results[key] = {"predictions": {
            "lane_centerline": lanes, "traffic_element": elements,
            "topology_lclc": ann["topology_lclc"].astype(np.float32).reshape(n_l, n_l),
            "topology_lcte": ann["topology_lcte"].astype(np.float32).reshape(n_l, n_t)}}
    return gt, results, {"gt_as_predictions": 4}


def case_te_float16(rng: np.random.Generator) -> tuple[dict, dict, dict]:
    """``te_mixed``'s kind of frames (6 of them) with every predicted array cast to float16, as the devkit's
    submission guide suggests to keep files small: float16 boxes and lanes (the IoU and lane distances then mix
    float16 predictions with float32 GT) and float16 topology (ties within a row are possible; rows of at most
    16 entries sort stably in NumPy 1.23, and so do ours)."""
    conf = Confidences(rng)
    gt, results = {}, {}
    for f in range(6):
        key = token(4, f)
        gt[key] = random_gt(rng, int(rng.integers(4, 10)), int(rng.integers(1, 6)))
        pred = predicted_frame(rng, gt[key], conf)["predictions"]
        for item in pred["lane_centerline"] + pred["traffic_element"]:
            item["points"] = item["points"].astype(np.float16)
        pred["topology_lclc"] = pred["topology_lclc"].astype(np.float16)
        pred["topology_lcte"] = pred["topology_lcte"].astype(np.float16)
        results[key] = {"predictions": pred}
    return gt, results, {"float16_predictions": 6}


def _float64_edge_pairs(rng: np.random.Generator, n: int, flips: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """``n`` (float32 GT box, float64 predicted box) pairs within ~1e-8 of IoU distance 0.75, ``flips`` of them
    on the other side of it when the GT's height is taken in float64 instead of the devkit's float32.

    The prediction is the GT box shifted right by s and stretched vertically around it, so the devkit's
    intersection takes its height from the two GT corners (a float32 difference, rounded) and its width
    from a GT and a predicted corner (float64); s solves IoU = 0.25 for the float64 height.
    """
    pairs: list[tuple[np.ndarray, np.ndarray]] = []
    wanted = {True: flips, False: n - flips}
    while sum(wanted.values()):
        k = len(pairs)
        x, y1 = 60.0 + 500.0 * k, rng.uniform(20.0, 120.0)
        w, h = rng.uniform(40.0, 200.0), rng.uniform(300.0, 1200.0)
        g = np.array([[x, y1], [x + w, y1 + h]], np.float32)
        g64 = g.astype(np.float64)
        w64, h64, h32 = g64[1, 0] - g64[0, 0], g64[1, 1] - g64[0, 1], float(g[1, 1] - g[0, 1])
        grow = g64[0, 1] * rng.uniform(0.1, 0.9)
        shift = w64 * (1.0 - 0.2 * (h64 + 2 * grow + h64) / h64)
        pred = np.array([[g64[0, 0] + shift, g64[0, 1] - grow], [g64[1, 0] + shift, g64[1, 1] + grow]])
        area = (pred[1, 0] - pred[0, 0]) * (pred[1, 1] - pred[0, 1]) + float(np.float32(w64) * np.float32(h32))

        def distance(height: float, pred: np.ndarray = pred, area: float = area, g64: np.ndarray = g64) -> float:
            inter = (g64[1, 0] - pred[0, 0]) * height
            return 1.0 - inter / (area - inter)

        flip = (distance(h32) < 0.75) != (distance(h64) < 0.75)
        if wanted[flip]:
            wanted[flip] -= 1
            pairs.append((g, pred))
    return pairs


def case_te_float64(rng: np.random.Generator) -> tuple[dict, dict, dict]:
    """4 frames of 5 lanes and 3 traffic elements, each predicted once with its attribute by a float64 box at the
    IoU threshold (float32 GT): two of three per frame are matched or not depending on the dtype in which the
    GT's corner difference is taken (see :func:`_float64_edge_pairs`)."""
    conf = Confidences(rng)
    gt, results = {}, {}
    for f in range(4):
        key = token(5, f)
        base = random_gt(rng, 5, 0)
        pairs = _float64_edge_pairs(rng, 3, 2)
        elements = [{"id": 500 + k, "category": SIGN, "attribute": 4 + (3 * f + k) % 9, "points": g}
                    for k, (g, _) in enumerate(pairs)]
        gt[key] = _with_elements(base, elements, lane_te_topology(rng, 5, len(elements)))
        pred = predicted_frame(rng, gt[key], conf, te_recall=0.0, te_fp=0)
        pred["predictions"]["traffic_element"] = [
            {"id": 1000 + k, "category": SIGN, "attribute": e["attribute"], "points": box, "confidence": conf.take()}
            for k, (e, (_, box)) in enumerate(zip(elements, pairs))]
        lanes_p = len(pred["predictions"]["lane_centerline"])
        pred["predictions"]["topology_lcte"] = np.array(
            [[guarded(v) for v in row] for row in rng.uniform(0.0, 1.0, (lanes_p, len(pairs)))], np.float32)
        results[key] = pred
    return gt, results, {"float64_boxes_at_iou_threshold": 4}


CASES: dict[str, tuple[int, Callable[[np.random.Generator], tuple[dict, dict, dict]]]] = {
    "te_mixed": (101, case_te_mixed),
    "te_edges": (102, case_te_edges),
    "te_perfect": (103, case_te_perfect),
    "te_float16": (104, case_te_float16),
    "te_float64": (105, case_te_float64),
}


def build_case(name: str) -> tuple[dict, dict, dict]:
    """Case ``name`` as ``(gt, submission, description)``: the GT collection ``{token: {'annotation'}}``, the
    submission ``{method, ..., results}`` and what ``case.json`` records (frames, kinds, counts)."""
    seed, builder = CASES[name]
    gt, results, kinds = builder(np.random.default_rng(seed))
    anns = [g["annotation"] for g in gt.values()]
    preds = [r["predictions"] for r in results.values()]
    te_attributes = sorted({e["attribute"] for a in anns for e in a["traffic_element"]})
    pred_attributes = sorted({e["attribute"] for p in preds for e in p["traffic_element"]})
    description = {
        "frames": len(gt), "seed": seed, "kinds": kinds,
        "gt_lanes": sum(len(a["lane_centerline"]) for a in anns),
        "gt_lclc_edges": int(sum(a["topology_lclc"].sum() for a in anns)),
        "gt_traffic_elements": sum(len(a["traffic_element"]) for a in anns),
        "gt_lcte_edges": int(sum(a["topology_lcte"].sum() for a in anns)),
        "gt_te_attributes": te_attributes,
        "pred_lanes": sum(len(p["lane_centerline"]) for p in preds),
        "pred_traffic_elements": sum(len(p["traffic_element"]) for p in preds),
        "pred_te_attributes": pred_attributes,
    }
    return gt, {**META, "results": results}, description


def write_case(name: str, folder: Path) -> tuple[Path, Path]:
    """Write ``gt.pkl`` (portable: loads under the devkit's NumPy 1.23), ``pred.pkl`` (checked by our
    ``check_submission``) and ``case.json`` of case ``name`` into ``folder``; returns the two pickle paths."""
    gt, submission, description = build_case(name)
    folder.mkdir(parents=True, exist_ok=True)
    gt_path = write_collection(folder / "gt.pkl", gt)
    pred_path = write_submission(folder / "pred.pkl", submission, gt_keys=gt.keys())
    (folder / "case.json").write_text(json.dumps(description, indent=1) + "\n")
    return gt_path, pred_path


def topology_variant(submission: dict, mode: str) -> dict:
    """The submission with every predicted topology confidence (lclc and lcte) mapped as ``mode`` needs to be
    scored by the unmodified V1.1 devkit (see the module docstring); float64 matrices."""
    def remap(p: np.ndarray) -> np.ndarray:
        p = p.astype(np.float64)
        if mode == "remapped":
            return p + (p > 0.05)
        t = FIXED_THRESHOLD
        return np.where(p > t, 0.5 + 0.5 * (p - t) / (1.0 - t), 0.5 * p / t)

    results = {key: {"predictions": {**frame["predictions"],
                                     "topology_lclc": remap(frame["predictions"]["topology_lclc"]),
                                     "topology_lcte": remap(frame["predictions"]["topology_lcte"])}}
               for key, frame in submission["results"].items()}
    return {**submission, "results": results}


def devkit_score(python: Path, gt_path: Path, pred_path: Path) -> dict[str, Any]:
    """The unmodified devkit's scores (``_devkit_runner.py score --per-threshold``) in its side venv."""
    command = [str(python), str(RUNNER), "score", str(gt_path), str(pred_path), "--per-threshold"]
    done = subprocess.run(command, capture_output=True, text=True)
    if done.returncode:
        raise RuntimeError(f"the devkit failed (exit {done.returncode}): {' '.join(command)}\n{done.stderr[-3000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def official_json(scores: dict[str, Any], variant: str) -> dict[str, Any]:
    """A reference JSON in the reference cases' layout (no F-score: the runner stubs it)."""
    keys = ("frames", "DET_l", "TOP_ll", "DET_t", "TOP_lt", "OLS", "DET_l_ch")
    out = {k: scores[k] for k in keys}
    out["OLS_l"] = (scores["DET_l"] + scores["DET_l_ch"] + math.sqrt(scores["TOP_ll"])) / 3
    out["DET_l_per_threshold"] = scores["DET_l_per_threshold"]
    out["variant"] = variant
    out["devkit_numpy"] = scores["numpy"]
    return out


def score_case(python: Path, folder: Path, gt_path: Path) -> None:
    """Score ``folder``'s case in the three topology modes and write its ``official_*.json``."""
    with open(folder / "pred.pkl", "rb") as fh:
        submission = pickle.load(fh)
    with tempfile.TemporaryDirectory() as tmp:
        for mode, file_name in MODE_FILES.items():
            pred_path = folder / "pred.pkl"
            if mode != "v1.1":
                # Remapped confidences exceed 1, which our checker rightly refuses; the devkit does not check.
                pred_path = write_collection(Path(tmp) / f"pred_{mode}.pkl", topology_variant(submission, mode))
            scores = devkit_score(python, gt_path, pred_path)
            variant = {"v1.1": "official_v1.1", "remapped": "official_v1.1_remapped",
                       "fixed": "official_v1.1_fixed_0.01"}[mode]
            (folder / file_name).write_text(json.dumps(official_json(scores, variant), indent=1) + "\n")
            print(f"[make_te_fixtures] {folder.name} {mode}: " + ", ".join(
                f"{k} {scores[k]:.6f}" for k in ("DET_l", "DET_t", "TOP_ll", "TOP_lt", "OLS")))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, default=OUT_DIR, help=f"fixture folder (default {OUT_DIR})")
    parser.add_argument("--devkit-venv", type=Path,
                        default=Path(os.environ.get("TOPOMASK_DEVKIT_VENV", REPO / ".cache" / "devkit-venv")),
                        help="the devkit's side venv (build it: benchmarks/evaluate_speed.py --setup-devkit)")
    parser.add_argument("--no-score", action="store_true", help="write the cases only, without the devkit")
    parser.add_argument("--cases", nargs="*", default=list(CASES), choices=list(CASES))
    args = parser.parse_args(argv)
    python = args.devkit_venv / "bin" / "python"
    if not args.no_score and not python.is_file():
        print(f"[make_te_fixtures] no devkit venv at {args.devkit_venv}; build it with "
              ".venv/bin/python benchmarks/evaluate_speed.py --setup-devkit", file=sys.stderr)
        return 2
    for name in args.cases:
        folder = args.out / name
        gt_path, _ = write_case(name, folder)
        if not args.no_score:
            score_case(python, folder, gt_path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
