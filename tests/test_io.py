"""topomask.io.load_pickle: the pickle, loaded with the garbage collector paused and its state restored."""

from __future__ import annotations

import gc
import io
import pickle
from pathlib import Path

import numpy as np
import pytest

from topomask.io import load_pickle, write_pickle_atomic


def _collection(frames: int) -> dict:
    return {("val", f"{k:05d}", str(k)): {"annotation": {"lane_centerline": [
        {"id": i, "points": np.full((11, 3), i, np.float32)} for i in range(40)]}} for k in range(frames)}


@pytest.mark.parametrize("enabled", [True, False])
def test_load_pickle_returns_the_object_and_restores_the_collector(tmp_path: Path, enabled: bool) -> None:
    original = _collection(30)
    path = write_pickle_atomic(tmp_path / "c.pkl", original)
    was = gc.isenabled()
    (gc.enable if enabled else gc.disable)()
    started: list[str] = []

    def record(phase: str, info: dict) -> None:
        if phase == "start":
            started.append(phase)

    gc.callbacks.append(record)
    try:
        with path.open("rb") as fh:
            gc.collect()
            started.clear()
            loaded = load_pickle(fh)
            during = len(started)  # 1,200+ dicts: a collection every 700 of them unless paused
        assert during == 0
        assert gc.isenabled() is enabled
    finally:
        gc.callbacks.remove(record)
        (gc.enable if was else gc.disable)()
    assert loaded.keys() == original.keys()
    for key in original:
        for a, b in zip(loaded[key]["annotation"]["lane_centerline"], original[key]["annotation"]["lane_centerline"]):
            assert a["id"] == b["id"] and np.array_equal(a["points"], b["points"])


def test_load_pickle_restores_the_collector_when_the_pickle_is_corrupt() -> None:
    assert gc.isenabled()
    with pytest.raises((pickle.UnpicklingError, EOFError, ValueError, KeyError)):
        load_pickle(io.BytesIO(pickle.dumps(_collection(2))[:-40] + b"\x00" * 40))
    assert gc.isenabled()
