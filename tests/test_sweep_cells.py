"""Every cell of every sweep file (``sweeps/*.yaml``) on the real stack: the objects its config builds carry the
cell's switches, and one real job runs (``range=r100 sensor=camera_lidar``, one optimisation step).

Per cell, the expected switches come from the cell's own overrides and the presets' definitions in the paper
(below), never from the composed config; they are checked against what :mod:`topomask.harness.stack` builds:
the module (the decoder's cross-attention class, the matcher's Bezier cost, which heads exist, the BEV
encoder's LiDAR branch and grid extent, the traffic-element branch), the datamodule (representation, LiDAR input,
traffic-element inputs, split files, range of the GT) and the decoding options (eval-time ``decode.*`` cells).
Cells run on the tiny world with the smallest model preset (``model=tiny_recipe``); a module is built once per
distinct model config and a datamodule once per distinct data config.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch
from omegaconf import DictConfig, OmegaConf

from tests.e2e_stack import BASE, TrainedRun, path_overrides, session_root, trained_run
from topomask.harness import stack
from topomask.harness.hashing import digest
from topomask.harness.sweeps import Cell, sweep_cells, sweep_file
from topomask.harness.tasks import TASKS
from topomask.harness.validate import group_options
from topomask.lit.predictions import decode_options
from topomask.model.attention import BezierDeformableAttention, MaskedCrossAttention
from topomask.model.bev.presets import RING_CAMERAS

RANGES_M = {"r50": ((-50.0, 50.0), (-25.0, 25.0)), "r100": ((-100.0, 100.0), (-50.0, 50.0))}
"""Perception ranges (x forward, y lateral) in ego metres: OpenLane-V2's +-50 x +-25 m and the paper's long range."""
CROSS_ATTENTION = {"ma": MaskedCrossAttention, "bda": BezierDeformableAttention}
LINE_KEYS = {"centerline": "lane_centerline", "lane_divider": "lane_divider"}
POSTPROCESS = {"none": (0, False), "p2": (2, False), "p3": (3, False), "arc": (0, True), "p3_arc": (3, True),
               "p4_arc": (4, True)}
"""Supplementary post-processing table: polynomial degree of the path fit (0 = none), arc-length resampling."""
SHARED_CITIES = {"original": True, "near": True, "farA": False, "farB": False, "farC": False}
"""Paper Table dataset_splits: whether a split's val keyframes lie in cities that are also trained on."""
PROPOSALS = {"none": "none", "single": "single", "multiple": "multi"}
IGNORED = ("sweeps", "data", "model", "trainer.", "baselines.", "paths.")
"""Override keys that are the tests' own settings (``BASE``, paths), not a sweep's switches."""


@dataclass(frozen=True)
class Switches:
    """What a cell asks for. Defaults: TopoMaskV3 (BDA, ML1M, every head; all outputs) with the CPU recipe's
    camera + LiDAR on the original split at +-50 m, centerlines, the paper's decoding (tau 0.95, multiple
    proposals, P4+arc, offsets and heights used)."""

    attention: str = "bda"
    matcher: str = "ml1m"
    offset: bool = True
    height: bool = True
    bezier: bool = True
    outputs: tuple[str, ...] = ("bezier", "mask", "fusion")
    lidar: bool = True
    range: str = "r50"
    split: str = "original"
    representation: str = "centerline"
    tau: float = 0.95
    proposal: str = "multi"
    postprocess: tuple[int, bool] = (4, True)
    use_offset: bool = True
    use_height: bool = True
    task: str = "train"
    te: bool = False


PRESETS: dict[str, dict[str, Any]] = {
    # TopoBDA (supplementary LiDAR-gain and centerline vs divider tables): BDA, ML1M, Bezier only
    "arch=topobda": {"attention": "bda", "matcher": "ml1m", "offset": False, "height": False, "outputs": ("bezier",)},
    # the paper's mask-head enhancement rows: base mask head (MA + MM), + aux Bezier, + ML1M, + BDA
    "experiment=enh_base": {"attention": "ma", "matcher": "mm", "bezier": False, "outputs": ("mask",)},
    "experiment=enh_aux_bezier": {"attention": "ma", "matcher": "mm"},
    "experiment=enh_ml1m": {"attention": "ma", "matcher": "ml1m"},
    "experiment=enh_bda": {"attention": "bda", "matcher": "ml1m"},
}


def _flag(value: str) -> bool:
    """A boolean override value as Hydra's sweeper writes it (``true`` / ``False`` ...)."""
    if value.lower() not in ("true", "false"):
        raise ValueError(f"expected true or false, got {value!r}")
    return value.lower() == "true"


