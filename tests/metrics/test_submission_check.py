"""Our mirror of the devkit's ``check_results``: every rule refuses its broken case with a message naming the
file, the frame and the field; a submission from ``topomask.lit.predictions.submission`` passes; and the
unmodified devkit, in its side venv (built where missing, never skipped), accepts what we write, refuses what
we refuse, and scores it as we do."""

from __future__ import annotations

import pickle
import re
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from tests.devkit import devkit_check, devkit_score
from tests.lit.builders import lane_polylines
from topomask.gt.formats import dumps_portable, write_collection
from topomask.lit.predictions import submission
from topomask.metrics import SubmissionFormatError, check_submission, evaluate, load_submission, write_submission
from topomask.model.bev.presets import TINY_GRID
from topomask.raster import DecodeOptions, build_targets
from topomask.raster.polyline import resample_arc_many

KEYS = [("val", "10000", "315966000000000000"), ("val", "10000", "315966000500000000")]
KEY = KEYS[0]
SOURCE = "sub.pkl"
META = {"method": "TopoMaskV3 (fusion)", "e2e": True, "team": "topomask", "authors": ["A. Author"],
        "e-mail": "a@example.org", "institution / company": "Example", "country / region": "DE"}


def successor_topology(n: int) -> np.ndarray:
    """Lane 0 precedes lanes 1 and 2 (lane_polylines' straight lane, successor and branch)."""
    topology = np.zeros((n, n), dtype=np.int8)
    topology[0, 1:3] = 1
    return topology


def raw_frame(variant: int, noise: float = 0.0, seed: int = 0) -> dict[str, np.ndarray]:
    """Raw outputs (``frame_predictions``' keys) that reproduce ``lane_polylines(variant)``; ``noise`` is added
    to the normalised Bezier control points."""
    lines = lane_polylines(variant)
    targets = build_targets(lines, TINY_GRID)
    beziers = targets.beziers + noise * np.random.default_rng(seed).normal(size=targets.beziers.shape)
    return {"scores": np.array([0.9, 0.8, 0.6]), "labels": targets.labels, "masks": targets.masks.astype(np.float32),
            "offsets": targets.offsets, "heights": np.where(targets.fg, targets.heights, 0.5).astype(np.float32),
            "beziers": beziers.astype(np.float32),
            "topology": np.where(successor_topology(len(lines)) == 1, 0.9, 0.05)}


def gt_collection() -> dict:
    """GT of the two frames (11 points per lane, as val GT), no traffic elements."""
    gt = {}
    for variant, key in enumerate(KEYS):
        lines = resample_arc_many(lane_polylines(variant), 11)
        gt[key] = {"annotation": {
            "lane_centerline": [{"id": i, "points": p.astype(np.float32), "is_intersection_or_connector": False}
                                for i, p in enumerate(lines)],
            "traffic_element": [], "topology_lclc": successor_topology(len(lines)),
            "topology_lcte": np.zeros((len(lines), 0), dtype=np.int8)}}
    return gt


def valid_submission(output_type: str = "fusion", noise: float = 0.0) -> dict:
    """A submission of ``topomask.lit.predictions.submission`` with the meta filled in; frame 0 also holds one
    traffic element (the lit path predicts none) so that its rules have something to check."""
    raw = {key: raw_frame(variant, noise, seed=variant) for variant, key in enumerate(KEYS)}
    sub = {**submission(raw, TINY_GRID, output_type, DecodeOptions(tau=0.5)), **META}
    predictions = sub["results"][KEY]["predictions"]
    predictions["traffic_element"] = [{"id": 100, "attribute": 3, "confidence": 0.7,
                                       "points": np.array([[10.0, 20.0], [50.0, 60.0]], dtype=np.float32)}]
    predictions["topology_lcte"] = np.full((len(predictions["lane_centerline"]), 1), 0.2)
    return sub


def frame(sub: dict, key: tuple = KEY) -> dict:
    return sub["results"][key]["predictions"]


