"""Chained hair: predicted strands that run from the end of one GT hair on along another.

SC does not see two hairs joined end to end into one strand: the joined strand covers each of
them as well as two strands would. A groomer does: the second hair has no root on the skin,
it hangs from the first one's tip, a cut at 70% of the length from the root lands in the wrong
place, and the groom holds fewer, longer strands than the face has hairs (the paper's cutting
and simulation applications assume one strand per hair).

Each predicted strand, resampled every ``spacing_mm``, is labelled sample by sample with the GT
hair nearest to it (the nearest GT segment within ``radius_mm`` whose tangent is within
``angle_deg``, either way; unlabelled beyond; :class:`ChainLabels`). Runs of one hair at least
``min_run_mm`` long are kept (shorter ones, and unlabelled samples, are passed over, so a path
that wavers between two touching hairs is one run). A *hand-over* is a place where one kept run
follows another of a different hair, the first ending within ``end_mm`` of an end of its hair and the second
starting within ``end_mm`` of an end of its own: the strand leaves one hair where that hair
ends and goes on along another from where that one ends. A path that changes hairs mid-way
(what SC does penalise) is not a hand-over.

:func:`chaining` labels with one compiled pass over a :class:`~strandcap.geometry.PointGrid` of
the GT segments' midpoints; :func:`chaining_reference` is the plain KD-tree version.
:func:`cut_at_hand_overs` cuts every strand at its hand-overs (the groom with the chains undone:
what they cost or buy in SC).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numba
import numpy as np
from scipy.spatial import cKDTree

from strandcap.core import Strands, polyline
from strandcap.eval._kernels import segment_near
from strandcap.eval.stacking import _samples, _segments
from strandcap.geometry.point_grid import PointGrid, cell_block, cell_span


@dataclass(frozen=True)
class ChainLabels:
    """How predicted samples are labelled with GT hairs, and what counts as a hand-over.

    Attributes:
        radius_mm: a sample takes the nearest GT segment within this (0.1 mm: the eyebrow's
            tightest evaluation threshold).
        angle_deg: ... whose tangent is within this of the sample's, either way (10 deg).
        spacing_mm: both sets are resampled every this (0.1 mm).
        min_run_mm: runs of one hair shorter than this are passed over (1 mm: several brow
            hair widths, beyond the wavering of a path between touching hairs).
        end_mm: a run ending or starting within this of a hair's end is at that end (1 mm:
            stage I's Gaussians thin out over the last few tenths of a millimetre).
    """

    radius_mm: float = 0.1
    angle_deg: float = 10.0
    spacing_mm: float = 0.1
    min_run_mm: float = 1.0
    end_mm: float = 1.0

    @classmethod
    def at(cls, distance_mm: float, angle_deg: float) -> ChainLabels:
        """Labels at an evaluation threshold: its distance and angle, samples as fine as the
        distance but no finer than 0.25 mm (the beards label at 0.5 mm; their long beard then
        takes a quarter of the time of 0.1 mm samples). :func:`strandcap.eval.evaluate` labels
        at its tightest threshold so."""
        return cls(radius_mm=distance_mm, angle_deg=angle_deg, spacing_mm=min(distance_mm, 0.25))


@dataclass
class ChainStats:
    """How many predicted strands join GT hairs end to end.

    Attributes:
        n_strands: predicted strands.
        chained_strands: those with at least one hand-over.
        hand_overs: hand-overs over all strands (a strand joining three hairs has two).
        chained_share: ``chained_strands / n_strands`` (0 with no strands).
    """

    n_strands: int
    chained_strands: int
    hand_overs: int
    chained_share: float

    def to_dict(self) -> dict:
        return asdict(self)


def _gt_segments(gt: Strands, spacing: float):
    """Segments of ``gt`` resampled every ``spacing`` (:func:`strandcap.eval.stacking._segments`):
    starts, ends ``(E, 3)``, strand ids ``(E,)``, the arc length at each start ``(E,)`` and each
    GT strand's length ``(G,)``, mm."""
    r = gt.resample(spacing=spacing)
    sa, sb, sid = _segments(r)
    arc = polyline.cumulative_arc_length(r.points, r.offsets).astype(np.float64)
    return sa, sb, sid, arc[polyline.segment_starts(r.offsets)], r.arc_lengths().astype(np.float64)


def _pred_samples(pred: Strands, spacing: float):
    """Points ``(P, 3)`` and unit tangents ``(P, 3)`` of ``pred`` resampled every ``spacing``
    (:func:`strandcap.eval.stacking._samples`), and its offsets."""
    r = pred.resample(spacing=spacing)
    pts, tan, _ = _samples(r)
    return pts, tan, r.offsets