SETTERS: dict[str, Any] = {
    "sensor": lambda v: {"lidar": {"camera": False, "camera_lidar": True}[v]},
    "range": lambda v: {"range": v},
    "split": lambda v: {"split": v},
    "data.representation": lambda v: {"representation": v},
    "heads.offset": lambda v: {"offset": _flag(v)},
    "heads.height": lambda v: {"height": _flag(v)},
    "decode.tau": lambda v: {"tau": float(v)},
    "decode.proposals": lambda v: {"proposal": PROPOSALS[v]},
    "decode.postprocess": lambda v: {"postprocess": POSTPROCESS[v]},
    "decode.use_offset": lambda v: {"use_offset": _flag(v)},
    "decode.use_height": lambda v: {"use_height": _flag(v)},
    "te": lambda v: {"te": {"off": False, "on": True}[v]},
    "seed": lambda v: {},  # main_job's axis: the same module, data and decoding, another initialisation
}


def expected(cell: Cell, sweep: dict[str, Any]) -> Switches:
    """The switches of ``cell`` from its overrides (``sweep``: the raw sweep file's top level, for its ``task``)."""
    want = Switches(task=str(sweep.get("task", "train")))
    for override in cell.overrides:
        key, value = override.split("=", 1)
        if override in PRESETS:
            want = replace(want, **PRESETS[override])
        elif key in SETTERS:
            want = replace(want, **SETTERS[key](value))
        elif not key.startswith(IGNORED):
            raise AssertionError(f"{override!r}: a sweep switch this test does not know; add it to SETTERS")
    return want


def _key(cfg: DictConfig, *groups: str) -> str:
    return digest({g: OmegaConf.to_container(OmegaConf.select(cfg, g), resolve=True) for g in groups})


class Built:
    """Modules and datamodules built once per distinct config (model groups / data groups)."""

    def __init__(self) -> None:
        self.modules: dict[str, Any] = {}
        self.datamodules: dict[str, Any] = {}

    def module(self, cfg: DictConfig) -> Any:
        key = _key(cfg, "attention", "matcher", "heads", "sensor", "bev", "model", "te")
        if key not in self.modules:
            self.modules[key] = stack.module(cfg)
        return self.modules[key]

    def datamodule(self, cfg: DictConfig) -> Any:
        key = _key(cfg, "data", "split", "range", "sensor", "bev", "model.targets", "te")
        if key not in self.datamodules:
            datamodule = stack.datamodule(cfg)
            datamodule.setup("fit")
            self.datamodules[key] = datamodule
        return self.datamodules[key]


@pytest.fixture(scope="module")
def root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return session_root(tmp_path_factory)


@pytest.fixture(scope="module")
def built() -> Built:
    return Built()


def check_grid(grid: Any, range_name: str) -> None:
    """The BEV grid spans the range forward and covers it laterally (the column count may add up to 1 cell a side)."""
    (x_lo, x_hi), (y_lo, y_hi) = RANGES_M[range_name]
    assert (grid.x_min, grid.x_max) == (x_lo, x_hi), (range_name, grid)
    assert grid.y_min <= y_lo and grid.y_max >= y_hi and grid.y_max - y_hi <= grid.resolution, (range_name, grid)


def check_module(module: Any, want: Switches) -> None:
    decoder = module.decoder
    assert decoder.attention == want.attention
    assert {type(layer.cross_attn) for layer in decoder.decoder.layers} == {CROSS_ATTENTION[want.attention]}
    assert module.criterion.matcher.uses_bezier == (want.matcher == "ml1m")
    heads = decoder.decoder.heads
    assert (heads.offset_embed is not None, heads.height_embed is not None, heads.bezier_embed is not None) == \
        (want.offset, want.height, want.bezier)
    encoder = module.bev_encoder
    assert encoder.use_lidar == want.lidar and (encoder.lidar is not None) == want.lidar
    assert encoder.camera_names == tuple(RING_CAMERAS)
    check_grid(encoder.grid, want.range)
    assert (module.te_branch is not None) == want.te


def _segments(keys: list) -> set[str]:
    return {str(key[1]) for key in keys}


def _cities(dataset: Any) -> set[str]:
    return {str(frame["meta_data"]["city"]) for frame in dataset.frames.values()}


