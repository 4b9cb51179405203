"""Strand reconstruction metrics (paper section 4, Table 2; DESIGN.md "Evaluation").

Both strand sets are resampled at a uniform spacing ``h`` (half the smallest distance threshold
by default). A point *matches* the other set when some segment of the other set lies within
``d`` mm of it (exact point-to-segment distance, so the spacing does not bias distances) with an
undirected tangent angle below ``a`` degrees.

- precision: fraction of predicted points that match ground truth;
- recall: fraction of ground-truth points that match the prediction; F1 = 2PR / (P + R);
- strand consistency (SC): per GT strand, the largest fraction of its points matched by one
  single predicted strand, averaged over GT strands;
- root accuracy: over GT strands with a best-matching predicted strand, the fraction where that
  strand runs the same way as the GT strand (its first matched point lies nearer the GT root
  than its last), i.e. its root is at the GT root end;
- strand count ratio: predicted / GT strand count;
- length distance: 1D Wasserstein distance (mm) between the strand length distributions, and
  the L1 distance between their normalised histograms.

Everything is vectorised: one batched k-nearest KD-tree query per direction serves all
thresholds; only points left unmatched with a saturated candidate list get a ball query. SC
counts the predicted strands among those candidates (the nearest ones), which in very dense
hair can miss a far matching strand; P/R/F1 are exact.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from scipy.spatial import cKDTree

from strandcap.core import Strands
from strandcap.eval._kernels import argmin_per_group, group_pairs, pair_geometry

#: The paper's thresholds (distance mm, angle degrees) per region.
THRESHOLDS: dict[str, tuple[tuple[float, float], ...]] = {
    "eyebrow": ((0.1, 10.0), (0.2, 20.0), (0.5, 30.0)),
    "eyelash": ((0.1, 10.0), (0.2, 20.0), (0.5, 30.0)),
    "beard": ((0.5, 20.0), (1.0, 30.0), (1.0, 90.0)),
}
# Mustache and stubble are beard-type hair in the paper's grouping.
THRESHOLDS["mustache"] = THRESHOLDS["beard"]
THRESHOLDS["stubble"] = THRESHOLDS["beard"]

#: Candidate segments examined per point before falling back to an exhaustive ball query.
K_CANDIDATES = 16
#: Points per KD-tree query batch (bounds memory on 60k-strand beards).
CHUNK = 1 << 19


@dataclass
class ThresholdScore:
    """Scores at one (distance, angle) threshold."""

    distance_mm: float
    angle_deg: float
    precision: float
    recall: float
    f1: float
    sc: float
    root_accuracy: float


@dataclass
class Evaluation:
    """All metrics of a prediction against ground truth."""

    scores: list[ThresholdScore]
    n_pred: int
    n_gt: int
    strand_count_ratio: float
    length_wasserstein_mm: float
    length_hist_l1: float
    spacing_mm: float

    def to_dict(self) -> dict:
        return asdict(self)


class _Samples:
    """Uniformly resampled strands: points, tangents, strand ids, arc parameter, segments."""

    def __init__(self, strands: Strands, spacing: float):
        s = strands.resample(spacing=spacing)
        self.points = s.points.astype(np.float64)
        self.offsets = s.offsets
        counts = s.counts
        self.strand = np.repeat(np.arange(s.n_strands), counts)
        self.tangents = s.tangents().astype(np.float64)
        self.index_in_strand = np.arange(len(self.points)) - s.offsets[:-1][self.strand]
        # segments start at every point that is not a strand's last point
        last = np.zeros(len(self.points), bool)
        last[s.offsets[1:] - 1] = True
        seg0 = np.flatnonzero(~last)
        self.seg_a = self.points[seg0]
        self.seg_b = self.points[seg0 + 1]
        self.seg_strand = self.strand[seg0]
        self.seg_index = self.index_in_strand[seg0]  # arc parameter in sample steps
        n = np.linalg.norm(self.seg_b - self.seg_a, axis=1, keepdims=True)
        self.seg_ta = self.tangents[seg0]
        self.seg_tb = self.tangents[seg0 + 1]
        self.n_strands = s.n_strands
        self.counts = counts
        self.max_seg = float(n.max()) if len(n) else 0.0
        self.single = np.flatnonzero(counts == 1)  # one-point strands: matched as points


class _Matches:
    """Candidate (src point, dst segment) pairs: distance, angle, dst strand and arc parameter.

    The angle compares the src point's tangent with the dst tangent interpolated at the
    closest location, so a strand set matches itself exactly.
    """

    def __init__(self, src: _Samples, dst: _Samples, rows, segs):
        dist, t, angle = pair_geometry(
            src.points, src.tangents, dst.seg_a, dst.seg_b, dst.seg_ta, dst.seg_tb, rows, segs
        )
        self.rows, self.dist, self.angle = rows, dist, angle
        self.dst_strand = dst.seg_strand[segs]
        self.dst_arc = dst.seg_index[segs] + t


def _match_chunks(src: _Samples, dst: _Samples, radius: float, max_angle: float):
    """Yield :class:`_Matches` for chunks of whole src strands (bounded memory), rows sorted.

    Candidates are the ``K_CANDIDATES`` nearest segments (by midpoint); a point that finds no
    match among them although more segments are in reach gets an exhaustive ball query.
    """
    n = len(src.points)
    if n == 0 or len(dst.seg_a) == 0:
        return
    tree = cKDTree(0.5 * (dst.seg_a + dst.seg_b))
    r = radius + 0.5 * dst.max_seg
    k = min(K_CANDIDATES, len(dst.seg_a))
    # chunk boundaries at strand starts, so no strand straddles two chunks
    bounds = np.unique(np.r_[src.offsets[np.searchsorted(src.offsets, np.arange(0, n, CHUNK))], n])
    for lo, hi in zip(bounds[:-1].tolist(), bounds[1:].tolist(), strict=True):
        pts = src.points[lo:hi]
        m = len(pts)
        dist, idx = tree.query(pts, k=k, distance_upper_bound=r, workers=-1)
        dist, idx = dist.reshape(m, k), idx.reshape(m, k)
        valid = np.isfinite(dist)
        rows = (np.broadcast_to(np.arange(m)[:, None], idx.shape)[valid] + lo).astype(np.int64)
        segs = idx[valid].astype(np.int64)
        mt = _Matches(src, dst, rows, segs)
        if k < len(dst.seg_a):
            found = np.zeros(m, bool)
            found[rows[(mt.dist <= radius) & (mt.angle < max_angle)] - lo] = True
            redo = np.flatnonzero(valid[:, -1] & ~found)
            if redo.size:
                extra = tree.query_ball_point(pts[redo], r, workers=-1)
                lens = np.array([len(e) for e in extra])
                if lens.sum():
                    keep = ~np.isin(rows, redo + lo)
                    rows = np.concatenate([rows[keep], np.repeat(redo + lo, lens)])
                    segs = np.concatenate([segs[keep]] + [np.asarray(e, np.int64) for e in extra if len(e)])
                    order = np.argsort(rows, kind="stable")
                    mt = _Matches(src, dst, rows[order], segs[order])
        yield mt


def _first_per_row(rows, order_key):
    """Index of the entry with the smallest ``order_key`` for each distinct value of ``rows``."""
    if rows.size == 0:
        return np.zeros(0, np.int64)
    uniq, group = np.unique(rows, return_inverse=True)
    return argmin_per_group(group.astype(np.int64), np.asarray(order_key, np.float64), uniq.size)


def evaluate(
    pred: Strands,
    gt: Strands,
    thresholds=None,
    region: str | None = None,
    spacing: float | None = None,
) -> Evaluation:
    """Score ``pred`` against ``gt`` (both mm) at ``thresholds`` [(d mm, a deg), ...] or the
    paper's preset for ``region``. ``spacing`` (mm) defaults to half the smallest d."""
    if thresholds is None:
        if region not in THRESHOLDS:
            raise ValueError(f"unknown region {region!r}; expected one of {', '.join(THRESHOLDS)}")
        thresholds = THRESHOLDS[region]
    thresholds = [(float(d), float(a)) for d, a in thresholds]
    h = spacing or 0.5 * min(d for d, _ in thresholds)
    ps, gs = _Samples(pred, h), _Samples(gt, h)
    r = max(d for d, _ in thresholds)
    a_max = max(a for _, a in thresholds)
    nt = len(thresholds)

    # GT -> pred: recall, and per (GT strand, pred strand) the number of GT points matched
    matched_g = np.zeros((nt, len(gs.points)), bool)
    sc_pairs: list[list] = [[] for _ in range(nt)]
    for mt in _match_chunks(gs, ps, r, a_max):
        for i, (d, a) in enumerate(thresholds):
            ok = (mt.dist <= d) & (mt.angle < a)
            matched_g[i, mt.rows[ok]] = True
            g, p, c, *_ = group_pairs(mt.rows, ok, mt.dst_strand, mt.dst_arc, mt.dist, gs.strand, False)
            sc_pairs[i].append((g, p, c))

    # pred -> GT: precision, and per (pred strand, GT strand) where its first/last point falls
    matched_p = np.zeros((nt, len(ps.points)), bool)
    run_pairs: list[list] = [[] for _ in range(nt)]
    for mt in _match_chunks(ps, gs, r, a_max):
        for i, (d, a) in enumerate(thresholds):
            ok = (mt.dist <= d) & (mt.angle < a)
            matched_p[i, mt.rows[ok]] = True
            run_pairs[i].append(group_pairs(mt.rows, ok, mt.dst_strand, mt.dst_arc, mt.dist, ps.strand, True))

    scores = []
    for i, (d, a) in enumerate(thresholds):
        precision = float(matched_p[i].mean()) if len(ps.points) else 0.0
        recall = float(matched_g[i].mean()) if len(gs.points) else 0.0
        f1 = 2 * precision * recall / (precision + recall) if precision + recall > 0 else 0.0
        best_pred = np.full(gs.n_strands, -1)
        best = np.zeros(gs.n_strands)
        if sc_pairs[i]:
            g = np.concatenate([x[0] for x in sc_pairs[i]])
            p = np.concatenate([x[1] for x in sc_pairs[i]])
            c = np.concatenate([x[2] for x in sc_pairs[i]])
            if g.size:
                sel = _first_per_row(g, -c)  # the predicted strand covering most of each GT strand
                best[g[sel]] = c[sel]
                best_pred[g[sel]] = p[sel]
        sc = float(np.mean(best / gs.counts)) if gs.n_strands else 0.0
        root_acc = _root_accuracy(run_pairs[i], best_pred, gs)
        scores.append(ThresholdScore(d, a, precision, recall, f1, sc, root_acc))
    lp, lg = pred.arc_lengths(), gt.arc_lengths()
    return Evaluation(
        scores=scores,
        n_pred=pred.n_strands,
        n_gt=gt.n_strands,
        strand_count_ratio=pred.n_strands / gt.n_strands if gt.n_strands else float("nan"),
        length_wasserstein_mm=_wasserstein(lp, lg),
        length_hist_l1=_hist_l1(lp, lg),
        spacing_mm=h,
    )