@numba.njit(parallel=True, cache=True)
def _nearest_hair(pts, tan, sa, sb, ssid, sarc, grid_arrays, r, cos_max):
    """Per sample: the GT strand of the nearest segment within r running within the angle whose
    cosine is ``cos_max`` (-1: none), and the arc length along it there, mm."""
    order, start, keys, col_start, origin, cell, dims = grid_arrays
    n = pts.shape[0]
    hair = np.full(n, -1, np.int64)
    arc = np.zeros(n)
    r2 = r * r
    for i in numba.prange(n):
        px, py, pz = pts[i, 0], pts[i, 1], pts[i, 2]
        best = r2
        a0, a1, b0, b1, c0, c1 = cell_block(px, py, pz, origin, cell, dims)
        for a in range(a0, a1):
            for b in range(b0, b1):
                q0, q1 = cell_span(keys, start, col_start, dims, a, b, c0, c1)
                for q in range(q0, q1):
                    e = order[q]
                    d2, along = segment_near(i, e, pts, tan, sa, sb, cos_max)
                    if d2 <= best:
                        best = d2
                        hair[i] = ssid[e]
                        arc[i] = sarc[e] + along
    return hair, arc


def _nearest_hair_reference(pts, tan, sa, sb, ssid, sarc, r, cos_max):
    """Plain version of :func:`_nearest_hair` (a KD-tree over the segment midpoints)."""
    d = sb - sa
    ln = np.linalg.norm(d, axis=1)
    reach = r + 0.5 * float(ln.max())
    hits = cKDTree(0.5 * (sa + sb)).query_ball_point(pts, reach)
    hair = np.full(len(pts), -1, np.int64)
    arc = np.zeros(len(pts))
    for i, h in enumerate(hits):
        e = np.asarray(h, np.int64)
        e = e[ln[e] > 0]
        e = e[np.abs((d[e] / ln[e, None]) @ tan[i]) >= cos_max]
        if not len(e):
            continue
        t = np.clip(np.einsum("ij,ij->i", pts[i] - sa[e], d[e]) / ln[e] ** 2, 0.0, 1.0)
        dist = np.linalg.norm(pts[i] - (sa[e] + t[:, None] * d[e]), axis=1)
        k = int(np.argmin(dist))
        if dist[k] <= r:
            hair[i] = ssid[e[k]]
            arc[i] = sarc[e[k]] + t[k] * ln[e[k]]
    return hair, arc


@numba.njit(cache=True)
def _hand_overs(hair, arc, offsets, gt_length, min_run, end_mm):
    """Per strand: the number of hand-overs ``(S,)`` and where to cut for each, a sample index
    midway between the two runs ``(H,)``, in strand order."""
    n = offsets.shape[0] - 1
    count = np.zeros(n, np.int64)
    cuts = np.empty(hair.shape[0], np.int64)
    n_cuts = 0
    for s in range(n):
        lo, hi = offsets[s], offsets[s + 1]
        prev_hair, prev_last = -1, -1  # the last kept run: its hair and last sample
        i = lo
        while i < hi:
            h = hair[i]
            if h < 0:
                i += 1
                continue
            j = i
            while j + 1 < hi and hair[j + 1] == h:
                j += 1
            # a run of one hair: kept when long enough (its ends' samples span min_run)
            if j - i + 1 >= min_run:
                if h != prev_hair and prev_hair >= 0:
                    ea = arc[prev_last]
                    eb = arc[i]
                    at_end_a = min(ea, gt_length[prev_hair] - ea) <= end_mm
                    at_end_b = min(eb, gt_length[h] - eb) <= end_mm
                    if at_end_a and at_end_b:
                        count[s] += 1
                        cuts[n_cuts] = (prev_last + i) // 2
                        n_cuts += 1
                prev_hair, prev_last = h, j
            i = j + 1
    return count, cuts[:n_cuts].copy()