def lane(sub: dict, k: int = 1) -> dict:
    return frame(sub)["lane_centerline"][k]


def te(sub: dict) -> dict:
    return frame(sub)["traffic_element"][0]


def _set(getter: Callable[[dict], dict], key: str, value: object) -> Callable[[dict], None]:
    return lambda sub: getter(sub).__setitem__(key, value)


def _del(getter: Callable[[dict], dict], key: str) -> Callable[[dict], None]:
    return lambda sub: getter(sub).pop(key)


def _rekey(new_key: object) -> Callable[[dict], None]:
    return lambda sub: sub["results"].__setitem__(new_key, sub["results"].pop(KEY))


def _too_many_authors(sub: dict) -> None:
    sub["authors"] = [f"author {i}" for i in range(11)]


def _points(value: np.ndarray) -> Callable[[dict], None]:
    return _set(lane, "points", value)


WHERE = f"{SOURCE}: frame {KEY!r}"
LANE_1 = f"{WHERE}, lane_centerline[1] (id 1)"
TE_0 = f"{WHERE}, traffic_element[0] (id 100)"
RULES = {  # name: (break the valid submission, the expected message's start)
    "method-type": (_set(lambda s: s, "method", 3), f"{SOURCE}: meta key 'method': expected a str, got int"),
    "e-mail-type": (_set(lambda s: s, "e-mail", None), f"{SOURCE}: meta key 'e-mail': expected a str, got NoneType"),
    "institution-type": (_set(lambda s: s, "institution / company", ["x"]),
                         f"{SOURCE}: meta key 'institution / company': expected a str, got list"),
    "team-type": (_set(lambda s: s, "team", 1), f"{SOURCE}: meta key 'team': expected a str, got int"),
    "country-type": (_set(lambda s: s, "country / region", 49),
                     f"{SOURCE}: meta key 'country / region': expected a str, got int"),
    "country-empty": (_set(lambda s: s, "country / region", " "),
                      f"{SOURCE}: meta key 'country / region': expected a valid ISO 3166 country name or code"),
    "authors-type": (_set(lambda s: s, "authors", ("A. Author",)),
                     f"{SOURCE}: meta key 'authors': expected a list, got tuple"),
    "authors-count": (_too_many_authors, f"{SOURCE}: meta key 'authors': expected at most 10 authors, got 11"),
    "e2e-type": (_set(lambda s: s, "e2e", "yes"), f"{SOURCE}: meta key 'e2e': expected a bool, got str"),
    "results-missing": (_del(lambda s: s, "results"), f"{SOURCE}: missing key 'results'"),
    "results-type": (_set(lambda s: s, "results", []), f"{SOURCE}: results: expected a dict keyed by (split, "
                                                       f"segment_id, timestamp), got list"),
    "key-type": (_rekey(("val", "10000", 315966000000000000)),
                 f"{SOURCE}: frame ('val', '10000', 315966000000000000): expected a frame key (split, segment_id, "
                 f"timestamp), a tuple of three str"),
    "key-length": (_rekey(("10000", "315966000000000000")), f"{SOURCE}: frame ('10000', '315966000000000000'): "
                                                            f"expected a frame key"),
    "frame-type": (_set(lambda s: s["results"], KEY, []), f"{WHERE}: expected a dict {{'predictions': ...}}, got list"),
    "predictions-missing": (_del(lambda s: s["results"][KEY], "predictions"), f"{WHERE}: missing key 'predictions'"),
    "predictions-type": (_set(lambda s: s["results"][KEY], "predictions", None),
                         f"{WHERE}, predictions: expected a dict, got NoneType"),
    "lanes-missing": (_del(frame, "lane_centerline"), f"{WHERE}, predictions: missing key 'lane_centerline'"),
    "tes-missing": (_del(frame, "traffic_element"), f"{WHERE}, predictions: missing key 'traffic_element'"),
    "lanes-type": (lambda s: frame(s).__setitem__("lane_centerline", tuple(frame(s)["lane_centerline"])),
                   f"{WHERE}, lane_centerline: expected a list, got tuple"),
    "instance-type": (lambda s: frame(s)["lane_centerline"].__setitem__(1, [1, 2]),
                      f"{WHERE}, lane_centerline[1]: expected a dict, got list"),
    "lane-id-missing": (_del(lane, "id"), f"{WHERE}, lane_centerline[1]: missing key 'id'"),
    "lane-points-missing": (_del(lane, "points"), f"{WHERE}, lane_centerline[1]: missing key 'points'"),
    "lane-confidence-missing": (_del(lane, "confidence"), f"{WHERE}, lane_centerline[1]: missing key 'confidence'"),
    "te-attribute-missing": (_del(te, "attribute"), f"{WHERE}, traffic_element[0]: missing key 'attribute'"),
    "points-type": (lambda s: lane(s).__setitem__("points", lane(s)["points"].tolist()),
                    f"{LANE_1}: 'points' expected a numpy array (P >= 1, 3), got list"),
    "points-shape": (_points(np.zeros((11, 2), np.float32)), f"{LANE_1}: 'points' expected shape (P >= 1, 3), "
                                                             f"got (11, 2)"),
    "points-empty": (_points(np.zeros((0, 3), np.float32)), f"{LANE_1}: 'points' expected shape (P >= 1, 3), "
                                                            f"got (0, 3)"),
    "points-dtype": (_points(np.zeros((11, 3), np.int64)), f"{LANE_1}: 'points' expected a floating-point array, "
                                                           f"got dtype int64"),
    "points-finite": (_points(np.full((11, 3), np.nan, np.float32)), f"{LANE_1}: 'points' expected finite numbers"),
    "te-points-shape": (_set(te, "points", np.zeros((2, 3), np.float32)),
                        f"{TE_0}: 'points' expected shape (2, 2), got (2, 3)"),
    "te-attribute": (_set(te, "attribute", 13), f"{TE_0}: 'attribute' expected an integer in 0..12, got 13"),
    "confidence-finite": (_set(lane, "confidence", float("nan")),
                          f"{LANE_1}: 'confidence' expected a finite real number, got nan"),
    "confidence-type": (_set(te, "confidence", "high"), f"{TE_0}: 'confidence' expected a finite real number, "
                                                        f"got 'high'"),
    "id-type": (_set(lane, "id", [1]), f"{WHERE}, lane_centerline[1]: 'id' expected an int or a str, got [1]"),
    "id-duplicate": (_set(lane, "id", 0), f"{WHERE}, lane_centerline[1]: duplicate id 0"),
    "id-duplicate-across": (_set(te, "id", 0), f"{WHERE}, traffic_element[0]: duplicate id 0 (ids must be unique "
                                               f"across the lanes and traffic elements of a frame; first used by "
                                               f"lane_centerline[0])"),
    "lclc-missing": (_del(frame, "topology_lclc"), f"{WHERE}, predictions: missing key 'topology_lclc'"),
    "lcte-missing": (_del(frame, "topology_lcte"), f"{WHERE}, predictions: missing key 'topology_lcte'"),
    "lclc-type": (lambda s: frame(s).__setitem__("topology_lclc", frame(s)["topology_lclc"].tolist()),
                  f"{WHERE}, topology_lclc: expected a numpy array (#lane_centerline, #lane_centerline), got list"),
    "lclc-shape": (lambda s: frame(s).__setitem__("topology_lclc", frame(s)["topology_lclc"][:, :2]),
                   f"{WHERE}, topology_lclc: expected shape (#lane_centerline, #lane_centerline) = (3, 3), got (3, 2)"),
    "lcte-shape": (_set(frame, "topology_lcte", np.zeros((3, 0))),
                   f"{WHERE}, topology_lcte: expected shape (#lane_centerline, #traffic_element) = (3, 1), got (3, 0)"),
    "lclc-dtype": (_set(frame, "topology_lclc", np.full((3, 3), "1")),
                   f"{WHERE}, topology_lclc: expected a numeric array, got dtype <U1"),
    "lcte-range": (_set(frame, "topology_lcte", np.full((3, 1), 1.5)),
                   f"{WHERE}, topology_lcte: expected confidences in [0, 1]"),
}


