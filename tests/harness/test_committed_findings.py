"""The committed ``reports/cpu/`` regenerates byte for byte from its own ``manifest.json`` in a checkout without run
folders (docs/harness.md, "Scales and findings": regenerating from the same records gives the same bytes):
``findings --restore`` writes the records the manifest holds, ``report --findings`` rewrites every table,
``FINDINGS.md`` and the manifest, and the text files are the committed bytes. This also catches a report renderer
changed without regenerating the committed report.

PNGs are compared for presence only: their bytes depend on the installed matplotlib, which ``pyproject.toml`` does not
pin."""

from __future__ import annotations

from pathlib import Path

import pytest

import topomask.findings as findings_cli
import topomask.report as report

REPO = Path(__file__).resolve().parents[2]
FINDINGS_FILE = "conf/findings/cpu.yaml"  # relative, as the committed files name it
COMMITTED = REPO / "reports" / "cpu"


@pytest.mark.slow
def test_the_committed_cpu_report_regenerates_from_its_manifest(tmp_path: Path, monkeypatch: pytest.MonkeyPatch
                                                                ) -> None:
    assert (COMMITTED / "manifest.json").is_file(), f"{COMMITTED}/manifest.json is committed with the findings"
    monkeypatch.chdir(REPO)
    monkeypatch.setenv("TOPOMASK_RUNS", str(tmp_path / "runs"))
    monkeypatch.setenv("TOPOMASK_CACHE", str(tmp_path / "cache"))
    assert findings_cli.main([FINDINGS_FILE, "--restore", str(COMMITTED / "manifest.json")]) == 0
    out = tmp_path / "reports"
    assert report.main(["--findings", FINDINGS_FILE, "--out", str(out)]) == 0
    committed = sorted(p.name for p in COMMITTED.iterdir() if p.is_file())
    regenerated = sorted(p.name for p in out.iterdir() if p.is_file())
    assert regenerated == committed
    texts = [name for name in committed if not name.endswith(".png")]
    assert len(texts) > 2 and "FINDINGS.md" in texts and "manifest.json" in texts
    changed = [name for name in texts if (out / name).read_bytes() != (COMMITTED / name).read_bytes()]
    assert not changed, f"regenerated from {COMMITTED}/manifest.json, these differ from the committed files: {changed}"
