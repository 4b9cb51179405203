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

Everything is vectorised: one batched KD-tree query per direction serves all thresholds.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from scipy.spatial import cKDTree

from strandcap.core import Strands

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
K_CANDIDATES = 24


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
        d = self.seg_b - self.seg_a
        n = np.linalg.norm(d, axis=1, keepdims=True)
        self.seg_dir = d / np.where(n > 0, n, 1.0)
        self.n_strands = s.n_strands
        self.counts = counts
        self.max_seg = float(n.max()) if len(n) else 0.0
        self.single = np.flatnonzero(counts == 1)  # one-point strands: matched as points


def _candidates(src: _Samples, dst: _Samples, radius: float):
    """For every src point, up to K dst segments near it: ``(rows (M,), segs (M,))``."""
    if len(dst.seg_a) == 0 or len(src.points) == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    mid = 0.5 * (dst.seg_a + dst.seg_b)
    tree = cKDTree(mid)
    r = radius + 0.5 * dst.max_seg
    k = min(K_CANDIDATES, len(mid))
    dist, idx = tree.query(src.points, k=k, distance_upper_bound=r, workers=-1)
    dist = dist.reshape(len(src.points), k)
    idx = idx.reshape(len(src.points), k)
    valid = np.isfinite(dist)
    rows = np.broadcast_to(np.arange(len(src.points))[:, None], idx.shape)[valid]
    segs = idx[valid]
    # Points whose K candidates all lie inside the radius may have more: query those exhaustively.
    full = np.flatnonzero(valid[:, -1]) if k == K_CANDIDATES else np.zeros(0, np.int64)
    if full.size:
        extra = tree.query_ball_point(src.points[full], r, workers=-1)
        lens = np.array([len(e) for e in extra])
        rows_x = np.repeat(full, lens)
        segs_x = np.concatenate([np.asarray(e, np.int64) for e in extra]) if lens.sum() else []
        drop = np.isin(rows, full)
        rows = np.concatenate([rows[~drop], rows_x])
        segs = np.concatenate([segs[~drop], np.asarray(segs_x, np.int64)])
    return rows.astype(np.int64), segs.astype(np.int64)


def _segment_distance(p, a, b):
    ab = b - a
    denom = np.einsum("nd,nd->n", ab, ab)
    t = np.where(denom > 0, np.einsum("nd,nd->n", p - a, ab) / np.where(denom > 0, denom, 1.0), 0.0)
    t = np.clip(t, 0.0, 1.0)
    proj = a + t[:, None] * ab
    return np.linalg.norm(p - proj, axis=1), t


class _Matches:
    """Candidate (src point, dst segment) pairs with distance, angle and dst arc parameter."""

    def __init__(self, src: _Samples, dst: _Samples, radius: float):
        rows, segs = _candidates(src, dst, radius)
        dist, t = _segment_distance(src.points[rows], dst.seg_a[segs], dst.seg_b[segs])
        cos = np.abs(np.einsum("nd,nd->n", src.tangents[rows], dst.seg_dir[segs]))
        # a one-point strand has no tangent: it matches on distance alone
        no_tangent = np.linalg.norm(src.tangents[rows], axis=1) == 0
        cos[no_tangent] = 1.0
        self.rows, self.segs, self.dist = rows, segs, dist
        self.angle = np.degrees(np.arccos(np.clip(cos, 0.0, 1.0)))
        self.dst_strand = dst.seg_strand[segs]
        self.dst_arc = dst.seg_index[segs] + t


def _scores(pred: _Samples, gt: _Samples, m_pg: _Matches, m_gp: _Matches, d: float, a: float):
    ok_pg = (m_pg.dist <= d) & (m_pg.angle < a)
    ok_gp = (m_gp.dist <= d) & (m_gp.angle < a)
    matched_p = np.zeros(len(pred.points), bool)
    matched_p[m_pg.rows[ok_pg]] = True
    matched_g = np.zeros(len(gt.points), bool)
    matched_g[m_gp.rows[ok_gp]] = True
    precision = float(matched_p.mean()) if len(pred.points) else 0.0
    recall = float(matched_g.mean()) if len(gt.points) else 0.0
    f1 = 2 * precision * recall / (precision + recall) if precision + recall > 0 else 0.0

    # SC: per GT strand, the best single predicted strand's share of its points.
    sc, best_pred = 0.0, np.full(gt.n_strands, -1)
    if gt.n_strands:
        rows, ps = m_gp.rows[ok_gp], m_gp.dst_strand[ok_gp]
        key = np.unique(rows * max(pred.n_strands, 1) + ps)  # each (GT point, pred strand) once
        g_point, p_strand = key // max(pred.n_strands, 1), key % max(pred.n_strands, 1)
        g_strand = gt.strand[g_point]
        pair, count = np.unique(g_strand * max(pred.n_strands, 1) + p_strand, return_counts=True)
        pg, pp = pair // max(pred.n_strands, 1), pair % max(pred.n_strands, 1)
        best = np.zeros(gt.n_strands)
        order = np.lexsort((-count, pg))  # per GT strand, largest count first
        first = np.ones(len(order), bool)
        first[1:] = pg[order][1:] != pg[order][:-1]
        sel = order[first]
        best[pg[sel]] = count[sel]
        best_pred[pg[sel]] = pp[sel]
        sc = float(np.mean(best / gt.counts))

    # Root accuracy: does the best predicted strand run root -> tip along the GT strand?
    root_acc = float("nan")
    has = np.flatnonzero(best_pred >= 0)
    if has.size:
        rows, gs, arc = m_pg.rows[ok_pg], m_pg.dst_strand[ok_pg], m_pg.dst_arc[ok_pg]
        p_strand = pred.strand[rows]
        want = best_pred[gs] == p_strand  # matches of a pred strand onto the GT strand it serves
        rows, gs, arc, p_strand = rows[want], gs[want], arc[want], p_strand[want]
        pos = pred.index_in_strand[rows]
        # closest GT segment per pred point only
        order = np.lexsort((m_pg.dist[ok_pg][want], rows))
        first = np.ones(len(order), bool)
        first[1:] = rows[order][1:] != rows[order][:-1]
        o = order[first]
        gs, arc, pos = gs[o], arc[o], pos[o]
        lo_arc = np.full(gt.n_strands, np.nan)
        hi_arc = np.full(gt.n_strands, np.nan)
        lo_pos = np.full(gt.n_strands, np.iinfo(np.int64).max)
        hi_pos = np.full(gt.n_strands, -1)
        np.minimum.at(lo_pos, gs, pos)
        np.maximum.at(hi_pos, gs, pos)
        at_lo = pos == lo_pos[gs]
        at_hi = pos == hi_pos[gs]
        lo_arc[gs[at_lo]] = arc[at_lo]
        hi_arc[gs[at_hi]] = arc[at_hi]
        valid = np.isfinite(lo_arc[has]) & np.isfinite(hi_arc[has])
        correct = (lo_arc[has] <= hi_arc[has]) & (hi_pos[has] > lo_pos[has])
        # a single matched point cannot tell direction: judge by which GT end it is nearer
        single = hi_pos[has] == lo_pos[has]
        correct |= single & (lo_arc[has] <= 0.5 * (gt.counts[has] - 1))
        root_acc = float(np.mean(correct[valid])) if valid.any() else float("nan")
    return ThresholdScore(d, a, precision, recall, f1, sc, root_acc)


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
    m_pg, m_gp = _Matches(ps, gs, r), _Matches(gs, ps, r)
    scores = [_scores(ps, gs, m_pg, m_gp, d, a) for d, a in thresholds]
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
