"""Strand reconstruction metrics (paper section 4, Table 2; DESIGN.md "Evaluation").

Both strand sets are resampled every d, the distance threshold (or a given ``spacing``), and
lengths are counted on points that split each of those segments into ``COUNT_SUBDIVISIONS``
equal parts, their tangents interpolated as along the segment, as DESIGN.md's definition asks
("a fine uniform spacing, well under the distance threshold"). A counted point *matches* the
other set when some segment of it lies within ``d`` mm (exact point-to-segment distance) with
an undirected tangent angle below ``a`` degrees. The segments' spacing moves no score (a chord
of a hair curved at radius R lies within d^2 / 8R of it); the counted points' spacing does:
each strand's two end points are always counted, so points every d weigh each end of a 3 mm
hair as a seventh of it, where a partly matched end is most of what SC loses. Counted every d
(``subdivisions=1``, strandcap before 2026-12-22), SC at the loosest threshold read 0.004-0.0045
lower on the stage-I-like eyebrow, eyelash, dense and long beard; with 10 subdivisions it reads
within 0.0003 of 25 (benchmarks/HISTORY.md, twenty-sixth session). A strand set scored against
itself scores 1 exactly: each counted point lies on its own segment, with its tangent there.

- precision: fraction of predicted points that match ground truth;
- recall: fraction of ground-truth points that match the prediction; F1 = 2PR / (P + R);
- strand consistency (SC): per GT strand, the largest fraction of its points matched by one
  single predicted strand, averaged over GT strands;
- root accuracy: over GT strands with a best-matching predicted strand, the fraction where that
  strand runs the same way as the GT strand (most of its points matched onto the GT strand have
  directed tangents agreeing with it), i.e. its root is at the GT root end;
- strand count ratio: predicted / GT strand count;
- length distance: 1D Wasserstein distance (mm) between the strand length distributions, and
  the L1 distance between their normalised histograms.

Matching is exact and compiled: a uniform grid over the destination segments, one numba pass
per direction (parallel over source strands) that examines every segment within reach of
every source point and reduces SC and root direction per strand in the same pass
(``strandcap.eval._grid``). ``evaluate_reference`` is the plain all-pairs version the tests
compare it with.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from functools import cached_property

import numba
import numpy as np

from strandcap.core import Strands
from strandcap.eval._grid import SegmentGrid, match_strands
from strandcap.eval._kernels import pair_geometry_reference
from strandcap.eval.chaining import ChainLabels, chaining
from strandcap.eval.stacking import stacked_share
from strandcap.geometry.curves import resample_spacing

#: Counted points per segment of the strands resampled every d (see the module's docstring).
COUNT_SUBDIVISIONS = 10
#: Counted points made at a time (strands in chunks): a long beard's ~1 km of hair would hold 20M
#: of them at once at d = 0.5 mm.
COUNT_CHUNK = 4_000_000

#: The paper's thresholds (distance mm, angle degrees) per region.
THRESHOLDS: dict[str, tuple[tuple[float, float], ...]] = {
    "eyebrow": ((0.1, 10.0), (0.2, 20.0), (0.5, 30.0)),
    "eyelash": ((0.1, 10.0), (0.2, 20.0), (0.5, 30.0)),
    "beard": ((0.5, 20.0), (1.0, 30.0), (1.0, 90.0)),
}
# Mustache and stubble are beard-type hair in the paper's grouping.
THRESHOLDS["mustache"] = THRESHOLDS["beard"]
THRESHOLDS["stubble"] = THRESHOLDS["beard"]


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
    """All metrics of a prediction against ground truth.

    ``total_length_ratio`` is the predicted strands' summed arc length over the ground truth's:
    the groom's density. Read F1 and SC with it: duplicates of one hair raise precision and SC
    alike, and only the length shows them (NaN in records written before it existed).
    ``stacked_share`` / ``gt_stacked_share``: the fraction of the predicted / GT length lying
    on another strand of the same set (within 0.03 mm, tangents within 20 deg;
    :mod:`strandcap.eval.stacking`), which shows the duplicates themselves (NaN in older
    records). ``chained_share`` / ``hand_overs``: the fraction of predicted strands that run
    from one GT hair's end on along another hair from that one's end, and how many such
    hand-overs there are (:mod:`strandcap.eval.chaining`, labelled at the tightest threshold):
    SC does not see two hairs joined into one strand either (NaN / -1 in older records)."""

    scores: list[ThresholdScore]
    n_pred: int
    n_gt: int
    strand_count_ratio: float
    length_wasserstein_mm: float
    length_hist_l1: float
    spacing_mm: float
    total_length_ratio: float = float("nan")
    stacked_share: float = float("nan")
    gt_stacked_share: float = float("nan")
    chained_share: float = float("nan")
    hand_overs: int = -1

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> Evaluation:
        """The inverse of :meth:`to_dict` (e.g. a run's ``metrics.json``); other keys that a
        record carries beside the scores (such as ``sc_breakdown``) are left out."""
        known = {f.name for f in fields(cls)} - {"scores"}
        kept = {k: v for k, v in d.items() if k in known}
        return cls(scores=[ThresholdScore(**s) for s in d["scores"]], **kept)


class _Samples:
    """Uniformly resampled strands: points, tangents, strand ids, arc parameter, segments."""

    def __init__(self, strands: Strands, spacing: float):
        self.points, self.offsets = resample_spacing(strands.points, strands.offsets, spacing)
        self.counts = np.diff(self.offsets)
        self.n_strands = len(self.counts)
        (
            self.tangents,
            self.strand,
            self.index_in_strand,
            self.seg_a,
            self.seg_b,
            self.seg_ta,
            self.seg_tb,
            self.seg_strand,
            self.seg_index,
        ) = _sample_arrays(self.points, self.offsets)


@numba.njit(cache=True)
def _sample_arrays(points, offsets):
    """Per point: unit tangent (central differences), strand id, index in strand; per segment:
    end points, end tangents, strand id, start index (one pass; see polyline.tangents)."""
    n, s = points.shape[0], offsets.shape[0] - 1
    n_seg = n - s
    tan = np.zeros((n, 3))
    strand = np.empty(n, np.int64)
    index = np.empty(n, np.int64)
    seg_a, seg_b = np.empty((n_seg, 3)), np.empty((n_seg, 3))
    seg_ta, seg_tb = np.empty((n_seg, 3)), np.empty((n_seg, 3))
    seg_strand, seg_index = np.empty(n_seg, np.int64), np.empty(n_seg, np.int64)
    for k in range(s):
        a, b = offsets[k], offsets[k + 1]
        for i in range(a, b):
            strand[i] = k
            index[i] = i - a
            lo, hi = max(i - 1, a), min(i + 1, b - 1)
            d0 = points[hi, 0] - points[lo, 0]
            d1 = points[hi, 1] - points[lo, 1]
            d2 = points[hi, 2] - points[lo, 2]
            nn = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
            if nn > 0:
                tan[i, 0], tan[i, 1], tan[i, 2] = d0 / nn, d1 / nn, d2 / nn
    j = 0
    for k in range(s):
        for i in range(offsets[k], offsets[k + 1] - 1):
            for c in range(3):
                seg_a[j, c] = points[i, c]
                seg_b[j, c] = points[i + 1, c]
                seg_ta[j, c] = tan[i, c]
                seg_tb[j, c] = tan[i + 1, c]
            seg_strand[j] = k
            seg_index[j] = index[i]
            j += 1
    return tan, strand, index, seg_a, seg_b, seg_ta, seg_tb, seg_strand, seg_index


def evaluate(
    pred: Strands,
    gt: Strands,
    thresholds=None,
    region: str | None = None,
    spacing: float | None = None,
    subdivisions: int = COUNT_SUBDIVISIONS,
) -> Evaluation:
    """Score ``pred`` against ``gt`` (both mm) at ``thresholds`` [(d mm, a deg), ...] or the
    paper's preset for ``region``. At each distance d both sets are resampled every d (or
    ``spacing``) and points are counted ``subdivisions`` per segment (see the module's
    docstring; 1 counts the resampled points themselves, as strandcap did before 2026-12-22)."""
    thresholds = _thresholds(thresholds, region)
    if int(subdivisions) < 1:
        raise ValueError(f"subdivisions must be at least 1, got {subdivisions}")
    results: dict[tuple[float, float], ThresholdScore] = {}
    for d_group in sorted({d for d, _ in thresholds}):
        group = [(d, a) for d, a in thresholds if d == d_group]
        for sc in _evaluate_group(pred, gt, group, spacing or d_group, int(subdivisions)):
            results[(sc.distance_mm, sc.angle_deg)] = sc
    scores = [results[t] for t in thresholds]
    h = (spacing or min(d for d, _ in thresholds)) / int(subdivisions)
    return _evaluation(scores, pred, gt, h)


class _Points:
    """Counted points: each segment of strands ``lo:hi`` of ``samples`` split into ``k`` equal
    parts, tangents interpolated as the matcher interpolates them along a segment (unit where
    non-zero); ``points (P, 3)``, ``tangents (P, 3)``, ``offsets (hi - lo + 1,)``, ``counts``,
    ``n_strands``; on demand (diagnostics, the reference) ``strand (P,)`` (0-based within the
    range) and ``index_in_strand (P,)``."""

    def __init__(self, samples: _Samples, lo: int, hi: int, k: int):
        o = samples.offsets
        pts = samples.points[o[lo] : o[hi]]
        tan = samples.tangents[o[lo] : o[hi]]
        offsets = (o[lo : hi + 1] - o[lo]).astype(np.int64)
        if k == 1:
            self.points, self.tangents, self.offsets = pts, tan, offsets
        else:
            self.points, self.tangents, self.offsets = _subdivide(pts, tan, offsets, k)
        self.counts = np.diff(self.offsets)
        self.n_strands = hi - lo

    @cached_property
    def strand(self) -> np.ndarray:
        return np.repeat(np.arange(self.n_strands), self.counts)

    @cached_property
    def index_in_strand(self) -> np.ndarray:
        return np.arange(len(self.points)) - self.offsets[:-1][self.strand]


@numba.njit(cache=True)
def _subdivide(points, tangents, offsets, k):
    """Each segment split into ``k`` parts: ``(points, tangents, offsets)``; a strand of n >= 1
    points gets (n - 1) k + 1."""
    s = offsets.shape[0] - 1
    new_off = np.zeros(s + 1, np.int64)
    for i in range(s):
        n = offsets[i + 1] - offsets[i]
        new_off[i + 1] = new_off[i] + ((n - 1) * k + 1 if n > 0 else 0)
    out_p = np.empty((new_off[s], 3))
    out_t = np.empty((new_off[s], 3))
    for i in range(s):
        a, b, w = offsets[i], offsets[i + 1], new_off[i]
        for j in range(a, b - 1):
            for q in range(k):
                t = q / k
                nn = 0.0
                for c in range(3):
                    out_p[w, c] = (1.0 - t) * points[j, c] + t * points[j + 1, c]
                    out_t[w, c] = (1.0 - t) * tangents[j, c] + t * tangents[j + 1, c]
                    nn += out_t[w, c] * out_t[w, c]
                if nn > 0:
                    nn = np.sqrt(nn)
                    for c in range(3):
                        out_t[w, c] /= nn
                w += 1
        if b > a:
            for c in range(3):
                out_p[w, c] = points[b - 1, c]
                out_t[w, c] = tangents[b - 1, c]
    return out_p, out_t, new_off


def _chunks(samples: _Samples, k: int):
    """Contiguous strand ranges ``(lo, hi)`` of about :data:`COUNT_CHUNK` counted points each."""
    n = samples.n_strands
    est = np.cumsum(np.maximum(samples.counts - 1, 0) * k + 1)
    bounds = [0]
    while bounds[-1] < n:
        base = est[bounds[-1] - 1] if bounds[-1] else 0
        nxt = int(np.searchsorted(est, base + COUNT_CHUNK, side="right"))
        bounds.append(min(max(nxt, bounds[-1] + 1), n))
    return list(zip(bounds[:-1], bounds[1:], strict=True))


def _evaluate_group(pred: Strands, gt: Strands, thresholds, h: float, k: int) -> list[ThresholdScore]:
    """Scores for thresholds sharing one distance: both sets resampled every ``h``, points
    counted ``k`` per segment."""
    ps, gs = _Samples(pred, h), _Samples(gt, h)
    d_arr = np.array([d for d, _ in thresholds])
    a_arr = np.array([a for _, a in thresholds])
    r = float(d_arr.max())
    nt = len(thresholds)
    best_pred = np.full((nt, gs.n_strands), -1, np.int64)
    best_count = np.zeros((nt, gs.n_strands), np.int64)
    gt_counts = np.zeros(gs.n_strands, np.int64)
    forward = np.zeros((nt, gs.n_strands), bool)
    judged = np.zeros((nt, gs.n_strands), bool)
    matched_g, total_g = np.zeros(nt, np.int64), 0
    # one grid per side, shared by all its chunks
    pred_grid = _segment_grid(ps, r) if len(ps.seg_a) else None
    for lo, hi in _chunks(gs, k):
        src = _Points(gs, lo, hi, k)
        gt_counts[lo:hi] = src.counts
        total_g += len(src.points)
        matched, best_pred[:, lo:hi], best_count[:, lo:hi], _, _ = _match_gt_side(
            src, ps, d_arr, a_arr, pred_grid
        )
        matched_g += matched.sum(1)
    matched_p, total_p = np.zeros(nt, np.int64), 0
    gt_grid = _segment_grid(gs, r) if len(gs.seg_a) else None
    for lo, hi in _chunks(ps, k):
        src = _Points(ps, lo, hi, k)
        total_p += len(src.points)
        if not len(gs.seg_a):
            continue
        matched = np.zeros((nt, len(src.points)), bool)
        local = best_pred - lo  # this chunk's strands as 0..hi-lo-1; no other value is one
        _run(src, gt_grid, gs, r, d_arr, a_arr, 1, local, matched, local, best_count, forward, judged)
        matched_p += matched.sum(1)
    scores = []
    for i, (d, a) in enumerate(thresholds):
        precision = float(matched_p[i] / total_p) if total_p else 0.0
        recall = float(matched_g[i] / total_g) if total_g else 0.0
        f1 = 2 * precision * recall / (precision + recall) if precision + recall > 0 else 0.0
        sc = float(np.mean(best_count[i] / gt_counts)) if gs.n_strands else 0.0
        ok = (best_pred[i] >= 0) & judged[i]
        root_acc = float(forward[i][ok].mean()) if ok.any() else float("nan")
        scores.append(ThresholdScore(d, a, precision, recall, f1, sc, root_acc))
    return scores


def match_ground_truth(
    pred: Strands,
    gt: Strands,
    distance_mm: float,
    angle_deg: float,
    spacing: float | None = None,
    subdivisions: int = COUNT_SUBDIVISIONS,
):
    """The GT side of one threshold's matching, for diagnostics (``strandcap.eval.breakdown``).

    Returns ``(gt_points, pred_samples, matched, best)``: the GT's counted points (points,
    tangents, offsets, counts, ``strand``, ``index_in_strand``) and the predicted strands
    resampled every ``spacing`` (default ``distance_mm``; points, tangents, strand ids, offsets
    and segments), whether each counted GT point matches any predicted strand ``(P,)`` bool,
    and each GT strand's best-matching predicted strand ``(S,)`` (-1 where none), exactly as
    :func:`evaluate` finds them.
    """
    h = spacing or distance_mm
    ps, gs = _Samples(pred, h), _Samples(gt, h)
    gp = _Points(gs, 0, gs.n_strands, int(subdivisions))
    d_arr, a_arr = np.array([float(distance_mm)]), np.array([float(angle_deg)])
    matched, best, _, _, _ = _match_gt_side(gp, ps, d_arr, a_arr)
    return gp, ps, matched[0], best[0]


def _match_gt_side(gs: _Points, ps: _Samples, d_arr: np.ndarray, a_arr: np.ndarray, grid=None):
    """Counted GT points against predicted segments at thresholds ``(d_arr[i], a_arr[i])``
    (``(T,)`` each), in one pass: ``(matched (T, P), best strand (T, S), its matched count
    (T, S), root forward (T, S), root judged (T, S))`` for :func:`match_ground_truth` and, chunk
    by chunk, :func:`evaluate` (``grid``: ``ps``'s :func:`_segment_grid` at ``d_arr.max()``,
    built here when None)."""
    nt = len(d_arr)
    matched = np.zeros((nt, len(gs.points)), bool)
    best = np.full((nt, gs.n_strands), -1, np.int64)
    best_count = np.zeros((nt, gs.n_strands), np.int64)
    forward = np.zeros((nt, gs.n_strands), bool)
    judged = np.zeros((nt, gs.n_strands), bool)
    if len(ps.seg_a) and len(gs.points):
        r = float(d_arr.max())
        grid = grid or _segment_grid(ps, r)
        _run(gs, grid, ps, r, d_arr, a_arr, 0, best, matched, best, best_count, forward, judged)
    return matched, best, best_count, forward, judged


def _thresholds(thresholds, region):
    if thresholds is None:
        if region not in THRESHOLDS:
            raise ValueError(f"unknown region {region!r}; expected one of {', '.join(THRESHOLDS)}")
        thresholds = THRESHOLDS[region]
    return [(float(d), float(a)) for d, a in thresholds]


def _evaluation(scores, pred, gt, h) -> Evaluation:
    lp, lg = pred.arc_lengths(), gt.arc_lengths()
    tight = min(scores, key=lambda x: (x.distance_mm, x.angle_deg)) if scores else None
    chains = None
    if tight and gt.n_strands:
        chains = chaining(pred, gt, ChainLabels.at(tight.distance_mm, tight.angle_deg))
    return Evaluation(
        scores=scores,
        n_pred=pred.n_strands,
        n_gt=gt.n_strands,
        strand_count_ratio=pred.n_strands / gt.n_strands if gt.n_strands else float("nan"),
        length_wasserstein_mm=_wasserstein(lp, lg),
        length_hist_l1=_hist_l1(lp, lg),
        spacing_mm=h,
        total_length_ratio=float(lp.sum() / lg.sum()) if lg.sum() > 0 else float("nan"),
        stacked_share=stacked_share(pred),
        gt_stacked_share=stacked_share(gt),
        chained_share=chains.chained_share if chains else float("nan"),
        hand_overs=chains.hand_overs if chains else -1,
    )


def _check_float32_ids(samples) -> None:
    """Strand ids and sample indices travel as float32 in the matcher: exact below 2^24."""
    if samples.n_strands >= 1 << 24 or (samples.n_strands and samples.counts.max() >= 1 << 24):
        raise ValueError("evaluate supports at most 2^24 strands and 2^24 samples per strand")


def _segment_grid(dst: _Samples, r: float) -> SegmentGrid:
    """``dst``'s segments on a grid for queries within ``r`` mm."""
    _check_float32_ids(dst)
    return SegmentGrid(dst.seg_a, dst.seg_b, dst.seg_ta, dst.seg_tb, dst.seg_strand, dst.seg_index, r)


