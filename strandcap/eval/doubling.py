"""Doubled hair: how much of the ground truth is traced twice for the same hair.

The stacked share (:mod:`strandcap.eval.stacking`) counts the length of a groom lying on
another of its strands. On dense brows that cannot tell a hair traced twice from two touching
hairs each traced once: the GT's own stacked share is 4% there. This module asks the GT side
instead. Each predicted sample is *attributed* to the GT hair it follows: its nearest GT sample
among the ``k`` nearest with a tangent within ``angle_deg`` (undirected), within ``reach_mm``.
A GT sample is then *covered* where at least one predicted strand has a sample within
``radius_mm`` attributed to that sample's own hair, and *doubled* where two or more distinct
strands do.

:func:`doubling` gives both as fractions of the GT length. A lever that recovers hairs raises
the covered share. One that draws hairs twice raises the doubled share as much or more
(benchmarks/HISTORY.md, thirty-second session: a thinner brow suppression cylinder, 0.05 mm,
covered 89.6% -> 90.7%, doubled 3.1% -> 4.2%).

Both sets are resampled every ``spacing_mm``. :func:`doubling` is vectorised: KD-tree
queries for the attribution and the pairs within ``radius_mm`` (a chunk of predicted samples
at a time), then a sort over the distinct (GT sample, strand) pairs. ``doubling(...,
reference=True)`` is the plain per-sample version the tests compare it with.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from scipy.spatial import cKDTree

from strandcap.core import Strands
from strandcap.eval.stacking import _samples

#: Defaults: a brow hair's half spacing plus a traced path's scatter; the evaluation's tight angle
#: threshold doubled; samples every 0.05 mm.
DOUBLING_RADIUS_MM = 0.06
DOUBLING_ANGLE_DEG = 20.0
DOUBLING_REACH_MM = 0.15
DOUBLING_SPACING_MM = 0.05
#: GT samples considered per predicted sample when attributing it to a hair
ATTRIBUTION_CANDIDATES = 8
#: predicted samples whose pairs within the radius are found at a time
PAIR_CHUNK = 250_000


@dataclass
class Doubling:
    """Fractions of the GT length (samples) covered for their own hair once or more, and twice
    or more (see the module docstring), within ``radius_mm`` of the GT hair."""

    covered: float
    doubled: float
    radius_mm: float = DOUBLING_RADIUS_MM

    def summary(self) -> str:
        return (
            f"GT length traced for its own hair (within {self.radius_mm:.2f} mm): {self.covered:.1%} "
            f"by one strand or more, {self.doubled:.1%} by two or more"
        )

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> Doubling:
        return cls(float(d["covered"]), float(d["doubled"]), float(d.get("radius_mm", DOUBLING_RADIUS_MM)))


def doubling_radius(footprint_mm: float | None) -> float:
    """The radius to count doubling within for a stage I result whose pixel covers
    ``footprint_mm`` at the hair: :data:`DOUBLING_RADIUS_MM`, or the footprint where that is
    coarser (stage I places a path only to within a pixel of its hair)."""
    if footprint_mm is None or not np.isfinite(footprint_mm):
        return DOUBLING_RADIUS_MM
    return max(DOUBLING_RADIUS_MM, float(footprint_mm))


def _attribute(pp, pt, gtree, gt_tan, gid, reach: float, angle_deg: float, k: int) -> np.ndarray:
    """``(P,)`` the GT hair each predicted sample follows (-1: none): the nearest of its ``k``
    nearest GT samples (``gtree``, a KD-tree of them) within ``reach`` whose tangent is within
    ``angle_deg``."""
    k = min(k, gtree.n)
    d, i = gtree.query(pp, k=k, distance_upper_bound=reach)
    d, i = d.reshape(len(pp), k), i.reshape(len(pp), k)
    found = np.isfinite(d)
    safe = np.where(found, i, 0)
    cos = np.abs(np.einsum("pkj,pj->pk", gt_tan[safe], pt))
    ok = found & (cos >= np.cos(np.radians(angle_deg)) - 1e-12)
    first = ok.argmax(1)  # the nearest acceptable one (query results are sorted by distance)
    hair = gid[safe[np.arange(len(pp)), first]]
    return np.where(ok.any(1), hair, -1)


def _per_sample(pp, pt, sid, gp, gt_tan, gid, radius_mm, angle_deg, reach_mm) -> np.ndarray:
    """``(G,)`` distinct predicted strands within ``radius_mm`` of each GT sample with a sample
    attributed to that sample's hair."""
    gtree = cKDTree(gp)
    hair = _attribute(pp, pt, gtree, gt_tan, gid, reach_mm, angle_deg, ATTRIBUTION_CANDIDATES)
    keep = hair >= 0
    pp, sid, hair = pp[keep], sid[keep], hair[keep]
    if not len(pp):
        return np.zeros(len(gp), np.int64)
    # distinct (GT sample, predicted strand) pairs, then strands per GT sample. The raw pairs
    # are found a chunk of predicted samples at a time: within a pixel-sized radius each GT
    # sample meets several samples of every strand near it, and a dense beard's raw pairs
    # would not fit in memory at once.
    n_strands = int(sid.max()) + 1
    keys = []
    for lo in range(0, len(pp), PAIR_CHUNK):
        hi = min(lo + PAIR_CHUNK, len(pp))
        pairs = cKDTree(pp[lo:hi]).sparse_distance_matrix(gtree, radius_mm, output_type="ndarray")
        p, g = pairs["i"] + lo, pairs["j"]
        own = hair[p] == gid[g]
        keys.append(np.unique(g[own].astype(np.int64) * n_strands + sid[p[own]]))
    key = np.unique(np.concatenate(keys))
    return np.bincount(key // n_strands, minlength=len(gp))


def _per_sample_reference(pp, pt, sid, gp, gt_tan, gid, radius_mm, angle_deg, reach_mm) -> np.ndarray:
    """Plain per-sample version of :func:`_per_sample` (all pairs)."""
    cos_min = np.cos(np.radians(angle_deg)) - 1e-12
    hair = np.full(len(pp), -1)
    for i in range(len(pp)):
        d = np.linalg.norm(gp - pp[i], axis=1)
        near = np.argsort(d, kind="stable")[:ATTRIBUTION_CANDIDATES]
        for j in near:
            if d[j] <= reach_mm and abs(gt_tan[j] @ pt[i]) >= cos_min:
                hair[i] = gid[j]
                break
    strands_at = [set() for _ in range(len(gp))]
    for i in range(len(pp)):
        if hair[i] < 0:
            continue
        for j in np.flatnonzero(np.linalg.norm(gp - pp[i], axis=1) <= radius_mm):
            if gid[j] == hair[i]:
                strands_at[j].add(int(sid[i]))
    return np.array([len(x) for x in strands_at])


def doubling(
    pred: Strands,
    gt: Strands,
    radius_mm: float = DOUBLING_RADIUS_MM,
    angle_deg: float = DOUBLING_ANGLE_DEG,
    reach_mm: float | None = None,
    spacing_mm: float = DOUBLING_SPACING_MM,
    reference: bool = False,
) -> Doubling:
    """The share of ``gt``'s length covered for its own hair by one or more strands of ``pred``,
    and by two or more (mm throughout). ``reach_mm`` (attribution's reach) defaults to
    ``radius_mm`` scaled as :data:`DOUBLING_REACH_MM` is to :data:`DOUBLING_RADIUS_MM` (0.15 mm
    for 0.06 mm). ``reference``: the plain per-sample version (all pairs; small inputs only),
    which the tests compare the fast path with."""
    if reach_mm is None:
        reach_mm = radius_mm * DOUBLING_REACH_MM / DOUBLING_RADIUS_MM
    if not gt.n_strands or not pred.n_strands:
        return Doubling(0.0, 0.0, radius_mm)
    gp, gt_tan, gid = _samples(gt.resample(spacing=spacing_mm))
    pp, pt, sid = _samples(pred.resample(spacing=spacing_mm))
    count = (_per_sample_reference if reference else _per_sample)(
        pp, pt, sid, gp, gt_tan, gid, radius_mm, angle_deg, reach_mm
    )
    return Doubling(float(np.mean(count >= 1)), float(np.mean(count >= 2)), float(radius_mm))
