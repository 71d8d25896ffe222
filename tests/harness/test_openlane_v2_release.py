"""``data=openlane_v2`` end to end on miniature releases in the official layout (docs/real-data.md).

The releases come from ``tests/olv2_release.py``, written from the devkit's documented format (seven cameras at
the real AV2 sizes, the sample frame's field names and values), never from our writer; one of them is also
collected into pickles by the unmodified devkit (``collect()`` in its side venv, ``tests/devkit.py``). The tiny
model trains on them for one step (``data.image_preprocess=av2_tiny``: real-size images to the tiny inputs).
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from tests.devkit import devkit_check, devkit_python, devkit_score
from tests.olv2_release import build_release, collect_pickles, write_split_file

from topomask.gt import read_collection
from topomask.harness import stack, tasks
from topomask.harness.records import read_record
from topomask.harness.summary import left_out_baselines, results_table
from topomask.harness.sweeps import compose_cell, composer
from topomask.harness.tasks import TASKS
from topomask.metrics import evaluate
from topomask.metrics.submission_check import SubmissionFormatError, load_submission, write_submission

REPO = Path(__file__).resolve().parents[2]
TINY = ("data=openlane_v2", "data.image_preprocess=av2_tiny", "data.num_workers=0", "data.global_batch_size=2",
        "model=tiny_recipe", "recipe=tiny", "trainer.max_steps=1", "trainer.enable_progress_bar=false",
        "baselines.types=[empty]")


def _cfg(root: Path, work: Path, *overrides: str):
    with composer():
        return compose_cell([*TINY, f"data.root={root}", f"paths.runs_dir={work / 'runs'}",
                             f"paths.cache_dir={work / 'cache'}", *overrides]).cfg


@pytest.fixture(scope="module")
def releases(tmp_path_factory: pytest.TempPathFactory) -> dict[str, object]:
    """Two releases (seeds 0 and 1): ``a`` as the info tree only, ``b`` with the devkit's pickles beside it."""
    base = tmp_path_factory.mktemp("olv2")
    a = build_release(base / "release-a", seed=0)
    b = build_release(base / "release-b", seed=1)
    collect_pickles(b, devkit_python())
    return {"a": a, "b": b, "work": base / "work"}


@pytest.fixture(scope="module")
def trained(releases: dict) -> dict[str, object]:
    """One training job per release (the same overrides but data.root), run through the train task."""
    out = {}
    for name in ("a", "b"):
        cfg = _cfg(releases[name].root, releases["work"])
        out[name] = (cfg, TASKS["train"](cfg, []))
    return out


def test_two_releases_never_share_a_record(releases: dict, trained: dict) -> None:
    (cfg_a, run_a), (cfg_b, run_b) = trained["a"], trained["b"]
    assert run_a.action == run_b.action == "trained"  # the second release is trained, not skipped
    assert run_a.trained_dir != run_b.trained_dir
    prepared = sorted((releases["work"] / "runs" / "prepare").iterdir())
    assert len(prepared) == 2
    layouts = {read_record(p).metrics["release_layout"] for p in prepared}
    assert layouts == {"info_tree", "pickles"}
    again = TASKS["train"](cfg_a, [])
    assert again.action == "skipped" and again.trained_dir == run_a.trained_dir
    val_a = read_collection(stack.dataset(cfg_a)["val"])
    val_b = read_collection(stack.dataset(cfg_b)["val"])
    assert val_a.keys() == val_b.keys()  # the same segments and timestamps, other lanes
    lanes = [next(iter(v.values()))["annotation"]["lane_centerline"][0]["points"] for v in (val_a, val_b)]
    assert lanes[0].shape == lanes[1].shape == (11, 3) and not np.allclose(lanes[0], lanes[1])


