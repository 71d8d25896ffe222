"""The raw-output cache (:mod:`topomask.harness.raw_cache`): sparse frames that decode as the dense ones, streamed
to disk and read one frame at a time, a paper-shape frame within 2 MiB, and files that fail clearly."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
import tracemalloc
from pathlib import Path

import lightning.pytorch as pl
import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from omegaconf import OmegaConf

from topomask.harness import raw_cache
from topomask.harness.tasks import cache_min_prob
from topomask.lit.predictions import decode_options, frame_predictions
from topomask.raster.grid import BevGrid

BENCHMARK = Path(__file__).resolve().parents[2] / "benchmarks" / "raw_cache_budget.py"
GRID = BevGrid(x_min=-20.0, x_max=20.0, y_min=-12.0, y_max=12.0, resolution=1.0)


def _benchmark():
    spec = importlib.util.spec_from_file_location("raw_cache_budget", BENCHMARK)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def blob_frame(seed: int, n_queries: int = 6, grid: BevGrid = GRID) -> dict[str, np.ndarray]:
    """Raw outputs whose masks are a lane plus stray blobs (rows with several runs of pixels, so the
    single-proposal decoder's mean cell falls between them), probabilities spread over (0, 1)."""
    rng = np.random.default_rng(seed)
    h, w = grid.height, grid.width
    masks = _benchmark().lane_masks(rng, n_queries, h, w, coverage=0.15)
    blobs = rng.uniform(0, 1, (n_queries, h, w)) ** 8 * (rng.uniform(0, 1, (n_queries, h, w)) < 0.1)
    masks = np.maximum(masks, blobs).astype(np.float16)
    return {
        "scores": rng.uniform(0.3, 1, n_queries).astype(np.float32),
        "labels": rng.integers(0, 4, n_queries),
        "class_probs": rng.dirichlet(np.ones(5), n_queries).astype(np.float32),
        "query_index": np.arange(n_queries),
        "masks": masks,
        "offsets": rng.uniform(-0.5, 0.5, (n_queries, 2, h, w)).astype(np.float16),
        "heights": rng.uniform(0, 1, (n_queries, h, w)).astype(np.float16),
        "beziers": rng.uniform(0, 1, (n_queries, 4, 3)).astype(np.float32),
        "topology": rng.uniform(0, 1, (n_queries, n_queries)).astype(np.float32),
    }


def _decoded(frame: dict, tau: float, proposals: str, output: str) -> tuple[list[np.ndarray], np.ndarray]:
    options = decode_options({"tau": tau, "proposals": proposals})
    pred = frame_predictions(frame, GRID, output, *options)
    return [lane["points"] for lane in pred["lane_centerline"]], pred["topology_lclc"]


@settings(max_examples=12, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), tau=st.sampled_from([0.01, 0.05, 0.3, 0.5, 0.9, 0.95]),
       proposals=st.sampled_from(["multiple", "single", "none"]), output=st.sampled_from(["mask", "fusion"]))
def test_a_stored_frame_decodes_as_its_dense_outputs(seed: int, tau: float, proposals: str, output: str) -> None:
    dense = blob_frame(seed)
    stored = raw_cache.unpack_frame(raw_cache.pack_frame(dense, 0.01))
    kept = dense["masks"].astype(np.float64) >= 0.01
    assert np.array_equal(stored["masks"][kept], dense["masks"][kept]) and not stored["masks"][~kept].any()
    points, topology = _decoded(stored, tau, proposals, output)
    expected_points, expected_topology = _decoded(dense, tau, proposals, output)
    assert len(points) == len(expected_points) and np.array_equal(topology, expected_topology)
    assert all(np.array_equal(a, b) for a, b in zip(points, expected_points))


def test_single_proposal_cells_cover_the_means_between_blobs() -> None:
    """A row with pixels at columns 1-2 (p 0.9) and 9 (p 0.5): at τ 0.9 the decoder reads column 2 (mean 1.5,
    rounded up), at τ 0.5 column 4 (mean 4.0), which is no mask pixel; a left / right query reads columns, so the
    same row gives no extra cell."""
    prob = np.zeros((2, 3, 12))
    prob[:, 1, [1, 2]] = 0.9
    prob[:, 1, 9] = 0.5
    cells = raw_cache.single_proposal_cells(prob, prob >= 0.01, np.array([0, 2]))
    assert set(zip(*np.nonzero(cells[0]))) == {(1, 1), (1, 2), (1, 4)}
    assert set(zip(*np.nonzero(cells[1]))) == {(1, 1), (1, 2), (1, 9)}


