"""OpenLane-V2 metrics, identical to the official devkit (V1.1) and much faster.

Public API::

    from topomask.metrics import evaluate, evaluate_modes
    metrics = evaluate("gt.pkl", "pred.pkl", topology="v1.1")       # or dicts in memory
    by_mode = evaluate_modes(gt, pred, ("v1.1", "remapped", "fixed"))

Metrics (their rules and edge cases: ``docs/reference/openlane-v2-metrics.md``): ``DET_l`` (relaxed Fréchet AP
at 1/2/3 m), ``DET_l_ch`` (relaxed Chamfer AP at 0.5/1.0/1.5 m), ``TOP_ll`` (in the chosen topology mode),
``OLS_l = (DET_l + DET_l_ch + sqrt(TOP_ll)) / 3``, and with traffic elements in the GT ``DET_t``,
``TOP_lt``, ``OLS``.
"""

from topomask.metrics.evaluator import (
    CHAMFER_THRESHOLDS,
    FRECHET_THRESHOLDS,
    evaluate,
    evaluate_frame,
    evaluate_modes,
)
from topomask.metrics.schema import EvaluationInputError
from topomask.metrics.submission_check import (
    SubmissionFormatError,
    check_submission,
    load_submission,
    write_submission,
)
from topomask.metrics.topology import TOPOLOGY_MODES

__all__ = [
    "CHAMFER_THRESHOLDS",
    "FRECHET_THRESHOLDS",
    "TOPOLOGY_MODES",
    "EvaluationInputError",
    "SubmissionFormatError",
    "check_submission",
    "evaluate",
    "evaluate_frame",
    "evaluate_modes",
    "load_submission",
    "write_submission",
]