def test_a_split_file_trains_on_exactly_its_segments(releases: dict, tmp_path: Path) -> None:
    release = releases["a"]
    split = write_split_file(tmp_path / "data_dict_subset_A_farA.json",
                             {"train": ["10000", "00492"], "val": ["00556", "10001"], "test": []}, release)
    cfg = _cfg(release.root, tmp_path, "split=farA", f"split.release_file={split}")
    result = TASKS["train"](cfg, [])
    assert result.action == "trained"
    built = stack.dataset(cfg)
    train, val = read_collection(built["train"]), read_collection(built["val"])
    assert {key[1] for key in train} == {"10000", "00492"} and {key[1] for key in val} == {"00556", "10001"}
    listed = json.loads(split.read_text())
    assert sorted(key[2] + ".json" for key in train) == sorted(listed["train"]["10000"] + listed["train"]["00492"])
    stats = read_record(next((tmp_path / "runs" / "prepare").iterdir())).metrics
    assert stats["n_train_segments"] == 2 and stats["n_val_segments"] == 2 and stats["n_train"] == len(train)
    assert stats["from_release"] == {"train": {"train": 2, "val": 2}, "val": {"train": 2, "val": 2}}
    datamodule = stack.datamodule(cfg)
    datamodule.setup("fit")
    assert set(datamodule.datasets["train"].keys) == set(train)  # what the trainer loads
    from_folder = _cfg(release.root, tmp_path, "split=farA", f"data.split_dir={tmp_path}")
    assert stack.dataset(from_folder)["train"] == built["train"]  # data_dict_subset_A_farA.json in data.split_dir


@pytest.mark.parametrize("override,message", [
    ("split=farA", "split=farA on data=openlane_v2 needs the TopoMaskV3 authors' split JSON"),
    ("range=r100", "range=r100 on data=openlane_v2: the released OpenLane-V2 GT covers +-50 m x +-25 m only"),
    ("sensor=camera_lidar", "sensor=camera_lidar on data=openlane_v2: OpenLane-V2 ships no LiDAR"),
    ("data.root=/nowhere", "data.root=/nowhere: no such folder; expected an OpenLane-V2 release"),
])
def test_what_a_release_cannot_give_fails_at_once_in_one_line(releases: dict, tmp_path: Path, override: str,
                                                              message: str) -> None:
    start = time.perf_counter()
    run = subprocess.run([sys.executable, "-m", "topomask.run", "data=openlane_v2", "sensor=camera",
                          f"data.root={releases['a'].root}", override, f"paths.runs_dir={tmp_path / 'runs'}",
                          f"paths.cache_dir={tmp_path / 'cache'}", f"hydra.run.dir={tmp_path / 'hydra'}"],
                         capture_output=True, text=True, cwd=REPO, timeout=120)
    elapsed = time.perf_counter() - start
    assert run.returncode == 2, run.stderr[-2000:]
    lines = [line for line in run.stderr.splitlines() if line.strip()]
    assert lines == [lines[0]] and message in lines[0] and "Traceback" not in run.stderr
    if override != "data.root=/nowhere":
        assert "data=av2_logs" in lines[0]
    assert not (tmp_path / "runs").exists() and not (tmp_path / "cache").exists()
    print(f"{override}: refused in {elapsed:.1f} s")


def test_predict_writes_test_split_submissions_the_devkit_accepts(releases: dict, trained: dict) -> None:
    _, run = trained["b"]  # the devkit's own pickles; its test pickle has no annotation
    test_keys = set(read_collection(releases["b"].root / "data_dict_subset_A_test.pkl"))
    assert test_keys and len(test_keys) == 4
    with composer():
        predict_cfg = compose_cell([*TINY, f"data.root={releases['b'].root}",
                                    f"paths.runs_dir={releases['work'] / 'runs'}",
                                    f"paths.cache_dir={releases['work'] / 'cache'}", "task=predict",
                                    "predict.split=test", "submission.team=topomask",
                                    "submission.authors=[Ada Lovelace]", "submission.e_mail=a@b.c",
                                    "submission.institution=topomask", "submission.country=DE"]).cfg
    result = TASKS["predict"](predict_cfg, [])
    assert result.record_path == run.trained_dir / "submissions"
    for output in ("bezier", "mask", "fusion"):
        path = run.trained_dir / "submissions" / f"test-{output}.pkl"
        submission = load_submission(path, gt_keys=test_keys)
        assert submission["method"] == f"TopoMaskV3 ({output})" and submission["authors"] == ["Ada Lovelace"]
        devkit_check(path)