def test_a_paper_shape_frame_is_at_most_2_mib_on_disk(tmp_path: Path) -> None:
    """Three frames at the paper preset's shapes (100 queries, 200 x 104) with 8.6 % of the query pixels at
    probability >= 0.01 (the most a trained CPU-recipe val frame covered): <= 2 MiB each on disk, against the dense
    16.6 MB."""
    bench = _benchmark()
    rng = np.random.default_rng(0)
    frames = {i: bench.paper_frame(rng, 100, BevGrid.paper(), 0.086) for i in range(3)}
    dense_bytes = sum(frame["masks"].nbytes + frame["offsets"].nbytes + frame["heights"].nbytes
                      for frame in frames.values()) / 3
    path = tmp_path / "paper.frames"
    cache = raw_cache.write_frames(path, frames)
    per_frame = path.stat().st_size / 3
    assert dense_bytes > 16e6 and per_frame <= 2 * 2**20, (per_frame, dense_bytes)
    assert np.array_equal(cache[1]["topology"], frames[1]["topology"])


def _streamed_peak_rss_mib(work: Path, frames: int) -> float:
    """Peak RSS (MiB) of the benchmark's streamed path, ``frames`` paper-shape frames written, re-read and decoded,
    in a process of its own (``ru_maxrss`` is a high-water mark)."""
    proc = subprocess.run([sys.executable, str(BENCHMARK), "--work", str(work), "--frames", str(frames),
                           "--only", "streamed"], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    line = next(x for x in proc.stdout.splitlines() if x.startswith(_benchmark().RESULT_TAG))
    result = json.loads(line.split(" ", 1)[1])
    assert result["frames"] == frames
    return float(result["peak_rss_mib"])


@pytest.mark.slow
def test_ten_thousand_paper_frames_fit_in_8_gib(tmp_path: Path) -> None:
    """The eval's working set at paper scale: the peak RSS of writing, re-reading and decoding 16 and 144 paper-shape
    frames (1.22 GiB both on 2026-12-24, 0.04 MiB a frame), extrapolated linearly to 10,000 (Subset A's val has about
    4,800, the geographic splits' about twice that), stays under 8 GiB. The dense in-memory cache grew 16 MiB a frame
    (151 GiB at 10,000)."""
    small, large = _streamed_peak_rss_mib(tmp_path, 16), _streamed_peak_rss_mib(tmp_path, 144)
    per_frame = max(0.0, (large - small) / (144 - 16))
    at_10k_gib = (large + per_frame * (10_000 - 144)) / 1024
    assert at_10k_gib <= 8.0, (small, large, per_frame)


def test_reading_the_cache_holds_one_frame_at_a_time(tmp_path: Path) -> None:
    """Iterating 40 frames allocates about one frame's dense arrays at a time (numpy reports its buffers to
    tracemalloc); materialising them all holds 40."""
    frames = {i: blob_frame(i, n_queries=20) for i in range(40)}
    one_frame = sum(v.nbytes for v in frames[0].values())
    cache = raw_cache.write_frames(tmp_path / "blobs.frames", frames)
    del frames
    tracemalloc.start()
    try:
        checksum = sum(float(cache[key]["masks"].astype(np.float32).sum()) for key in cache)
        _, streamed_peak = tracemalloc.get_traced_memory()
        tracemalloc.reset_peak()
        held = dict(cache)
        _, held_peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert checksum > 0 and len(held) == 40
    assert streamed_peak < 4 * one_frame < held_peak / 8, (streamed_peak, held_peak, one_frame)


class _FramesModule(pl.LightningModule):
    """predict_step returns ``{frame key: {"masks", "scores"}}`` tensors for a batch of integer keys."""

    def __init__(self) -> None:
        super().__init__()
        self.scale = torch.nn.Parameter(torch.ones(()))

    def predict_step(self, batch: torch.Tensor, batch_idx: int) -> dict:
        masks = torch.sigmoid(self.scale * torch.linspace(-6, 6, 48).reshape(1, 1, 6, 8)).repeat(len(batch), 2, 1, 1)
        return {int(k): {"masks": m.half(), "scores": torch.ones(2)} for k, m in zip(batch, masks)}


def test_prediction_streams_each_batch_into_the_file(tmp_path: Path) -> None:
    """``trainer.predict(return_predictions=False)`` with the callback: 10 frames in 3 batches land in the file."""
    loader = torch.utils.data.DataLoader(torch.arange(10), batch_size=4)

    def fill(writer: raw_cache.FrameWriter) -> None:
        trainer = pl.Trainer(accelerator="cpu", logger=False, enable_progress_bar=False, enable_model_summary=False,
                             callbacks=[raw_cache.CacheWriterCallback(writer)])
        assert trainer.predict(_FramesModule(), loader, return_predictions=False) is None

    cache, batches = raw_cache.load_or_compute(tmp_path / "run.frames", fill)
    assert batches == cache.batches == 3 and list(cache) == list(range(10))
    assert cache[7]["masks"].dtype == np.float16 and cache[7]["masks"].shape == (2, 6, 8)
    assert cache[7]["masks"].min() == 0.0  # sigmoid(-6) = 0.0025 < 0.01: not stored


def test_a_cache_that_kept_too_little_is_computed_again(tmp_path: Path) -> None:
    path = tmp_path / "frames.frames"
    calls: list[float] = []

    def fill(writer: raw_cache.FrameWriter) -> None:
        calls.append(writer.min_prob)
        writer.add_batch({0: blob_frame(0)})

    raw_cache.load_or_compute(path, fill, min_prob=0.5)
    assert raw_cache.load_or_compute(path, fill, min_prob=0.6)[1] == 0  # 0.5 serves 0.6
    cache, batches = raw_cache.load_or_compute(path, fill, min_prob=0.01)  # 0.5 cannot serve 0.01
    assert calls == [0.5, 0.01] and batches == 1 and cache.min_prob == 0.01


def test_the_cache_keeps_what_the_lowest_tau_needs() -> None:
    cfg = OmegaConf.create({"raw_cache": {"min_prob": 0.01}, "decode": {"tau": 0.95}})
    assert cache_min_prob(cfg) == 0.01
    cfg.decode.tau = 0.004
    assert cache_min_prob(cfg) == 0.004


def test_bad_frames_fail_and_leave_no_file(tmp_path: Path) -> None:
    path = tmp_path / "bad.frames"
    nan = blob_frame(1)
    nan["heights"][0, 3, 3] = np.nan
    with pytest.raises(ValueError, match=r"frame 'k2' field 'heights' contains NaN"):
        raw_cache.write_frames(path, {"k1": blob_frame(0), "k2": nan})
    wrong = blob_frame(2)
    wrong["offsets"] = wrong["offsets"][:, :1]
    with pytest.raises(ValueError, match=r"frame 'k3' field 'offsets' must have shape"):
        raw_cache.write_frames(path, {"k3": wrong})
    with pytest.raises(TypeError, match="predict_step must return"):
        raw_cache.write_cache(path, lambda writer: writer.add_batch([1, 2]))

    def twice(writer: raw_cache.FrameWriter) -> None:
        writer.add("k", blob_frame(0))
        writer.add("k", blob_frame(0))

    with pytest.raises(ValueError, match="frame 'k' returned twice"):
        raw_cache.write_cache(path, twice)
    assert list(tmp_path.iterdir()) == []  # atomic: neither the file nor a temporary one


def test_damaged_files_are_named_in_the_error(tmp_path: Path) -> None:
    good = tmp_path / "good.frames"
    raw_cache.write_frames(good, {0: blob_frame(0), 1: blob_frame(1)})
    data = good.read_bytes()
    truncated, foreign, footer = tmp_path / "truncated.frames", tmp_path / "foreign.frames", tmp_path / "footer.frames"
    truncated.write_bytes(data[: len(data) // 2])
    foreign.write_bytes(b"\x80\x05" + data[2:])
    offset = int.from_bytes(data[-24:-16], "little")
    footer.write_bytes(data[:offset] + b"garbage!" * 4 + data[-24:])
    with pytest.raises(raw_cache.RawCacheError, match=r"truncated\.frames: truncated raw-output cache"):
        raw_cache.RawCache(truncated)
    with pytest.raises(raw_cache.RawCacheError, match=r"foreign\.frames: not a raw-output cache"):
        raw_cache.RawCache(foreign)
    with pytest.raises(raw_cache.RawCacheError, match=r"footer\.frames: corrupt raw-output cache footer"):
        raw_cache.RawCache(footer)