def check_datamodule(datamodule: Any, want: Switches, module: Any) -> None:
    val, train = datamodule.datasets["val"], datamodule.datasets["train"]
    val_path, train_path = Path(datamodule.sources["val"]), Path(datamodule.sources["train"])
    assert (val_path.name, train_path.name) == (f"data_dict_{want.split}_val.pkl", f"data_dict_{want.split}_train.pkl")
    assert val_path.parent.name == want.range
    split = json.loads((val_path.parent / f"data_dict_{want.split}.json").read_text())
    assert _segments(val.keys) == set(split["val"]) and _segments(train.keys) == set(split["train"])
    assert not _segments(val.keys) & _segments(train.keys)
    shared = _cities(val) <= _cities(train) if SHARED_CITIES[want.split] else not _cities(val) & _cities(train)
    assert shared, (want.split, _cities(val), _cities(train))
    assert val.grid == module.bev_encoder.grid
    assert val.line_key == LINE_KEYS[want.representation] and val.use_lidar == want.lidar
    sample = val[0]
    assert ("lidar" in sample) == want.lidar
    assert ("te_image" in sample) == ("te_targets" in sample) == want.te
    assert len(sample["targets"]) == len(val.frames[val.keys[0]]["annotation"][val.line_key])
    half_x = max((float(np.abs(np.asarray(line["points"])[:, 0]).max()) for key in val.keys
                  for line in val.frames[key]["annotation"][val.line_key]), default=0.0)
    assert half_x <= RANGES_M[want.range][0][1] + 1e-3
    if want.range == "r100":
        assert half_x > RANGES_M["r50"][0][1]  # the long range holds lanes the +-50 m GT cannot


def check_decode(cfg: DictConfig, want: Switches, module: Any) -> None:
    options, use_offset, use_height = decode_options(OmegaConf.to_container(cfg.decode, resolve=True))
    assert (options.tau, options.proposal_kind, (options.degree, options.arc)) == \
        (want.tau, want.proposal, want.postprocess)
    # what the mask path reads: a map the config asks for and the trained heads produce
    assert (use_offset and module.decoder.offset_head) == (want.use_offset and want.offset)
    assert (use_height and module.decoder.height_head) == (want.use_height and want.height)
    assert tuple(cfg.output.types) == want.outputs
    assert module.decoder.bezier_head or not {"bezier", "fusion"} & set(want.outputs)


@pytest.mark.parametrize("name", group_options("sweeps"))
def test_every_cell_builds_what_its_switches_say(name: str, root: Path, built: Built) -> None:
    sweep = OmegaConf.to_container(sweep_file(name))
    cells = sweep_cells(name, [*BASE, *path_overrides(root)])
    assert cells
    for cell in cells:
        want = expected(cell, sweep)
        module = built.module(cell.cfg)
        check_module(module, want)
        datamodule = built.datamodule(cell.cfg)
        check_datamodule(datamodule, want, module)
        check_decode(cell.cfg, want, module)
        assert cell.cfg.task == want.task
        if want.task == "prepare":
            stats = TASKS["prepare"](cell.cfg, list(cell.overrides)).record.metrics
            assert (stats["n_train"], stats["n_val"]) == (len(datamodule.datasets["train"]),
                                                          len(datamodule.datasets["val"]))


@pytest.mark.slow
def test_one_real_job_at_long_range_with_lidar(root: Path) -> None:
    run: TrainedRun = trained_run(root)
    record = run.record
    assert record.kind == "train" and record.steps == 1 and record.network_batches > 0
    assert record.config["range"]["name"] == "r100" and record.config["sensor"]["use_lidar"] is True
    for output in ("bezier", "mask", "fusion"):
        for mode, values in record.metrics[output].items():
            assert all(0.0 <= values[m] <= 1.0 for m in ("DET_l", "DET_l_ch", "TOP_ll", "OLS_l")), (output, mode)
    cfg = run.cell.cfg
    module = stack.module(cfg)
    check_module(module, Switches(lidar=True, range="r100"))
    state = torch.load(record.extra["checkpoint"], map_location="cpu", weights_only=True)["state_dict"]
    module.load_state_dict(state)
    module.eval()
    height, width = module.bev_encoder.grid.shape
    datamodule = stack.datamodule(cfg)
    datamodule.setup("validate")
    assert set(run.network_raw) == set(datamodule.datasets["val"].keys)
    frame = next(iter(run.network_raw.values()))
    queries = cfg.model.decoder.num_queries
    assert frame["masks"].shape == (queries, height, width) and frame["offsets"].shape == (queries, 2, height, width)
    assert frame["beziers"].shape == (queries, 4, 3) and frame["topology"].shape == (queries, queries)
    # the trained network reads the LiDAR sweep: the same sweep moved 3 m forward changes the prediction
    batch = next(iter(datamodule.predict_dataloader()))
    with torch.no_grad():
        seen = module(batch)["pred_masks"]
        batch["lidar"] = [points + torch.tensor([3.0, 0.0, 0.0, 0.0]) for points in batch["lidar"]]
        moved = module(batch)["pred_masks"]
    assert not torch.allclose(seen, moved)