def test_the_devkit_scores_our_submissions_as_we_do(releases: dict, trained: dict, tmp_path: Path) -> None:
    cfg, run = trained["a"]
    gt_path = Path(stack.dataset(cfg)["val"])
    gt = read_collection(gt_path)
    with composer():
        predict_cfg = compose_cell([*TINY, f"data.root={releases['a'].root}",
                                    f"paths.runs_dir={releases['work'] / 'runs'}",
                                    f"paths.cache_dir={releases['work'] / 'cache'}", "task=predict",
                                    "predict.split=val", "submission.country=DE"]).cfg
    TASKS["predict"](predict_cfg, [])
    model = run.trained_dir / "submissions" / "val-mask.pkl"
    rng = np.random.default_rng(0)
    noisy = {"method": "noisy GT", "e2e": True, "team": "t", "authors": ["a"], "e-mail": "e",
             "institution / company": "i", "country / region": "DE", "results": {key: {"predictions": {
                 "lane_centerline": [{"id": i, "points": (lane["points"] + rng.normal(0, 0.8, lane["points"].shape))
                                      .astype(np.float32), "confidence": float(rng.uniform(0.2, 1.0))}
                                     for i, lane in enumerate(frame["annotation"]["lane_centerline"])],
                 "traffic_element": [],
                 "topology_lclc": np.clip(frame["annotation"]["topology_lclc"] + rng.uniform(0, 0.3, (n, n)), 0, 1),
                 "topology_lcte": np.zeros((n, 0))}}
                 for key, frame in gt.items()
                 for n in [len(frame["annotation"]["lane_centerline"])]}}
    write_submission(tmp_path / "noisy.pkl", noisy, gt_keys=gt)
    for path in (model, tmp_path / "noisy.pkl"):
        theirs = devkit_score(gt_path, path)
        ours = evaluate(gt, load_submission(path, gt_keys=gt), topology="v1.1")
        for metric in ("DET_l", "TOP_ll", "DET_l_ch"):
            assert ours[metric] == pytest.approx(theirs[metric], abs=1e-6), (path.name, metric, ours, theirs)
    assert theirs["DET_l"] > 0.3  # the noisy GT is scored, not a trivial zero


def test_one_segment_per_part_trains_evaluates_and_predicts_leaving_out_what_it_cannot_give(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The smallest release (one train, one val, one test segment) runs the whole train -> eval -> predict path
    with the recipe's baselines: the constant one needs 2 training segments, so it is left out of the record with
    its reason, which the printed table shows; the empty and retrieval ones are scored as usual. A submission that
    fails the devkit's check does not cost the other output types theirs."""
    release = build_release(tmp_path / "release", segments={"train": ["00492"], "val": ["10000"], "test": ["20000"]},
                            seed=2)
    common = [*(o for o in TINY if not o.startswith("baselines.")), f"data.root={release.root}",
              f"paths.runs_dir={tmp_path / 'runs'}", f"paths.cache_dir={tmp_path / 'cache'}"]
    with composer():
        cfg = compose_cell(common).cfg
        predict_cfg = compose_cell([*common, "task=predict", "predict.split=test", "submission.country=DE"]).cfg
    assert list(cfg.baselines.types) == ["empty", "constant", "retrieval"]
    run = TASKS["train"](cfg, [])
    assert run.action == "trained" and run.record_path.is_file()
    record = read_record(run.record_path.parent)
    assert list(record.metrics) == ["bezier", "mask", "fusion", "empty", "retrieval"]
    left_out = left_out_baselines(record.extra)
    assert list(left_out) == ["constant"] and "at least 2 segments" in left_out["constant"]
    printed = results_table(record.metrics, left_out)
    assert "constant (baseline): left out, the constant baseline needs training frames of at least 2" in printed
    TASKS["predict"](predict_cfg, [])
    files = {output: run.trained_dir / "submissions" / f"test-{output}.pkl" for output in ("bezier", "mask", "fusion")}
    for path in files.values():
        submission = load_submission(path)
        assert {key[:2] for key in submission["results"]} == {("test", "20000")} and len(submission["results"]) == 2
        path.unlink()
    meta = tasks.submission_meta_from
    monkeypatch.setattr(tasks, "submission_meta_from", lambda cfg, output: meta(cfg, output) | (
        {"country / region": "Atlantis"} if output == "bezier" else {}))
    with pytest.raises(SubmissionFormatError, match=r"1 of 3 submissions failed .*bezier: .*Atlantis"):
        TASKS["predict"](predict_cfg, [])
    assert not files["bezier"].exists() and files["mask"].is_file() and files["fusion"].is_file()
