"""Metrics (F1, strand consistency, root accuracy, count and length), where SC is lost, hair
traced twice, and benchmark tables.

Never imports ``strandcap.stages``: the judge does not depend on the method it judges.
"""

from strandcap.eval.breakdown import (
    LOSS_STATES,
    SCBreakdown,
    format_breakdown,
    sc_breakdown,
    sc_loss_points,
)
from strandcap.eval.by_region import evaluate_by_region
from strandcap.eval.doubling import Doubling, doubling, doubling_radius
from strandcap.eval.metrics import THRESHOLDS, Evaluation, ThresholdScore, evaluate, format_table

__all__ = [
    "LOSS_STATES",
    "THRESHOLDS",
    "Doubling",
    "Evaluation",
    "SCBreakdown",
    "ThresholdScore",
    "doubling",
    "doubling_radius",
    "evaluate",
    "evaluate_by_region",
    "format_breakdown",
    "format_table",
    "sc_breakdown",
    "sc_loss_points",
]
