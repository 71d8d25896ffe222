"""Reference predictions scored on the same held-out frames as the learned outputs.

Three baselines, each an OpenLane-V2 submission (the structure of
:func:`topomask.lit.predictions.submission`: ``{method, e2e, ..., results: {key: {predictions}}}``)
for exactly the frames of the evaluation GT:

* **empty**: every frame present with zero lanes (every detection metric is 0).
* **constant**: one lane set, the same for every val frame ("the same lanes relative to the car";
  lanes are in the ego frame). Chosen on the *training* frames only: the candidates are the GT lane
  sets of ``candidates`` training keyframes and each is scored with :func:`topomask.metrics.evaluate`
  as the prediction of every one of ``scored_frames`` other training keyframes (both sets evenly
  spaced over the sorted training keys; candidates from every other training log in sorted order,
  scored frames from the remaining logs, so no candidate is scored against a keyframe of its own log).
  The best by DET_l wins, ties broken by OLS_l (in ``topology`` mode), then by key order. Lanes keep
  the candidate frame's GT adjacency, confidences are 1.0. Deterministic, no RNG.
* **retrieval**: for each val keyframe, the GT of the nearest training keyframe of the same city by ego
  position in the city frame (plus ``heading_weight_m`` metres per radian of heading difference,
  0 by default), moved into the val frame's ego coordinates, clipped to the range box, resampled and
  filtered exactly as the GT builder does (:mod:`topomask.gt.annotate`), with the training frame's
  topology (an edge survives when its source piece still ends at its lane's end and its target piece
  still starts at its lane's start, the GT rule). A val frame whose city has no training frame gets no
  lanes. A pure memorisation baseline: high where val overlaps train, near zero on far splits.

A baseline that cannot be made on the data at hand raises :class:`BaselineUnavailable`, whose message is the
reason: the constant one with training frames of fewer than 2 segments, the retrieval one without training
frames, with frames lacking ``meta_data.city`` (an OpenLane-V2 release names no city), or when no scored frame
has a training frame in its city. A job leaves such a baseline out of its record, with the reason
(:func:`topomask.harness.tasks.score_baselines`), and ends as usual.

Training frames keep 201 points per lane and val frames 11 (``preprocess.py``); every lane predicted
or scored here is brought to the val convention (201 points, then every 20th).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any, Final

import numpy as np

from topomask.gt.annotate import EVAL_POINT_INTERVAL, MIN_PIECE_LENGTH_M, POINTS_PER_LINE
from topomask.gt.clip import clip_polyline
from topomask.gt.ranges import RangeBox
from topomask.gt.resample import resample_polylines
from topomask.lit.predictions import submission_meta

BASELINE_TYPES: Final[tuple[str, ...]] = ("empty", "constant", "retrieval")
BASELINE_VERSION: Final[int] = 1
"""Bump when a baseline's definition changes (keys the cached constant choice)."""
EVAL_POINTS: Final[int] = (POINTS_PER_LINE - 1) // EVAL_POINT_INTERVAL + 1  # 11

Evaluator = Callable[..., Mapping[str, Any]]


class BaselineUnavailable(ValueError):
    """A baseline cannot be made on the data at hand; the message says why (module docstring)."""


class BaselineInputError(BaselineUnavailable):
    """A frame lacks what a baseline needs (pose, city); the message names the frame key and the field."""


# ------------------------------------------------------------------ frames


def frame_pose(key: Any, frame: Mapping[str, Any]) -> tuple[np.ndarray, np.ndarray]:
    """``(rotation (3, 3), translation (3,))`` of the ego -> city pose of ``frame``, float64."""
    pose = frame.get("pose") if isinstance(frame, Mapping) else None
    if not isinstance(pose, Mapping):
        raise BaselineInputError(f"frame {key!r}: pose: missing (need pose.rotation (3, 3) and pose.translation (3,))")
    out = []
    for name, shape in (("rotation", (3, 3)), ("translation", (3,))):
        value = pose.get(name)
        arr = None if value is None else np.asarray(value, dtype=np.float64)
        if arr is None or arr.shape != shape or not np.isfinite(arr).all():
            got = "missing" if value is None else f"shape {np.shape(value)}"
            raise BaselineInputError(f"frame {key!r}: pose.{name}: expected finite {shape}, got {got}")
        out.append(arr)
    return out[0], out[1]


def frame_city(key: Any, frame: Mapping[str, Any]) -> str:
    """``meta_data.city`` of ``frame``."""
    meta = frame.get("meta_data") if isinstance(frame, Mapping) else None
    city = meta.get("city") if isinstance(meta, Mapping) else None
    if not isinstance(city, str) or not city:
        raise BaselineInputError(f"frame {key!r}: meta_data.city: missing (retrieval matches frames within a city)")
    return city