@pytest.mark.slow
def test_the_valid_submission_has_what_the_rules_need() -> None:
    sub = valid_submission()
    assert [len(frame(sub, k)["lane_centerline"]) for k in KEYS] == [3, 3]
    assert frame(sub)["topology_lclc"].shape == (3, 3) and len(frame(sub)["traffic_element"]) == 1


def test_a_lit_submission_passes() -> None:
    for output_type in ("bezier", "mask", "fusion"):
        assert check_submission(valid_submission(output_type), gt_keys=KEYS, source=SOURCE) == []


@pytest.mark.parametrize("rule", list(RULES))
def test_each_rule_refuses_its_case(rule: str) -> None:
    breaks, message = RULES[rule]
    sub = valid_submission()
    breaks(sub)
    with pytest.raises(SubmissionFormatError, match="^" + re.escape(message)):
        check_submission(sub, source=SOURCE)


def test_not_a_dict() -> None:
    with pytest.raises(SubmissionFormatError, match=re.escape(f"{SOURCE}: expected a submission dict, got list")):
        check_submission([], source=SOURCE)  # type: ignore[arg-type]


def test_frames_must_be_the_gt_frames() -> None:
    sub = valid_submission()
    with pytest.raises(SubmissionFormatError, match=re.escape(
            f"{SOURCE}: results: expected exactly the GT's frames: 1 GT frame(s) without predictions "
            f"(('val', '10000', '1'))")):
        check_submission(sub, gt_keys=[*KEYS, ("val", "10000", "1")], source=SOURCE)
    with pytest.raises(SubmissionFormatError, match=re.escape(f"1 frame(s) not in the GT ({KEYS[1]!r})")):
        check_submission(sub, gt_keys=KEYS[:1], source=SOURCE)


