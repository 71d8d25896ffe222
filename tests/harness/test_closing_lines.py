"""The last lines of a predict job and of a DDP rank > 0, from the task results they return (the train, eval and
prepare lines are asserted on real jobs: ``test_sweeps.py`` on the toy pipeline, ``tests/test_run_stack.py`` on
topomask's own stack)."""

from __future__ import annotations

from pathlib import Path

import pytest

from topomask.harness.tasks import TaskResult
from topomask.run import closing_lines


def test_predict_names_the_submissions_folder_and_the_runs_viz_command(tmp_path: Path,
                                                                      monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    trained = tmp_path / "runs" / "train" / "0123abcd"
    lines = closing_lines("predict", TaskResult("predicted", trained / "submissions", None, trained), tmp_path)
    assert lines == [
        "[topomask] predicted: submissions in runs/train/0123abcd/submissions",
        "[topomask] pictures: python -m topomask.viz runs/train/0123abcd   (frame 0 of the mask output into "
        "reports/figures/; --help for others)",
    ]


def test_paths_outside_the_working_folder_stay_absolute_and_are_quoted(tmp_path: Path,
                                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / "here").mkdir()
    monkeypatch.chdir(tmp_path / "here")
    trained = tmp_path / "my runs" / "train" / "0123abcd"
    _, viz = closing_lines("predict", TaskResult("predicted", trained / "submissions", None, trained), tmp_path)
    assert f"python -m topomask.viz '{trained}'   (" in viz


def test_a_rank_above_zero_says_it_wrote_nothing(tmp_path: Path) -> None:
    job = tmp_path / "runs" / "train" / "0123abcd"
    result = TaskResult("trained (rank > 0: no record)", job, None, job)
    assert closing_lines("train", result, tmp_path) == ["[topomask] trained (rank > 0: no record)"]