def _lanes(key: Any, frame: Mapping[str, Any]) -> tuple[list[np.ndarray], np.ndarray]:
    """GT lane points and lane-lane adjacency of ``frame``."""
    ann = frame.get("annotation")
    if not isinstance(ann, Mapping) or not isinstance(ann.get("lane_centerline"), list):
        raise BaselineInputError(f"frame {key!r}: annotation.lane_centerline: missing")
    points = [np.asarray(item["points"], dtype=np.float64) for item in ann["lane_centerline"]]
    n = len(points)
    topology = np.asarray(ann.get("topology_lclc", np.zeros((n, n))), dtype=np.int8).reshape(n, n)
    return points, topology


def to_eval_points(points: np.ndarray) -> np.ndarray:
    """A lane at the evaluation convention: 201 points (resampled when it has another count), every 20th."""
    pts = np.asarray(points, dtype=np.float64)
    if len(pts) != POINTS_PER_LINE:
        pts = resample_polylines([pts], POINTS_PER_LINE)[0][0]
    return pts[::EVAL_POINT_INTERVAL].astype(np.float32)


def _heading(rotation: np.ndarray) -> float:
    return float(np.arctan2(rotation[1, 0], rotation[0, 0]))


# ------------------------------------------------------------------ submissions


def predictions(lanes: Sequence[np.ndarray], topology: np.ndarray, confidence: float = 1.0) -> dict[str, Any]:
    """One frame's ``predictions`` dict: the lanes with ``confidence``, the 0/1 adjacency as scores."""
    n = len(lanes)
    return {
        "lane_centerline": [{"id": i, "points": np.asarray(p, dtype=np.float32), "confidence": float(confidence)}
                            for i, p in enumerate(lanes)],
        "traffic_element": [],
        "topology_lclc": np.asarray(topology, dtype=np.float64).reshape(n, n),
        "topology_lcte": np.zeros((n, 0), dtype=np.float64),
    }


def submission(results: Mapping[Any, Mapping[str, Any]], name: str, facts: Mapping[str, Any] | None = None
               ) -> dict[str, Any]:
    """A submission of per-frame predictions; ``baseline`` holds facts for the record (the evaluator ignores it)."""
    return {**submission_meta(f"baseline ({name})"), "results": {k: {"predictions": v} for k, v in results.items()},
            "baseline": dict(facts or {})}


def empty_submission(gt: Mapping[Any, Any]) -> dict[str, Any]:
    """Every GT frame with zero lanes."""
    return submission({key: predictions([], np.zeros((0, 0))) for key in gt}, "empty", {"frames": len(gt)})


# ------------------------------------------------------------------ constant


def evenly_spaced(keys: Sequence[Any], count: int) -> list[int]:
    """``count`` indices evenly spaced over ``range(len(keys))`` (all of them when fewer), sorted, unique."""
    if count <= 0 or not keys:
        return []
    if count >= len(keys):
        return list(range(len(keys)))
    return sorted({int(i) for i in np.rint(np.linspace(0, len(keys) - 1, count))})


@dataclass(frozen=True)
class ConstantChoice:
    """The lane set of the constant baseline and how it was found.

    Attributes:
        key: the training frame whose GT lanes were chosen.
        lanes: (11, 3) float32 lanes, ego frame.
        topology: (L, L) 0/1 adjacency of the chosen frame's GT.
        scores: ``[[candidate key, DET_l, OLS_l], ...]`` of every candidate, in candidate order.
        scored_keys: the training frames each candidate was scored on.
        params: candidates, scored_frames, topology, version.
        search_s: wall-clock seconds of the search.
    """

    key: tuple[str, ...]
    lanes: list[np.ndarray]
    topology: np.ndarray
    scores: list[list[Any]]
    scored_keys: list[tuple[str, ...]]
    params: dict[str, Any] = field(default_factory=dict)
    search_s: float = 0.0

    def to_json(self) -> dict[str, Any]:
        out = asdict(self)
        out["key"] = list(self.key)
        out["lanes"] = [np.asarray(p, dtype=np.float64).tolist() for p in self.lanes]
        out["topology"] = np.asarray(self.topology).astype(int).tolist()
        out["scored_keys"] = [list(k) for k in self.scored_keys]
        return out

    @classmethod
    def from_json(cls, doc: Mapping[str, Any]) -> ConstantChoice:
        lanes = [np.asarray(p, dtype=np.float32).reshape(-1, 3) for p in doc["lanes"]]
        n = len(lanes)
        return cls(key=tuple(doc["key"]), lanes=lanes,
                   topology=np.asarray(doc["topology"], dtype=np.int8).reshape(n, n),
                   scores=[list(s) for s in doc["scores"]], scored_keys=[tuple(k) for k in doc["scored_keys"]],
                   params=dict(doc.get("params", {})), search_s=float(doc.get("search_s", 0.0)))

    def facts(self) -> dict[str, Any]:
        """What an eval record keeps about the choice (not the lanes)."""
        best = next((s for s in self.scores if tuple(s[0]) == tuple(self.key)), None)
        return {"key": list(self.key), "lanes": len(self.lanes), "train_DET_l": best[1] if best else None,
                "train_OLS_l": best[2] if best else None, "candidates": len(self.scores),
                "scored_frames": len(self.scored_keys), "search_s": self.search_s, **self.params}