@pytest.mark.parametrize("key", [*META, "authors"])
def test_a_missing_meta_key_is_a_warning(key: str) -> None:
    sub = valid_submission()
    del sub[key]
    warnings = check_submission(sub, source=SOURCE)
    assert warnings == [w for w in warnings if w.startswith(f"{SOURCE}: missing meta key {key!r} (")]
    assert len(warnings) == 1


@pytest.mark.parametrize("country", ["DE", "Germany", "DEU", "276"])
def test_iso3166_names_and_codes_pass(country: str) -> None:
    sub = valid_submission()
    sub["country / region"] = country
    assert check_submission(sub, source=SOURCE) == []


def test_the_country_must_be_iso3166() -> None:
    sub = valid_submission()
    sub["country / region"] = "Atlantis"
    with pytest.raises(SubmissionFormatError, match=re.escape(
            f"{SOURCE}: meta key 'country / region': expected a valid ISO 3166 country name or code, "
            f"got 'Atlantis'")):
        check_submission(sub, source=SOURCE)


def test_write_and_load_round_trip_numpy_scalars_portably(tmp_path: Path) -> None:
    sub = valid_submission()
    lane(sub)["confidence"] = np.float32(0.625)
    lane(sub)["id"] = np.int64(7)
    path = write_submission(tmp_path / "out" / "sub.pkl", sub, gt_keys=KEYS)
    data = path.read_bytes()
    assert b"numpy._core" not in data and b"numpy.core" not in data  # both names are NumPy-version specific
    loaded = load_submission(path, gt_keys=KEYS)
    assert type(lane(loaded)["confidence"]) is np.float32 and lane(loaded)["confidence"] == np.float32(0.625)
    assert type(lane(loaded)["id"]) is np.int64 and lane(loaded)["id"] == 7
    np.testing.assert_array_equal(frame(loaded)["topology_lclc"], frame(sub)["topology_lclc"])
    assert [p.name for p in path.parent.iterdir()] == ["sub.pkl"]  # atomic: no temporary file left


