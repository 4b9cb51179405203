"""Scores per hair region of a groom that holds several (a full face), each at its region's
thresholds (paper Table 2 scores one region at a time).

The ground truth's strands are split by their ``region``; each region's strands are scored
against the predicted strands of its *family* (eyelash; eyebrow; beard, mustache and stubble),
since where beard meets mustache the two label the same hair either way: a beard hair rooted on
the mustache's faces is a mustache strand to a labelled mesh. Strands of unknown region count as
beard (as stages II and III treat unlabelled places).
"""

from __future__ import annotations

import numpy as np

from strandcap.core import HAIR_REGIONS, Strands
from strandcap.eval.metrics import Evaluation, evaluate

#: regions whose strands score one another
FAMILIES = {"eyelash": ("eyelash",), "eyebrow": ("eyebrow",)}
_BEARD_FAMILY = ("beard", "mustache", "stubble", "unknown")


def family_of(region: str) -> tuple[str, ...]:
    """The regions whose predicted strands score ``region``'s ground truth."""
    return FAMILIES.get(region, _BEARD_FAMILY)


def evaluate_by_region(pred: Strands, gt: Strands, thresholds=None) -> dict[str, Evaluation]:
    """``{region: Evaluation}`` for every region the ground truth holds (unknown counted as
    beard), in ``HAIR_REGIONS`` order: that region's GT strands against the predicted strands
    of its family, at the region's thresholds (or ``thresholds`` for all)."""
    return {
        region: evaluate(p, g, thresholds=thresholds, region=region)
        for region, p, g in _region_pairs(pred, gt)
    }


def _region_pairs(pred: Strands, gt: Strands):
    """``(region, its family's predicted strands, its GT strands)`` for every region the ground
    truth holds (unknown counted as beard), in ``HAIR_REGIONS`` order."""
    gt_names = np.array(gt.region_names, object)
    gt_names = np.where(gt_names == "unknown", "beard", gt_names)
    pred_names = np.array(pred.region_names, object)
    for region in HAIR_REGIONS[1:]:
        mine = gt_names == region
        if mine.any():
            theirs = np.isin(pred_names, family_of(region))
            yield region, pred[np.flatnonzero(theirs)], gt[np.flatnonzero(mine)]


def sc_loss_points_by_region(pred: Strands, gt: Strands) -> tuple[Strands, np.ndarray]:
    """:func:`strandcap.eval.sc_loss_points` of every region the ground truth holds, each
    against its family's predicted strands at its loosest threshold, as one groom: ``(gt's
    points as the evaluator counts them, region by region, state (P,) int8)``."""
    from strandcap.eval.breakdown import sc_loss_points
    from strandcap.eval.metrics import THRESHOLDS

    parts, states = [], []
    for region, p, g in _region_pairs(pred, gt):
        pts, state = sc_loss_points(p, g, *THRESHOLDS[region][-1])
        parts.append(pts)
        states.append(state)
    if not parts:
        return Strands.empty(), np.zeros(0, np.int8)
    return Strands.concatenate(parts), np.concatenate(states)
