"""DET_t, TOP_lt and OLS from the evaluator into records and tables (docs/traffic-elements.md), and the S7 table.

Records here hold what the eval job stores (``tasks._scalars`` of ``stack.evaluate``), computed by the real
evaluator on the committed traffic-element case ``tests/fixtures/olv2-te/te_mixed`` and on the same case with
its traffic elements removed: the TE metrics reach the tables when the GT has traffic elements and are absent,
with no empty column, when it has none.
"""

from __future__ import annotations

import pickle
from pathlib import Path

import pytest

import topomask.report as report
from topomask.harness import stack
from topomask.harness.records import RunRecord, write_record
from topomask.harness.render import to_latex, to_markdown
from topomask.harness.status import cell_record_dir
from topomask.harness.summary import results_table
from topomask.harness.sweeps import Cell, sweep_cells, sweep_file
from topomask.harness.tables import TableSpec, absent_metrics, aggregate, collect, expected_values, pivot
from topomask.harness.tasks import _scalars

CASE = Path(__file__).resolve().parents[1] / "fixtures" / "olv2-te" / "te_mixed"
TE_METRICS = ("DET_t", "TOP_lt", "OLS")
S7_METRICS = ["DET_l", "DET_t", "TOP_ll", "TOP_lt", "OLS"]


def _case(with_traffic_elements: bool) -> tuple[dict, dict]:
    gt = pickle.loads((CASE / "gt.pkl").read_bytes())
    pred = pickle.loads((CASE / "pred.pkl").read_bytes())
    if not with_traffic_elements:
        for frame in gt.values():
            ann = frame["annotation"]
            ann["traffic_element"] = []
            ann["topology_lcte"] = ann["topology_lcte"][:, :0]
        for frame in pred["results"].values():
            p = frame["predictions"]
            p["traffic_element"] = []
            p["topology_lcte"] = p["topology_lcte"][:, :0]
    return gt, pred


def _record_metrics(with_traffic_elements: bool, shift: float = 0.0) -> dict:
    """``metrics[output_type][mode][metric]`` as an eval record holds them; ``fusion`` = ``mask`` + ``shift``."""
    gt, pred = _case(with_traffic_elements)
    out: dict = {}
    for mode in ("v1.1", "remapped"):
        scores = _scalars(stack.evaluate(gt, pred, topology=mode))
        out.setdefault("mask", {})[mode] = scores
        out.setdefault("fusion", {})[mode] = {k: v + shift for k, v in scores.items()}
    return out


def _write_records(cells: list[Cell], metrics: dict) -> None:
    for cell in cells:
        job = cell_record_dir(cell)
        write_record(job, RunRecord(kind="eval", config_hash=job.name, config={}, seed=int(cell.cfg.seed), git={},
                                    metrics=metrics, timings_s={}, hardware={}))


def _table(cells: list[Cell]) -> tuple[TableSpec, object, object, list[str]]:
    spec = TableSpec(name="te", caption="TE", rows=("output_type",), columns=("metric",),
                     where={"output_type": ["mask", "fusion"], "topology": "v1.1", "metric": S7_METRICS},
                     order={"metric": S7_METRICS})
    tidy, missing = collect(spec, cells)
    assert not missing
    mean, std = pivot(spec, aggregate(spec, tidy), expected_values(spec, cells))
    return spec, mean, std, absent_metrics(spec, tidy)


def test_te_metrics_flow_into_records_and_tables(toy_runs: Path) -> None:
    metrics = _record_metrics(with_traffic_elements=True)
    assert set(TE_METRICS) <= set(metrics["mask"]["v1.1"])
    cells = sweep_cells("near_split_comparison")
    _write_records(cells, metrics)
    spec, mean, std, absent = _table(cells)
    assert list(mean.columns) == S7_METRICS and absent == []
    for metric in S7_METRICS:
        assert mean.at["mask", metric] == pytest.approx(100 * metrics["mask"]["v1.1"][metric])
    assert 0 < mean.at["mask", "DET_t"] < 100 and 0 < mean.at["mask", "TOP_lt"] < 100
    assert "DET\\textsubscript{t}" in to_latex(spec, mean, std)
    printed = results_table(metrics).splitlines()[0].split()
    assert {"DET_t", "TOP_lt", "OLS"} <= set(printed)


