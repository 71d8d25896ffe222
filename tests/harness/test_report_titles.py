"""A report's title states the setting its cells ran in (read from their resolved configs, not from the paper's
caption), and a figure's title and legend fit inside the figure."""

from __future__ import annotations

from typing import Any

import matplotlib
import pytest
from omegaconf import OmegaConf

from topomask.harness.render import head_and_legend
from topomask.harness.sweeps import Cell, sweep_cells
from topomask.harness.tables import TableSpec, setting, title

matplotlib.use("Agg")
import matplotlib.pyplot as plt

SPEC = TableSpec(name="t", caption="OLS_l across splits (remapped TOP_ll)", rows=("output_type",), columns=("split",))


def _cell(task: str = "train", data: str = "synthetic", lidar: bool = True, x_m: float = 50.0,
          split: str = "original") -> Cell:
    cfg = OmegaConf.create({"task": task, "data": {"name": data}, "split": {"name": split},
                            "sensor": {"name": "any", "use_lidar": lidar}, "range": {"x_m": [-x_m, x_m]}})
    return Cell((), cfg, {})


def test_the_setting_is_what_every_cell_shares() -> None:
    cells = [_cell(split="original"), _cell(split="near")]
    assert setting(cells) == "synthetic world, camera + LiDAR, ±50 m"
    assert title(SPEC, cells) == "OLS_l across splits (remapped TOP_ll) — synthetic world, camera + LiDAR, ±50 m"
    mixed = [_cell(lidar=False, x_m=100.0, data="openlane_v2"), _cell(lidar=True, x_m=100.0, data="openlane_v2")]
    assert setting(mixed) == "OpenLane-V2, ±100 m, original split"  # the sensor varies: a table axis


def test_split_statistics_state_their_data_only() -> None:
    assert setting([_cell(task="prepare", split=s) for s in ("original", "near")]) == "synthetic world"
    assert title(SPEC, []) == SPEC.caption


def test_split_wise_is_titled_by_the_sensor_its_cells_ran_with() -> None:
    """The paper's split-wise table is camera-only and the sweep pins camera; the CPU findings ran it with
    sensor=camera_lidar, and the title says so."""
    spec = TableSpec(name="split_wise", caption="c", rows=("output_type",), columns=("split",))
    assert title(spec, sweep_cells("split_wise", ["split=near"])) == "c — synthetic world, camera, ±50 m, near split"
    findings = sweep_cells("split_wise", ["sensor=camera_lidar", "split=original,near", "+scale=cpu"])
    assert title(spec, findings) == "c — synthetic world, camera + LiDAR, ±50 m"


def _inside(artist: Any, fig: Any) -> Any:
    box = artist.get_window_extent(fig.canvas.get_renderer()).transformed(fig.transFigure.inverted())
    assert box.x0 >= 0.0 and box.x1 <= 1.0 and box.y0 >= 0.0 and box.y1 <= 1.0, box
    return box


@pytest.mark.parametrize("width", [4.0, 5.3, 9.0])
def test_title_and_legend_fit_inside_the_figure(width: float) -> None:
    """Six legend entries of the split-wise figure (three baselines among them) and a long title, on figures as
    narrow as the report's: the old fixed five-column legend cut "Retrieval (baseline)" at the right edge."""
    labels = ["Bezier", "Mask", "Fusion", "Empty (baseline)", "Constant (baseline)", "Retrieval (baseline)"]
    fig, ax = plt.subplots(figsize=(width, 3.5))
    for i, label in enumerate(labels):
        ax.bar([i], [1.0], label=label)
    handles, names = ax.get_legend_handles_labels()
    heading, legend = head_and_legend(fig, "OLS_l generalisation across geographic splits (remapped TOP_ll) — "
                                      "synthetic world, camera + LiDAR, ±50 m", handles, names)
    fig.canvas.draw()
    top, middle = _inside(heading, fig), _inside(legend, fig)
    axes = ax.get_tightbbox(fig.canvas.get_renderer()).transformed(fig.transFigure.inverted())
    assert axes.y1 <= middle.y0 <= middle.y1 <= top.y0, (axes, middle, top)
    assert len(legend.get_texts()) == len(labels)
    plt.close(fig)