def test_write_refuses_before_writing(tmp_path: Path) -> None:
    sub = valid_submission()
    del lane(sub)["points"]
    with pytest.raises(SubmissionFormatError, match=re.escape(f"{tmp_path / 'sub.pkl'}: frame {KEY!r}")):
        write_submission(tmp_path / "sub.pkl", sub)
    assert not (tmp_path / "sub.pkl").exists()


def test_load_checks_and_names_the_file(tmp_path: Path) -> None:
    with pytest.raises(SubmissionFormatError, match="submission file does not exist"):
        load_submission(tmp_path / "none.pkl")
    (tmp_path / "bad.pkl").write_bytes(b"not a pickle")
    with pytest.raises(SubmissionFormatError, match=re.escape(f"{tmp_path / 'bad.pkl'}: not a readable pickle")):
        load_submission(tmp_path / "bad.pkl")
    sub = valid_submission()
    (tmp_path / "sub.pkl").write_bytes(pickle.dumps(sub))
    with pytest.raises(SubmissionFormatError, match=re.escape(f"{tmp_path / 'sub.pkl'}: results: expected exactly")):
        load_submission(tmp_path / "sub.pkl", gt_keys=KEYS[:1])


def test_the_devkit_accepts_what_we_write_and_scores_as_we_do(tmp_path: Path) -> None:
    gt_path = write_collection(tmp_path / "gt.pkl", gt_collection())
    for output_type in ("bezier", "fusion"):
        sub = valid_submission(output_type, noise=0.01)
        for predictions in sub["results"].values():
            predictions["predictions"]["traffic_element"] = []
            predictions["predictions"]["topology_lcte"] = np.zeros((3, 0))
        lane(sub)["confidence"] = np.float32(lane(sub)["confidence"])
        path = write_submission(tmp_path / f"{output_type}.pkl", sub, gt_keys=KEYS)
        devkit_check(path)
        theirs = devkit_score(gt_path, path)
        ours = evaluate(gt_path, path, "v1.1")
        assert 0.0 < ours["DET_l"] < 1.0, ours  # the noise makes the scores informative
        for name in ("DET_l", "DET_l_ch", "TOP_ll"):
            assert ours[name] == pytest.approx(theirs[name], abs=1e-9), (output_type, name, ours, theirs)


DEVKIT_RULES = ("results-missing", "lanes-missing", "te-attribute-missing", "points-type", "points-shape",
                "te-points-shape", "id-duplicate", "id-duplicate-across", "lclc-shape", "lcte-shape")
"""The rules that the devkit's ``check_results`` itself enforces (the others are ours)."""


@pytest.mark.parametrize("rule", DEVKIT_RULES)
def test_the_devkit_refuses_what_we_refuse(rule: str, tmp_path: Path) -> None:
    breaks, _ = RULES[rule]
    sub = valid_submission()
    breaks(sub)
    path = tmp_path / "sub.pkl"
    path.write_bytes(dumps_portable(sub))
    with pytest.raises(SubmissionFormatError):
        load_submission(path)
    with pytest.raises(AssertionError, match="the devkit's check failed"):
        devkit_check(path)


def test_the_devkit_and_we_agree_a_missing_meta_key_makes_it_invalid(tmp_path: Path) -> None:
    sub = valid_submission()
    del sub["e-mail"]
    path = tmp_path / "sub.pkl"
    path.write_bytes(dumps_portable(sub))
    devkit_check(path, require_valid=False)
    with pytest.raises(AssertionError, match=r"not a valid submission(.|\n)*Missing key \[e-mail\]"):
        devkit_check(path)
    assert any("missing meta key 'e-mail'" in w for w in check_submission(sub))
