"""Reports from a fixture record set: golden LaTeX, pdflatex compile, seeds, missing cells."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pandas as pd
import pytest
from toy_cli import HERE, toy_env

import topomask.report as report
from topomask.harness.records import RunRecord, write_record
from topomask.harness.status import cell_record_dir
from topomask.harness.sweeps import Cell, sweep_cells
from topomask.harness.tables import MissingCellsError

GOLDEN = Path(__file__).resolve().parent / "golden"
OUTPUT_BASE = {"bezier": 0.434, "mask": 0.408, "fusion": 0.425}
SPLIT_DROP = {"original": 0.0, "near": 0.156, "farA": 0.212, "farB": 0.225, "farC": 0.156}
MODE_FACTOR = {"v1.1": 0.5, "remapped": 1.0, "fixed": 1.1}
METRIC_SHIFT = {"DET_l": -0.02, "DET_l_ch": 0.03, "TOP_ll": -0.1, "OLS_l": 0.0}
# Baselines in every record (fractions); tables leave them out unless asked (the goldens have none).
BASELINE_BASE = {"empty": 0.0, "constant": 0.011, "retrieval": 0.575}


def _metrics(cell: Cell) -> dict:
    """Deterministic fixture metrics from the cell's fields (fractions, as the evaluator gives)."""
    seed_shift = 0.004 * int(cell.cfg.seed)
    out: dict = {}
    for output_type, base in OUTPUT_BASE.items():
        for mode, factor in MODE_FACTOR.items():
            out.setdefault(output_type, {})[mode] = {
                metric: (base - SPLIT_DROP[cell.cfg.split.name] + shift) * (factor if metric == "TOP_ll" else 1.0)
                + seed_shift
                for metric, shift in METRIC_SHIFT.items()
            }
    for name, base in BASELINE_BASE.items():
        value = base * (1.0 if cell.cfg.split.name in ("original", "near") else 0.1)
        out[name] = {mode: dict.fromkeys(METRIC_SHIFT, value) for mode in MODE_FACTOR}
    return out


def _write_fixture(cells: list[Cell]) -> None:
    for cell in cells:
        job = cell_record_dir(cell)
        record = RunRecord(kind="eval", config_hash=job.name, config={}, seed=int(cell.cfg.seed), git={},
                           metrics=_metrics(cell), timings_s={}, hardware={})
        write_record(job, record)


def _toy_environment(patch: pytest.MonkeyPatch, root: Path) -> None:
    for key, value in toy_env(root).items():
        patch.setenv(key, value)
    patch.syspath_prepend(str(HERE))
    patch.chdir(root)


