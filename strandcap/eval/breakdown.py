"""Where strand consistency is lost: each GT strand's uncovered stretches, sorted by cause.

SC credits each GT strand with the fraction of it that its single best-matching predicted
strand covers. The rest is lost in stretches. This module finds every maximal stretch of a GT
strand that its best strand does not cover, and files it by three questions:

- **where** it lies: at the GT strand's *root* end, at its *tip* end, or in the *interior*
  (the best strand leaves the hair and comes back);
- **why** the best strand stops covering it (root and tip stretches only): the strand *ends*
  there (one of its ends lies within ``1.5 d + 0.5`` mm of the last covered point), or it
  *leaves*, running on along something else;
- **what** covers the stretch instead (most of its points): *another strand traces it* (one
  runs within ``close_mm``, 0.2 mm: the hair is traced, split between strands), *only
  neighbours within d* (strands on neighbouring hairs match it at the threshold, none follows it
  closely), or *nothing within d* (missing from the prediction).

GT strands that no predicted strand matches are ``unmatched``. Losses are in GT-strand
equivalents (a stretch of k of a strand's n samples counts k / n), so they sum to
``n_gt * (1 - sc)``, and ``sc`` here matches :func:`strandcap.eval.evaluate`'s.

A sample is covered by its best strand where some segment of that strand lies within ``d``
with its tangent there within ``a``: the evaluator's own test and samples, with candidate
segments found by a 4-D KD-tree over their midpoints (its fourth coordinate keeps strands
apart). The best strand itself, and whether any strand matches, come from the evaluator.
``breakdown_reference`` is the plain per-strand version the tests compare it with.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from scipy.spatial import cKDTree

from strandcap.core import Strands
from strandcap.eval._kernels import pair_geometry_reference
from strandcap.eval.metrics import _thresholds, match_ground_truth

#: every category, in report order
_COVER = ("another strand traces it", "only neighbours within d", "nothing within d")
CATEGORIES = tuple(
    [
        f"{side}: best strand {why}, {cover}"
        for side in ("root", "tip")
        for why in ("ends", "leaves")
        for cover in _COVER
    ]
    + [f"interior: best strand leaves and returns, {cover}" for cover in _COVER]
    + ["unmatched"]
)


@dataclass
class SCBreakdown:
    """Strand consistency at one threshold and where its loss lies.

    Attributes:
        distance_mm, angle_deg: the threshold.
        n_gt: number of GT strands.
        sc: mean fraction of a GT strand covered by its best strand (as ``evaluate``).
        loss: GT-strand equivalents lost per category (``CATEGORIES``); sums to
            ``n_gt * (1 - sc)``.
        places: number of stretches per category (GT strands, for ``unmatched``).
    """

    distance_mm: float
    angle_deg: float
    n_gt: int
    sc: float
    loss: dict[str, float]
    places: dict[str, int]

    def to_dict(self) -> dict:
        return asdict(self)


def _covered(
    gs, ps, want, d: float, a: float, k: int = 64, chunk: int = 200_000, only: np.ndarray | None = None
) -> np.ndarray:
    """``(P,)`` bool: GT sample with a predicted segment within ``d`` whose tangent there is
    within ``a`` (the evaluator's test, on the evaluator's samples): on strand ``want[i]`` only
    (``(P,)``, -1: none), or on any strand where ``want`` is None; only the samples where
    ``only`` (``(P,)`` bool) is set are tested, the rest are False. Candidates: the ``k``
    segments with the nearest midpoints."""
    covered = np.zeros(len(gs.points), bool)
    rows = np.arange(len(gs.points)) if want is None else np.flatnonzero(want >= 0)
    if only is not None:
        rows = rows[only[rows]]
    if not len(rows) or not len(ps.seg_a):
        return covered
    mid = 0.5 * (ps.seg_a + ps.seg_b)
    if want is None:
        tree = cKDTree(mid)
    else:
        # a fourth coordinate farther apart per strand than any two points: near = on that strand
        sep = 10.0 * (float(np.ptp(np.vstack([mid, gs.points]), axis=0).max()) + 1.0)
        tree = cKDTree(np.column_stack([mid, ps.seg_strand * sep]))
    # a segment within d has its midpoint within d + half its length
    reach = d + 0.5 * float(np.linalg.norm(ps.seg_b - ps.seg_a, axis=1).max()) + 1e-9
    for lo in range(0, len(rows), chunk):
        r = rows[lo : lo + chunk]
        q = gs.points[r] if want is None else np.column_stack([gs.points[r], want[r] * sep])
        dist, idx = tree.query(q, k=min(k, len(mid)), distance_upper_bound=reach, workers=-1)
        dist, idx = dist.reshape(len(r), -1), idx.reshape(len(r), -1)
        i, j = np.nonzero(np.isfinite(dist))
        dd, _, ang = pair_geometry_reference(
            gs.points, gs.tangents, ps.seg_a, ps.seg_b, ps.seg_ta, ps.seg_tb, r[i], idx[i, j]
        )
        # strands are float32: at ~100 mm from the origin a coordinate holds ~1e-5 mm, so a
        # sample that far from the threshold may fall either side of it in the evaluator's sums
        ok = (dd <= d + 1e-5) & (ang <= a + 1e-9)
        covered[r[i[ok]]] = True
    return covered


def _file_stretches(gs, covered, traced, matched, best, pred: Strands, d: float):
    """Per uncovered stretch: (category index, loss)."""
    counts, gsid, pos = gs.counts, gs.strand, gs.index_in_strand
    un = ~covered
    # stretch starts/ends: uncovered runs that do not cross strand boundaries
    start = un & ((pos == 0) | np.r_[True, ~un[:-1]])
    end = un & ((pos == counts[gsid] - 1) | np.r_[~un[1:], True])
    a, b = np.flatnonzero(start), np.flatnonzero(end)  # inclusive, paired in order
    g = gsid[a]
    at_root = pos[a] == 0
    at_tip = pos[b] == counts[g] - 1
    whole = at_root & at_tip
    run_len = b - a + 1
    loss = run_len / counts[g]

    # what covers most of the stretch: another strand closely, neighbours within d, or nothing
    def most(flag):
        c = np.r_[0, np.cumsum(flag & un)]
        return (c[b + 1] - c[a]) > 0.5 * run_len

    cover = np.where(most(traced), 0, np.where(most(matched), 1, 2))
    # does the best strand end next to the stretch? (the covered point beside it)
    edge = np.where(at_root, b + 1, a - 1)
    edge = np.clip(edge, 0, len(gsid) - 1)
    bs = np.maximum(best[g], 0)
    if pred.n_strands:
        ends = np.stack([pred.roots[bs], pred.tips[bs]], 1)
        gap = np.linalg.norm(ends.astype(np.float64) - gs.points[edge][:, None], axis=2).min(1)
    else:
        gap = np.full(len(a), np.inf)
    ends_here = gap <= 1.5 * d + 0.5
    # indices into CATEGORIES: side (root 0, tip 6) + why (ends 0, leaves 3) + cover (0-2);
    # interior 12 + cover; unmatched 15
    side_cat = np.where(at_root, 0, 6) + np.where(ends_here, 0, 3) + cover
    cat = np.where(at_root | at_tip, side_cat, 12 + cover)
    cat = np.where(whole | (best[g] < 0), 15, cat)
    return cat, loss


def sc_breakdown(
    pred: Strands,
    gt: Strands,
    thresholds=None,
    region: str | None = None,
    spacing: float | None = None,
    close_mm: float = 0.2,
) -> list[SCBreakdown]:
    """Where SC is lost at each threshold ``[(d mm, a deg), ...]`` (or the paper's preset for
    ``region``), on strands resampled every ``spacing`` mm (default: d) and GT points counted as
    :func:`evaluate` counts them, whose SC it then reproduces. A stretch is traced by another
    strand where one runs within ``close_mm`` (at most d) of most of it."""
    out = []
    for d, a in _thresholds(thresholds, region):
        gs, ps, matched, best = match_ground_truth(pred, gt, d, a, spacing)
        covered = _covered(gs, ps, best[gs.strand], d, a) & matched
        # only an uncovered sample's tracing counts (``_file_stretches``): test only those
        traced = _covered(gs, ps, None, min(close_mm, d), a, only=matched & ~covered)
        cat, loss = _file_stretches(gs, covered, traced, matched, best, pred, d)
        lost = np.bincount(cat, weights=loss, minlength=len(CATEGORIES))
        places = np.bincount(cat, minlength=len(CATEGORIES))
        n = gt.n_strands
        out.append(
            SCBreakdown(
                d,
                a,
                n,
                float(1.0 - lost.sum() / n) if n else 0.0,
                {c: float(v) for c, v in zip(CATEGORIES, lost, strict=True)},
                {c: int(v) for c, v in zip(CATEGORIES, places, strict=True)},
            )
        )
    return out


#: what each GT point's label from :func:`sc_loss_points` means
LOSS_STATES = (
    "covered by its hair's best strand",
    "lost: another strand traces it",
    "lost: only neighbouring strands within d",
    "lost: nothing within d",
)


def sc_loss_points(
    pred: Strands, gt: Strands, distance_mm: float, angle_deg: float, close_mm: float = 0.2
) -> tuple[Strands, np.ndarray]:
    """Where SC is lost, point by point, for pictures: ``(gt's points as the evaluator counts
    them, state (P,) int8)`` with ``LOSS_STATES[state]`` per point. A point counts as covered, as
    :func:`sc_breakdown` counts it, where its strand's best predicted strand passes within
    ``distance_mm`` at most ``angle_deg`` off; a lost point is traced by another strand where
    one runs within ``close_mm`` (point by point here, not by the majority of its stretch)."""
    d, a = float(distance_mm), float(angle_deg)
    gs, ps, matched, best = match_ground_truth(pred, gt, d, a)
    covered = _covered(gs, ps, best[gs.strand], d, a) & matched
    traced = _covered(gs, ps, None, min(close_mm, d), a, only=matched & ~covered)
    state = np.where(covered, 0, np.where(traced, 1, np.where(matched, 2, 3))).astype(np.int8)
    return Strands(gs.points.astype(np.float32), gs.offsets), state


def format_breakdown(rows: list[SCBreakdown]) -> str:
    """One table: loss per category (GT-strand equivalents and stretches) at each threshold."""
    head = f"{'SC lost, in GT strands (stretches)':>58}" + "".join(
        f" {f'{r.distance_mm:g} mm / {r.angle_deg:g} deg':>20}" for r in rows
    )
    lines = [head]
    for c in CATEGORIES:
        if not any(r.places[c] for r in rows):
            continue
        lines.append(f"{c:>58}" + "".join(f" {f'{r.loss[c]:.1f} ({r.places[c]})':>20}" for r in rows))
    lines.append(f"{'SC':>58}" + "".join(f" {r.sc:>20.3f}" for r in rows))
    return "\n".join(lines)


def breakdown_reference(
    pred: Strands, gt: Strands, distance_mm: float, angle_deg: float, spacing: float, close_mm: float = 0.2
):
    """Per-strand loops over the same samples (tests): ``(loss per category, SC)``."""
    gs, ps, matched, best = match_ground_truth(pred, gt, distance_mm, angle_deg, spacing)
    all_segs = np.arange(len(ps.seg_a))

    def within(point, segs, d):
        rows = np.full(len(segs), point)
        dd, _, ang = pair_geometry_reference(
            gs.points, gs.tangents, ps.seg_a, ps.seg_b, ps.seg_ta, ps.seg_tb, rows, segs
        )
        return bool(np.any((dd <= d) & (ang <= angle_deg + 1e-9))) and matched[point]

    pred_ends = np.stack([pred.roots, pred.tips], 1).astype(np.float64)  # (S, 2, 3)
    lost = np.zeros(len(CATEGORIES))
    for g in range(gt.n_strands):
        lo, hi = gs.offsets[g], gs.offsets[g + 1]
        n = hi - lo
        if best[g] < 0:
            lost[15] += 1.0
            continue
        mine = np.flatnonzero(ps.seg_strand == best[g])
        cov = np.array([within(lo + k, mine, distance_mm) for k in range(n)])
        k = 0
        while k < n:
            if cov[k]:
                k += 1
                continue
            e = k
            while e + 1 < n and not cov[e + 1]:
                e += 1
            pts = range(lo + k, lo + e + 1)
            traced = sum(within(p, all_segs, min(close_mm, distance_mm)) for p in pts)
            if traced > 0.5 * len(pts):
                cover = 0
            elif matched[lo + k : lo + e + 1].sum() > 0.5 * len(pts):
                cover = 1
            else:
                cover = 2
            if k == 0 and e == n - 1:
                c = 15
            elif k == 0 or e == n - 1:
                edge = gs.points[lo + (e + 1 if k == 0 else k - 1)]
                ends = pred_ends[best[g]]
                ends_here = np.linalg.norm(ends - edge, axis=1).min() <= 1.5 * distance_mm + 0.5
                c = (0 if k == 0 else 6) + (0 if ends_here else 3) + cover
            else:
                c = 12 + cover
            lost[c] += (e - k + 1) / n
            k = e + 1
    return lost, 1.0 - lost.sum() / gt.n_strands