def _hand_overs_reference(hair, arc, offsets, gt_length, min_run, end_mm):
    """Plain version of :func:`_hand_overs`."""
    count = np.zeros(len(offsets) - 1, np.int64)
    cuts = []
    for s in range(len(offsets) - 1):
        lo, hi = int(offsets[s]), int(offsets[s + 1])
        runs = []  # [hair, first, last] of each kept run
        i = lo
        while i < hi:
            if hair[i] < 0:
                i += 1
                continue
            j = i
            while j + 1 < hi and hair[j + 1] == hair[i]:
                j += 1
            if j - i + 1 >= min_run:
                if runs and runs[-1][0] == hair[i]:
                    runs[-1][2] = j  # the same hair again after a short detour
                else:
                    runs.append([int(hair[i]), i, j])
            i = j + 1
        for (ha, _, la), (hb, fb, _) in zip(runs[:-1], runs[1:], strict=True):
            ea, eb = arc[la], arc[fb]
            if min(ea, gt_length[ha] - ea) <= end_mm and min(eb, gt_length[hb] - eb) <= end_mm:
                count[s] += 1
                cuts.append((la + fb) // 2)
    return count, np.asarray(cuts, np.int64)


def _label(pred, gt, labels: ChainLabels, reference: bool):
    radius_mm = float(labels.radius_mm)
    pts, tan, offsets = _pred_samples(pred, labels.spacing_mm)
    sa, sb, ssid, sarc, gt_length = _gt_segments(gt, labels.spacing_mm)
    cos_max = float(np.cos(np.radians(labels.angle_deg)))
    if not len(sa) or not len(pts):
        return pts, offsets, np.full(len(pts), -1, np.int64), np.zeros(len(pts)), gt_length
    if reference:
        hair, arc = _nearest_hair_reference(pts, tan, sa, sb, ssid, sarc, radius_mm, cos_max)
    else:
        half = 0.5 * float(np.linalg.norm(sb - sa, axis=1).max())
        grid = PointGrid(0.5 * (sa + sb), radius_mm + half)  # a segment within r: midpoint within r + half
        hair, arc = _nearest_hair(pts, tan, sa, sb, ssid, sarc, grid.arrays(), radius_mm, cos_max)
    return pts, offsets, hair, arc, gt_length


def _run(pred, gt, labels: ChainLabels, reference: bool = False):
    pts, offsets, hair, arc, gt_length = _label(pred, gt, labels, reference)
    # a run of k samples spans (k - 1) spacings
    min_run = int(np.ceil(labels.min_run_mm / labels.spacing_mm - 1e-9)) + 1
    fn = _hand_overs_reference if reference else _hand_overs
    count, cuts = fn(hair, arc, offsets, gt_length, min_run, float(labels.end_mm))
    return pts, offsets, count, cuts


def _stats(count: np.ndarray) -> ChainStats:
    n = len(count)
    chained = int((count > 0).sum())
    return ChainStats(n, chained, int(count.sum()), chained / n if n else 0.0)


def strand_hand_overs(pred: Strands, gt: Strands, labels: ChainLabels = ChainLabels()) -> np.ndarray:
    """``(S,)`` int64: the number of hand-overs along each strand of ``pred`` (see
    :func:`chaining`); > 0 marks a chained strand, e.g. to draw it."""
    return _run(pred, gt, labels)[2]


def chaining(pred: Strands, gt: Strands, labels: ChainLabels = ChainLabels()) -> ChainStats:
    """How many strands of ``pred`` join hairs of ``gt`` end to end (see the module's
    docstring). The default labels are the eyebrow's tightest evaluation threshold (0.1 mm,
    10 deg); :func:`strandcap.eval.evaluate` takes the region's (:meth:`ChainLabels.at`)."""
    return _stats(strand_hand_overs(pred, gt, labels))


def chaining_reference(pred: Strands, gt: Strands, labels: ChainLabels = ChainLabels()) -> ChainStats:
    """Plain version of :func:`chaining` (KD-tree labels, a Python loop over runs)."""
    return _stats(_run(pred, gt, labels, reference=True)[2])


def cut_at_hand_overs(pred: Strands, gt: Strands, labels: ChainLabels = ChainLabels()) -> Strands:
    """``pred`` resampled every ``labels.spacing_mm`` and cut at every hand-over (one sample dropped
    at each cut): the groom with its chains undone, to measure what they do to the scores.
    Per-strand attributes are not carried (the pieces are ungrounded)."""
    pts, offsets, _, cuts = _run(pred, gt, labels)
    if not len(pts):
        return Strands.empty()
    keep = np.ones(len(pts), bool)
    keep[cuts] = False
    starts = np.zeros(len(pts), bool)
    starts[offsets[:-1]] = True
    starts[np.minimum(cuts + 1, len(pts) - 1)] = True
    new_id = np.cumsum(starts) - 1
    kept = np.flatnonzero(keep)
    ids = new_id[kept]
    # pieces of fewer than two points are dropped
    n_per = np.bincount(ids, minlength=int(new_id[-1]) + 1)
    good = n_per[ids] >= 2
    kept, ids = kept[good], ids[good]
    counts = np.bincount(ids)
    counts = counts[counts > 0]
    return Strands(pts[kept].astype(np.float32), np.r_[0, np.cumsum(counts)])