def _default_evaluator() -> Evaluator:
    from topomask.metrics import evaluate

    return evaluate


def search_constant(
    train: Mapping[Any, Mapping[str, Any]],
    candidates: int = 64,
    scored_frames: int = 128,
    topology: str = "v1.1",
    evaluator: Evaluator | None = None,
) -> ConstantChoice:
    """Find the constant lane set (module docstring): ``candidates`` training GT lane sets, each scored as
    the prediction of ``scored_frames`` other training frames; best DET_l, then OLS_l, then key order.

    The candidates come from every other training segment (log) in sorted order and the scored frames
    from the remaining segments, so no candidate is scored against its own or a neighbouring keyframe
    of the same log (0.5 s apart, nearly the same GT).

    Raises:
        BaselineUnavailable: training frames of fewer than 2 segments (the two sets need one each).
    """
    start = time.perf_counter()
    evaluate = evaluator or _default_evaluator()
    keys = sorted(train)
    segments = sorted({key[1] for key in keys})
    if len(segments) < 2:
        raise BaselineUnavailable(f"the constant baseline needs training frames of at least 2 segments (one to "
                                  f"draw candidates from, one to score them on), got {len(segments)}")
    pool = {segment: n % 2 for n, segment in enumerate(segments)}
    scored_pool = [k for k in keys if pool[k[1]] == 1]
    cand_pool = [k for k in keys if pool[k[1]] == 0]
    scored_keys = [scored_pool[i] for i in evenly_spaced(scored_pool, scored_frames)]
    cand_keys = [cand_pool[i] for i in evenly_spaced(cand_pool, candidates)]
    gt: dict[Any, Any] = {}
    for key in scored_keys:
        lanes, topo = _lanes(key, train[key])
        gt[key] = {"annotation": {
            "lane_centerline": [{"id": i, "points": to_eval_points(p), "is_intersection_or_connector": False}
                                for i, p in enumerate(lanes)],
            "traffic_element": [], "topology_lclc": topo, "topology_lcte": np.zeros((len(lanes), 0), np.int8)}}
    scores: list[list[Any]] = []
    best: tuple[float, float] | None = None
    chosen: tuple[Any, list[np.ndarray], np.ndarray] | None = None
    for key in cand_keys:
        lanes, topo = _lanes(key, train[key])
        lanes = [to_eval_points(p) for p in lanes]
        frame = predictions(lanes, topo)
        result = evaluate(gt, {"results": {k: {"predictions": frame} for k in scored_keys}}, topology=topology)
        det, ols = float(result["DET_l"]), float(result["OLS_l"])
        scores.append([list(key), det, ols])
        if best is None or (det, ols) > best:
            best, chosen = (det, ols), (key, lanes, topo)
    assert chosen is not None
    params = {"candidates": candidates, "scored_frames": scored_frames, "topology": topology,
              "version": BASELINE_VERSION}
    return ConstantChoice(tuple(chosen[0]), chosen[1], chosen[2], scores, [tuple(k) for k in scored_keys], params,
                          time.perf_counter() - start)


def constant_submission(gt: Mapping[Any, Any], choice: ConstantChoice) -> dict[str, Any]:
    """``choice``'s lanes for every GT frame."""
    frame = predictions(choice.lanes, choice.topology)
    return submission({key: frame for key in gt}, "constant", choice.facts())


# ------------------------------------------------------------------ retrieval


@dataclass(frozen=True)
class _CityIndex:
    keys: list[Any]
    positions: np.ndarray  # (N, 2) city-frame x, y
    headings: np.ndarray  # (N,) radians


def city_index(train: Mapping[Any, Mapping[str, Any]]) -> dict[str, _CityIndex]:
    """Training frames grouped by city, with their ego positions and headings (keys sorted)."""
    grouped: dict[str, list[tuple[Any, np.ndarray, float]]] = {}
    for key in sorted(train):
        frame = train[key]
        rotation, translation = frame_pose(key, frame)
        grouped.setdefault(frame_city(key, frame), []).append((key, translation[:2], _heading(rotation)))
    return {city: _CityIndex([k for k, _, _ in rows], np.array([p for _, p, _ in rows]).reshape(-1, 2),
                             np.array([h for _, _, h in rows])) for city, rows in grouped.items()}