def _run(src, grid, dst, r, d_arr, a_arr, mode, best_pred, matched, best_strand, best_count, forward, judged):
    # visit source strands in the grid's cell order of their middle point (cache locality)
    mid = src.points[(src.offsets[:-1] + src.offsets[1:] - 1) // 2]
    ijk = np.clip(((mid - grid.origin) / grid.cell).astype(np.int64), 0, grid.dims - 1)
    strand_order = np.argsort(
        (ijk[:, 0] * grid.dims[1] + ijk[:, 1]) * grid.dims[2] + ijk[:, 2], kind="stable"
    )
    match_strands(
        (src.points, src.tangents, src.offsets),
        (grid.origin, grid.cell, grid.dims, grid.cell_start, grid.packed, grid.reach),
        (d_arr, a_arr, r, mode),
        (best_pred, matched, best_strand, best_count, forward, judged, dst.counts.astype(np.int64)),
        strand_order,
    )


def evaluate_reference(
    pred: Strands, gt: Strands, thresholds=None, region=None, spacing=None, subdivisions=COUNT_SUBDIVISIONS
) -> Evaluation:
    """Plain all-pairs numpy version of :func:`evaluate`, for tests on small strand sets."""
    thresholds = _thresholds(thresholds, region)
    n_sub = int(subdivisions)

    def pairs(src, dst):
        rows = np.repeat(np.arange(len(src.points)), len(dst.seg_a))
        segs = np.tile(np.arange(len(dst.seg_a)), len(src.points))
        dist, t, ang = pair_geometry_reference(
            src.points, src.tangents, dst.seg_a, dst.seg_b, dst.seg_ta, dst.seg_tb, rows, segs
        )
        return rows, segs, dist, t, ang

    scores = []
    for d, a in thresholds:
        ps, gs = _Samples(pred, spacing or d), _Samples(gt, spacing or d)  # the segments
        pc, gc = _Points(ps, 0, ps.n_strands, n_sub), _Points(gs, 0, gs.n_strands, n_sub)  # counted
        g_rows, g_segs, g_dist, _, g_ang = pairs(gc, ps)
        p_rows, p_segs, p_dist, p_t, p_ang = pairs(pc, gs)
        okg = (g_dist <= d) & (g_ang < a)
        okp = (p_dist <= d) & (p_ang < a)
        recall = float(np.isin(np.arange(len(gc.points)), g_rows[okg]).mean()) if len(gc.points) else 0.0
        precision = float(np.isin(np.arange(len(pc.points)), p_rows[okp]).mean()) if len(pc.points) else 0.0
        f1 = 2 * precision * recall / (precision + recall) if precision + recall > 0 else 0.0
        best_pred = np.full(gc.n_strands, -1)
        best = np.zeros(gc.n_strands)
        fwd = np.zeros(gc.n_strands, bool)
        judged = np.zeros(gc.n_strands, bool)
        for g in range(gc.n_strands):
            sel = okg & (gc.strand[g_rows] == g)
            if not sel.any():
                continue
            pts_by_pred = {}
            for row, ps_id in zip(g_rows[sel], ps.seg_strand[g_segs[sel]], strict=True):
                pts_by_pred.setdefault(int(ps_id), set()).add(int(row))
            p_best = max(pts_by_pred, key=lambda k: (len(pts_by_pred[k]), -k))
            best[g], best_pred[g] = len(pts_by_pred[p_best]), p_best
        sc = float(np.mean(best / gc.counts)) if gc.n_strands else 0.0
        # root direction from the predicted strand's closest passing matches
        for g in np.flatnonzero(best_pred >= 0):
            p = best_pred[g]
            runs = []
            for i in range(pc.offsets[p], pc.offsets[p + 1]):
                sel = np.flatnonzero(okp & (p_rows == i))
                if not sel.size:
                    continue
                k = sel[np.argmin(p_dist[sel])]
                if gs.seg_strand[p_segs[k]] == g:
                    sk = p_segs[k]
                    tan = (1 - p_t[k]) * gs.seg_ta[sk] + p_t[k] * gs.seg_tb[sk]
                    dot = float(pc.tangents[i] @ tan)
                    if dot != 0.0:
                        runs.append(1 if dot > 0 else -1)
            if runs and sum(runs) != 0:
                judged[g] = True
                fwd[g] = sum(runs) > 0
        ok = (best_pred >= 0) & judged
        root = float(fwd[ok].mean()) if ok.any() else float("nan")
        scores.append(ThresholdScore(d, a, precision, recall, f1, sc, root))
    return _evaluation(scores, pred, gt, (spacing or min(d for d, _ in thresholds)) / n_sub)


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
        f"total length ratio {ev.total_length_ratio:.3f}; "
        f"length W1 {ev.length_wasserstein_mm:.3f} mm, histogram L1 {ev.length_hist_l1:.3f}"
    )
    lines.append(
        f"stacked (on another strand within 0.03 mm): {ev.stacked_share:.1%} of the predicted length, "
        f"{ev.gt_stacked_share:.1%} of the GT's"
    )
    lines.append(
        f"chained (from one hair's end on along another's): {ev.chained_share:.1%} of the predicted "
        f"strands, {ev.hand_overs} hand-overs"
    )
    return "\n".join(lines)