def test_lane_only_records_have_no_te_columns(toy_runs: Path) -> None:
    metrics = _record_metrics(with_traffic_elements=False)
    assert not set(TE_METRICS) & set(metrics["mask"]["v1.1"])
    cells = sweep_cells("near_split_comparison")
    _write_records(cells, metrics)
    spec, mean, std, absent = _table(cells)
    assert list(mean.columns) == ["DET_l", "TOP_ll"] and absent == list(TE_METRICS)
    markdown = to_markdown(spec, mean, std)
    assert "DET_t" not in markdown and "OLS" not in markdown and "| -- " not in markdown
    printed = results_table(metrics).splitlines()[0].split()
    assert not {"DET_t", "TOP_lt", "OLS"} & set(printed)


def test_the_s7_spec_quotes_every_paper_row() -> None:
    """The 14 rows of the paper's Table S7 (12 peers, TopoMaskV3 (M) / (F)) as quoted rows over the five
    metrics, in V1.1 (the paper's SOTA tables are unremapped) on the Original split with te=on."""
    sweep = sweep_file("original_sota")
    spec = TableSpec.from_config(sweep.report, source="sweeps/original_sota.yaml")
    assert spec.paper_label == "tab: sota_camera_only_subsetA"
    assert spec.where["topology"] == "v1.1" and list(spec.where["metric"]) == S7_METRICS
    assert len(spec.quoted) == 14 and all(set(q["values"]) == set(S7_METRICS) for q in spec.quoted)
    assert spec.quoted[-1] == {"label": "TopoMaskV3 (F) (paper)",
                               "values": {"DET_l": 35.5, "DET_t": 53.4, "TOP_ll": 25.9, "TOP_lt": 36.7, "OLS": 50.1}}
    params = dict(sweep.hydra.sweeper.params)
    assert params == {"sensor": "camera", "split": "original", "te": "on"}


def test_report_renders_s7_with_quoted_and_measured_rows(toy_runs: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "reports"
    assert report.main(["sweeps=original_sota", "--out", str(out), "--figures", "0"]) == 1
    assert "1 of 1 cells have no record" in capsys.readouterr().err
    cells = sweep_cells("original_sota")
    assert [c.cfg.te.enabled for c in cells] == [True] and cells[0].cfg.split.name == "original"
    metrics = _record_metrics(with_traffic_elements=True, shift=0.01)
    _write_records(cells, metrics)
    assert report.main(["sweeps=original_sota", "--out", str(out), "--figures", "0"]) == 0
    md = (out / "original_sota.md").read_text()
    measured = next(line for line in md.splitlines() if line.startswith("| TopoMaskV3 (F) (ours)"))
    assert f"{100 * metrics['fusion']['v1.1']['DET_t']:.1f}" in measured
    assert "| TopoBDA † | 38.9 | 54.3 | 27.6 | 37.3 | 51.7 |" in md
    assert "quoted from the paper" in md
    tex = (out / "original_sota.tex").read_text()
    assert "TopoBDA\\textsuperscript{\\dag}" in tex and "TOP\\textsubscript{lt}" in tex


def test_report_names_te_columns_no_record_has(toy_runs: Path, tmp_path: Path, capsys) -> None:
    """S7 over records without TE metrics (GT without traffic elements): the quoted rows keep their columns, the
    measured cells there are missing, and the report says so."""
    _write_records(sweep_cells("original_sota"), _record_metrics(with_traffic_elements=False))
    out = tmp_path / "reports"
    assert report.main(["sweeps=original_sota", "--out", str(out), "--figures", "0"]) == 0
    err = capsys.readouterr().err
    assert "no record has DET_t, TOP_lt, OLS" in err and "DET_t shown as -- beside the quoted values" in err
    lines = (out / "original_sota.md").read_text().splitlines()
    assert lines[2] == "| Method | DET_l | DET_t | TOP_ll | TOP_lt | OLS |"
    measured = next(line for line in lines if line.startswith("| TopoMaskV3 (M) (ours)")).split(" | ")
    assert measured[2] == "--" and measured[4] == "--" and measured[5] == "-- |"
    assert "| STSU † | 12.7 | 43.0 | 2.9 | 19.8 | 29.3 |" in lines
