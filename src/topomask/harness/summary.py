"""The short results table printed after a train / eval job."""

from __future__ import annotations

from typing import Any

import pandas as pd

from topomask.baselines import BASELINE_TYPES

PRINTED_METRICS = ("DET_l", "DET_l_ch", "TOP_ll", "OLS_l", "DET_t", "TOP_lt", "OLS", "IoU_lane")
ALL_MODES = "all modes"


def left_out_baselines(extra: dict[str, Any]) -> dict[str, str]:
    """``{baseline: reason}`` of the baselines an eval record left out (its ``extra["baselines"]`` facts)."""
    facts = extra.get("baselines") or {}
    return {name: str(f["unavailable"]) for name, f in facts.items() if isinstance(f, dict) and "unavailable" in f}


def results_table(metrics: dict[str, dict[str, dict[str, Any]]], left_out: dict[str, str] | None = None) -> str:
    """Rows: output type x topology mode, the learned outputs first, then the baselines (empty, constant,
    retrieval: :mod:`topomask.baselines`, scored on the same val frames); columns: DET_l, DET_l_ch,
    TOP_ll, OLS_l, then DET_t, TOP_lt, OLS and the lane-raster IoU ``IoU_lane`` where the record has them (the
    evaluator gives the first three only on GT with traffic elements) (x100, 1 decimal). A baseline whose printed
    metrics are equal in every topology mode gets one row, topology ``all modes``. Records without
    baselines show the learned rows only; each baseline in ``left_out`` (:func:`left_out_baselines`) gets a line
    under the table with the reason the data could not give it."""
    table = _metrics_table(metrics)
    notes = [f"{name} (baseline): left out, {reason}" for name, reason in (left_out or {}).items()]
    return "\n".join([table, *notes])


def _metrics_table(metrics: dict[str, dict[str, dict[str, Any]]]) -> str:
    learned = [o for o in metrics if o not in BASELINE_TYPES]
    baselines = [o for o in BASELINE_TYPES if o in metrics]
    rows = []
    for output_type in learned + baselines:
        printed = {mode: {m: values[m] for m in PRINTED_METRICS if m in values}
                   for mode, values in metrics[output_type].items()}
        first = next(iter(printed.values()), None)
        if output_type in baselines and len(printed) > 1 and all(v == first for v in printed.values()):
            printed = {ALL_MODES: first}  # one row where every topology mode scores alike
        label = f"{output_type} (baseline)" if output_type in baselines else output_type
        rows += [{"output": label, "topology": mode} | values for mode, values in printed.items()]
    if not rows:
        return "(no metrics)"
    frame = pd.DataFrame(rows).set_index(["output", "topology"])
    frame = frame[[m for m in PRINTED_METRICS if m in frame.columns]]
    return (frame.astype(float) * 100).round(1).to_string(float_format=lambda v: f"{v:.1f}")
