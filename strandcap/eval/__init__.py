"""Metrics (F1, strand consistency, root accuracy, count and length) and benchmark tables.

Never imports ``strandcap.stages``: the judge does not depend on the method it judges.
"""

from strandcap.eval.metrics import THRESHOLDS, Evaluation, ThresholdScore, evaluate, format_table

__all__ = ["THRESHOLDS", "Evaluation", "ThresholdScore", "evaluate", "format_table"]