def nearest(index: _CityIndex, rotation: np.ndarray, translation: np.ndarray, heading_weight_m: float = 0.0
            ) -> tuple[int, float]:
    """Position in ``index`` of the nearest training frame and its distance (metres, plus the heading term)."""
    distance = np.linalg.norm(index.positions - translation[:2], axis=1)
    if heading_weight_m:
        turn = np.abs(np.angle(np.exp(1j * (index.headings - _heading(rotation)))))
        distance = distance + heading_weight_m * turn
    best = int(np.argmin(distance))
    return best, float(distance[best])


def transfer(
    lanes: Sequence[np.ndarray],
    topology: np.ndarray,
    source_pose: tuple[np.ndarray, np.ndarray],
    target_pose: tuple[np.ndarray, np.ndarray],
    box: RangeBox,
) -> tuple[list[np.ndarray], np.ndarray]:
    """Lanes of one frame (ego frame of ``source_pose``) seen from ``target_pose``, as GT would be built there.

    Each lane is moved to the city frame (``R_s p + t_s``) and into the target ego frame
    (``R_t^T (c - t_t)``), clipped to ``box`` (each inside run its own piece), pieces shorter than
    ``MIN_PIECE_LENGTH_M`` dropped, the rest resampled to 201 points and thinned to 11. Piece a -> b is
    an edge when ``topology[lane(a), lane(b)]``, a still ends at its lane's end and b still starts at
    its lane's start.

    Returns:
        ``(lanes (11, 3) float32, adjacency (P, P) int8)``.
    """
    (rs, ts), (rt, tt) = source_pose, target_pose
    pieces = []
    for i, pts in enumerate(lanes):
        city = np.asarray(pts, dtype=np.float64) @ rs.T + ts
        ego = (city - tt) @ rt
        pieces.extend((i, piece) for piece in clip_polyline(ego, box.half_x, box.half_y))
    dense, lengths = resample_polylines([p.points for _, p in pieces], POINTS_PER_LINE)
    keep = lengths >= MIN_PIECE_LENGTH_M
    pieces = [pc for pc, k in zip(pieces, keep) if k]
    out = [p[::EVAL_POINT_INTERVAL].astype(np.float32) for p in dense[keep]]
    adjacency = np.zeros((len(pieces), len(pieces)), dtype=np.int8)
    heads = {lane: b for b, (lane, piece) in enumerate(pieces) if piece.starts_at_start}
    for a, (lane, piece) in enumerate(pieces):
        if not piece.ends_at_end:
            continue
        for succ in np.flatnonzero(topology[lane]):
            b = heads.get(int(succ))
            if b is not None and b != a:
                adjacency[a, b] = 1
    return out, adjacency


def retrieval_submission(
    gt: Mapping[Any, Mapping[str, Any]],
    train: Mapping[Any, Mapping[str, Any]],
    box: RangeBox,
    heading_weight_m: float = 0.0,
) -> dict[str, Any]:
    """Per GT frame, the nearest same-city training frame's GT moved into its ego frame (module docstring).

    Raises:
        BaselineUnavailable: no training frames, a frame without ``meta_data.city`` (:class:`BaselineInputError`),
            or no GT frame with a training frame in its city.
    """
    start = time.perf_counter()
    if not train:
        raise BaselineUnavailable("the retrieval baseline needs training frames, got none")
    index = city_index(train)
    cities = {frame_city(key, frame) for key, frame in gt.items()}
    if gt and not cities & index.keys():
        raise BaselineUnavailable(f"the retrieval baseline needs a training frame in the city of a scored frame: "
                                  f"scored cities {sorted(cities)}, training cities {sorted(index)}")
    results: dict[Any, Any] = {}
    distances: list[float] = []
    no_city = 0
    for key, frame in gt.items():
        pose = frame_pose(key, frame)
        city = frame_city(key, frame)
        if city not in index:
            results[key] = predictions([], np.zeros((0, 0)))
            no_city += 1
            continue
        pos, dist = nearest(index[city], *pose, heading_weight_m=heading_weight_m)
        source_key = index[city].keys[pos]
        source = train[source_key]
        lanes, topology = _lanes(source_key, source)
        results[key] = predictions(*transfer(lanes, topology, frame_pose(source_key, source), pose, box))
        distances.append(dist)
    facts = {"frames": len(gt), "frames_without_train_city": no_city, "heading_weight_m": heading_weight_m,
             "median_distance_m": float(np.median(distances)) if distances else None,
             "within_5m": float(np.mean(np.array(distances) <= 5.0)) if distances else 0.0,
             "seconds": time.perf_counter() - start}
    return submission(results, "retrieval", facts)