def _root_accuracy(run_pairs, best_pred, gs: _Samples) -> float:
    """Fraction of GT strands whose best predicted strand runs from the GT root end: its first
    matched point lies at a smaller GT arc parameter than its last."""
    has = np.flatnonzero(best_pred >= 0)
    if not has.size or not run_pairs:
        return float("nan")
    p, g, _, f, l, fa, la = (np.concatenate([x[j] for x in run_pairs]) for j in range(7))
    want = best_pred[g] == p  # the run of each GT strand's best predicted strand on it
    p, g, f, l, fa, la = p[want], g[want], f[want], l[want], fa[want], la[want]
    forward = fa <= la
    single = f == l  # one matched point: judge by the GT end it is nearer
    forward = np.where(single, fa <= 0.5 * (gs.counts[g] - 1), forward)
    judged = np.zeros(gs.n_strands, bool)
    correct = np.zeros(gs.n_strands, bool)
    judged[g] = True
    correct[g] = forward
    return float(np.mean(correct[has][judged[has]])) if judged[has].any() else float("nan")


def _wasserstein(a, b) -> float:
    if not len(a) or not len(b):
        return float("nan")
    from scipy.stats import wasserstein_distance

    return float(wasserstein_distance(a, b))


def _hist_l1(a, b, bins: int = 32) -> float:
    if not len(a) or not len(b):
        return float("nan")
    hi = max(a.max(), b.max(), 1e-9)
    ha, _ = np.histogram(a, bins=bins, range=(0, hi))
    hb, _ = np.histogram(b, bins=bins, range=(0, hi))
    return float(np.abs(ha / ha.sum() - hb / hb.sum()).sum())


def format_table(ev: Evaluation, title: str = "") -> str:
    """The paper-style table as plain text."""
    lines = [title] if title else []
    lines.append(f"{'threshold':>16} {'precision':>9} {'recall':>7} {'F1':>6} {'SC':>6} {'root acc':>8}")
    for s in ev.scores:
        th = f"{s.distance_mm:g} mm / {s.angle_deg:g} deg"
        lines.append(
            f"{th:>16} {s.precision:9.3f} {s.recall:7.3f} {s.f1:6.3f} {s.sc:6.3f} {s.root_accuracy:8.3f}"
        )
    lines.append(
        f"strands: predicted {ev.n_pred}, GT {ev.n_gt} (ratio {ev.strand_count_ratio:.3f}); "
        f"length W1 {ev.length_wasserstein_mm:.3f} mm, histogram L1 {ev.length_hist_l1:.3f}"
    )
    return "\n".join(lines)