@pytest.fixture(scope="module")
def fixture_records(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder whose ``runs/`` holds the fixture records and ``reports/`` the tables made from them. Made once per
    module (and xdist worker): the tests only read both."""
    root = tmp_path_factory.mktemp("fixture_records")
    with pytest.MonkeyPatch.context() as patch:
        _toy_environment(patch, root)
        _write_fixture(sweep_cells("split_wise", ["seed=0,1"]))
        _write_fixture(sweep_cells("metric_modes"))
        out = root / "reports"
        assert report.main(["sweeps=split_wise", "seed=0,1", "--out", str(out)]) == 0
        assert report.main(["sweeps=metric_modes", "--out", str(out)]) == 0
    return root


@pytest.fixture
def fixture_reports(fixture_records: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """The tables of :func:`fixture_records`, in a toy environment whose run folders are the fixture's."""
    _toy_environment(monkeypatch, fixture_records)
    return fixture_records / "reports"


@pytest.mark.parametrize("table", ["split_wise", "metric_modes"])
def test_latex_matches_the_golden_file(fixture_reports: Path, table: str) -> None:
    assert (fixture_reports / f"{table}.tex").read_text() == (GOLDEN / f"{table}.tex").read_text()


def test_split_wise_highlights_and_seed_aggregation(fixture_reports: Path) -> None:
    tex = (fixture_reports / "split_wise.tex").read_text()
    # Bezier is best on every split (43.4 + 0.2 from the seed mean), Fusion second; ± std over 2 seeds.
    assert "\\textbf{43.6 $\\pm$ 0.3}" in tex and "\\underline{42.7 $\\pm$ 0.3}" in tex
    assert "\\toprule" in tex and "\\midrule" in tex and "\\bottomrule" in tex
    csv = pd.read_csv(fixture_reports / "split_wise.csv")
    assert set(csv["n"]) == {2} and len(csv) == 15
    md = (fixture_reports / "split_wise.md").read_text()
    assert "**43.6 ± 0.3**" in md and "<u>42.7 ± 0.3</u>" in md
    assert (fixture_reports / "split_wise.png").stat().st_size > 5000


def test_quoted_rows_are_marked_and_never_ranked(fixture_reports: Path) -> None:
    tex = (fixture_reports / "metric_modes.tex").read_text()
    assert "TopoNet\\textsuperscript{\\dag}" in tex
    md = (fixture_reports / "metric_modes.md").read_text()
    assert "TopoNet †" in md and "quoted from the paper" in md


@pytest.mark.skipif(shutil.which("pdflatex") is None, reason="pdflatex not installed (Debian: texlive-latex-base "
                    "texlive-latex-recommended); the LaTeX is still checked against the golden files")
def test_generated_tex_compiles_with_pdflatex(fixture_reports: Path, tmp_path: Path) -> None:
    for table in ("split_wise", "metric_modes"):
        doc = tmp_path / f"{table}_doc.tex"
        doc.write_text(
            "\\documentclass{article}\n\\usepackage{booktabs}\n\\begin{document}\n"
            f"\\input{{{fixture_reports / table}.tex}}\n\\end{{document}}\n"
        )
        proc = subprocess.run(
            ["pdflatex", "-interaction=nonstopmode", "-halt-on-error", doc.name],
            cwd=tmp_path, capture_output=True, text=True, timeout=120,
        )
        assert proc.returncode == 0, proc.stdout[-3000:]
        assert (tmp_path / f"{table}_doc.pdf").stat().st_size > 1000


def test_missing_cells_fail_unless_partial(toy_runs: Path, tmp_path: Path, capsys) -> None:
    cells = sweep_cells("split_wise")
    _write_fixture([c for c in cells if c.cfg.split.name != "farB"])
    out = tmp_path / "reports"
    with pytest.raises(MissingCellsError, match=r"(?s)1 of 5 cells have no record.*split=farB  missing"):
        report.build_table("split_wise", [], out, allow_partial=False)
    assert report.main(["sweeps=split_wise", "--out", str(out)]) == 1
    assert "split=farB" in capsys.readouterr().err
    report.build_table("split_wise", [], out, allow_partial=True)
    md = (out / "split_wise.md").read_text()
    assert "| Bezier | **43.4** | **27.8** | **22.2** | -- | **27.8** |" in md


def test_baselines_are_extra_rows_only_on_request(fixture_reports: Path, tmp_path: Path) -> None:
    assert "baseline" not in (fixture_reports / "split_wise.md").read_text().lower()
    out = tmp_path / "with_baselines"
    assert report.main(["sweeps=split_wise", "seed=0,1", "--baselines", "--out", str(out), "--figures", "0"]) == 0
    lines = (out / "split_wise.md").read_text().splitlines()
    rows = [line.split(" | ")[0].lstrip("| ") for line in lines if line.startswith("| ")]
    assert rows[-3:] == ["Empty (baseline)", "Constant (baseline)", "Retrieval (baseline)"]
    retrieval = next(line for line in lines if line.startswith("| Retrieval (baseline)"))
    assert "57.5 ± 0.0" in retrieval and "5.8 ± 0.0" in retrieval  # original vs the far splits (x0.1)
    # metric_modes filters output_type to mask / fusion: --baselines still adds them as rows
    assert report.main(["sweeps=metric_modes", "--baselines", "--out", str(out), "--figures", "0"]) == 0
    assert "Retrieval (baseline)" in (out / "metric_modes.md").read_text()


def test_counts_show_the_decimals_their_spec_asks_for() -> None:
    from topomask.harness.render import to_latex, to_markdown
    from topomask.harness.tables import TableSpec

    spec = TableSpec(name="t", caption="c", rows=("split",), columns=("metric",), scale={"n_val": 1.0},
                     decimals={"n_val": 0}, highlight={"best": None, "second": None})
    columns = pd.Index(["overlap_5m", "n_val"], name="metric")
    mean = pd.DataFrame([[36.16, 224.0]], index=pd.Index(["original"], name="split"), columns=columns)
    std = pd.DataFrame([[float("nan")] * 2], index=mean.index, columns=columns)
    assert "original & 36.2 & 224 \\\\" in to_latex(spec, mean, std)
    assert "| original | 36.2 | 224 |" in to_markdown(spec, mean, std)
