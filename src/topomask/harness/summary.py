"""The short results table printed after a train / eval job."""

from __future__ import annotations

from typing import Any

import pandas as pd

PRINTED_METRICS = ("DET_l", "DET_l_ch", "TOP_ll", "OLS_l")


def results_table(metrics: dict[str, dict[str, dict[str, Any]]]) -> str:
    """Rows: output type x topology mode; columns: DET_l, DET_l_ch, TOP_ll, OLS_l (x100, 1 decimal)."""
    rows = []
    for output_type, modes in metrics.items():
        for mode, values in modes.items():
            rows.append({"output": output_type, "topology": mode} | {m: values.get(m) for m in PRINTED_METRICS})
    if not rows:
        return "(no metrics)"
    frame = pd.DataFrame(rows).set_index(["output", "topology"])
    return (frame.astype(float) * 100).round(1).to_string(float_format=lambda v: f"{v:.1f}")
