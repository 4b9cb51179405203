"""Tip continuation (strandcap's, after the paper's step III.3; beard and eyelash rules).

Where hairs converge, stage II traces the shared stretch once: the tracer follows one hair, and
crossing-aware suppression consumes the other's Gaussians there as redundant, so that hair's
strand stops where it meets the first one. Such a strand ends *on* another strand's middle and
runs into it at a shallow angle; a free hair tip does not. Tip continuation extends it along
that strand (the trusted neighbour), beside it (``TipConfig.side_mm``), as step III.3 completes
a flying root by following one backwards, by at most ``max_mm`` and never past the median
length of the strands rooted near its own root (neighbouring hairs grow to similar lengths).

On the synthetic long beard (33,500 hairs, stage-I-like input) the traced strands held only
86% of the hair's length; with tip continuation 92%, and the length distribution's W1 error fell
from 4.6 to 2.7 mm. Only about half of the added length stays on the hair the strand's tip was
on: 55-56% within 0.5 mm on the beards, 83% on the eyelash. The rest follows a neighbouring hair
of the same flow, within 1 mm (benchmarks/HISTORY.md, fourteenth session). On the eyebrow, whose
traces are already too long, the eyebrow rule leaves it off.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from strandcap.core import Strands, polyline
from strandcap.geometry.point_grid import ball_pairs


@dataclass
class TipConfig:
    """Tip continuation parameters (mm, degrees).

    Attributes:
        max_mm: longest continuation; 0 turns it off. Chosen: 10 mm, a fifth of a long beard
            hair (on the 33,500-hair long beard: SC at 1 mm / 90 deg 0.898 -> 0.901 with 10 mm,
            length W1 4.63 -> 2.68 mm).
        reach_mm: a tip continues only along a strand that passes within this of it (chosen:
            0.3 mm; on the dense beard 0.2 / 0.3 / 0.4 mm gave SC at 0.5 mm / 20 deg 0.938 /
            0.941 / 0.942 with 0.99x / 1.02x / 1.04x the hair's length, and with 0.5 mm more of
            the added hair lay on other hairs; the eyelash rule uses 0.2 mm).
        angle_deg: largest turn from the tip's direction into the strand it follows (chosen:
            30 deg; on the dense beard 20 / 30 / 40 deg gave SC at 1 mm / 90 deg 0.982 / 0.983
            / 0.983 with 1.015x / 1.025x / 1.029x the hair's length).
        window_mm: the directions are measured over this length.
        margin_mm: the followed strand must go on at least this far beyond the meeting point.
        neighbour_root_mm: the strands rooted within this of a strand's root set its length
            budget (their median length, the strand itself included).
        side_mm: the continuation runs beside the followed strand, not on it: a copy of its
            points moved by the tip's offset across it at the meeting point, at least this
            far (two converging hairs lie side by side, a hair's width apart). 0 keeps the
            tip's own offset. Before 2026-12-18 the continuation copied the followed strand's
            points themselves, which stacked the added length on that strand: on the
            stage-I-like dense beard 9% of the groom's length lay on another strand (the
            GT's: 1.6%; ``strandcap.eval.stacking``), with it 0.8%, SC unchanged. 0.06 mm,
            twice the stacking radius and about a beard hair's width.
    """

    max_mm: float = 10.0
    reach_mm: float = 0.3
    angle_deg: float = 30.0
    window_mm: float = 1.5
    margin_mm: float = 1.0
    neighbour_root_mm: float = 2.0
    side_mm: float = 0.06


def _index_at(arc, offsets, strand, target, side="left", end=0) -> np.ndarray:
    """Per query, the first point of ``strand`` whose arc length is at least ``target``
    (``side="right"``: above it), clipped to the strand's points (``end=1``: or one past its
    last): one ``searchsorted`` over all strands at once.

    Args:
        arc: ``(P,)`` arc length from each point's strand root, mm.
        offsets: ``(S + 1,)`` strand offsets.
        strand: ``(K,)`` strand of each query.
        target: ``(K,)`` arc length sought, mm.
    """
    span = float(arc.max()) + 1.0 if len(arc) else 1.0
    key = arc + polyline.strand_index(offsets) * span
    i = np.searchsorted(key, strand * span + np.clip(target, 0.0, span - 0.5), side=side)
    return np.clip(i, offsets[strand], offsets[strand + 1] - 1 + end)


def length_budget(s: Strands, radius_mm: float) -> np.ndarray:
    """``(S,)`` median length (mm) of the strands whose roots lie within ``radius_mm`` of each
    strand's root, itself included."""
    length = s.arc_lengths().astype(np.float64)
    roots = s.roots.astype(np.float64)
    rows, other = ball_pairs(cKDTree(roots), roots, radius_mm)
    vals = length[other]
    order = np.lexsort((vals, rows))
    rows, vals = rows[order], vals[order]
    cnt = np.bincount(rows, minlength=s.n_strands)
    start = np.cumsum(cnt) - cnt
    return 0.5 * (vals[start + (cnt - 1) // 2] + vals[start + cnt // 2])


def tip_candidates(s: Strands, cfg: TipConfig) -> tuple[np.ndarray, ...]:
    """The continuation of each extended strand: ``(strands [K], meeting point [K], stop [K],
    ahead [K])``; strand ``k`` gains the followed strand's points ``meeting + 1 .. stop - 1``
    (indices into ``s.points``; none where the budget is under one of its steps), and the
    followed strand's direction there runs from the meeting point to point ``ahead``
    (``cfg.window_mm`` on)."""
    empty = (np.zeros(0, np.int64),) * 4
    n = s.n_strands
    if cfg.max_mm <= 0 or n < 2:
        return empty
    pts = s.points.astype(np.float64)
    o = s.offsets
    sid = polyline.strand_index(o)
    arc = polyline.cumulative_arc_length(s.points, o)
    length = arc[o[1:] - 1]
    tips = o[1:] - 1
    back = _index_at(arc, o, np.arange(n), length - cfg.window_mm)
    back = np.minimum(back, np.maximum(tips - 1, o[:-1]))
    out = polyline.unit(pts[tips] - pts[back])  # the tip's direction, root to tip
    k, j = ball_pairs(cKDTree(pts), pts[tips], cfg.reach_mm)
    other = sid[j]
    keep = (other != k) & (length[other] - arc[j] >= cfg.margin_mm) & (s.counts[k] >= 2)
    keep &= np.sum((pts[j] - pts[tips[k]]) * out[k], 1) >= 0.0  # in front of the tip
    k, j, other = k[keep], j[keep], other[keep]
    ahead = _index_at(arc, o, other, arc[j] + cfg.window_mm)
    turn = np.degrees(np.arccos(np.clip(np.sum(out[k] * polyline.unit(pts[ahead] - pts[j]), 1), -1.0, 1.0)))
    good = turn <= cfg.angle_deg
    k, j, turn, ahead = k[good], j[good], turn[good], ahead[good]
    if not len(k):
        return empty
    first = np.lexsort((j, turn, k))  # per tip: the smallest turn, then the lowest index
    k, j, ahead = k[first], j[first], ahead[first]
    lead = np.r_[True, k[1:] != k[:-1]]
    k, j, ahead = k[lead], j[lead], ahead[lead]
    budget = np.minimum(cfg.max_mm, length_budget(s, cfg.neighbour_root_mm)[k] - length[k])
    take = budget > 1e-9
    k, j, ahead = k[take], j[take], ahead[take]
    stop = _index_at(arc, o, sid[j], arc[j] + budget[take], side="right", end=1)
    return k, j, stop, ahead


def side_offset(tip: np.ndarray, at: np.ndarray, ahead: np.ndarray, side_mm: float) -> np.ndarray:
    """``(K, 3)`` shift of a continuation: the tip's offset from the followed strand's meeting
    point ``at`` across that strand's direction (``at`` -> ``ahead``), lengthened to at least
    ``side_mm`` (where the tip lies on the strand, sideways along any direction across it).
    ``tip``, ``at``, ``ahead``: ``(K, 3)``, mm."""
    u = polyline.unit(ahead - at)
    off = tip - at
    off -= np.sum(off * u, 1, keepdims=True) * u
    n = np.linalg.norm(off, axis=1)
    flat = n < 1e-9
    if flat.any():  # any direction across u: u x (the axis least aligned with u)
        axis = np.eye(3)[np.argmin(np.abs(u[flat]), 1)]
        off[flat] = polyline.unit(np.cross(u[flat], axis))
        n[flat] = 1.0
    scale = np.where(flat, side_mm, np.maximum(n, side_mm) / np.maximum(n, 1e-12))
    return off * scale[:, None]


def continue_tips(s: Strands, cfg: TipConfig) -> tuple[Strands, int]:
    """Root-first strands ``s`` with their tips continued (see the module docstring):
    ``(strands, number continued)``. The added points are copies of the followed strand's
    (widths and colours too) moved beside it (``cfg.side_mm``); roots and their mesh
    attributes stay as they are."""
    k, j, stop, ahead = tip_candidates(s, cfg)
    if not len(k):
        return s, 0
    o = s.offsets
    pts = s.points.astype(np.float64)
    shift = side_offset(pts[o[k + 1] - 1], pts[j], pts[ahead], cfg.side_mm)
    extra = np.zeros(s.n_strands, np.int64)
    extra[k] = np.maximum(stop - (j + 1), 0)
    start = np.zeros(s.n_strands, np.int64)
    start[k] = j + 1
    # gather: each strand's own points, then its continuation
    seg_start = np.stack([o[:-1], start], 1).ravel()
    seg_len = np.stack([s.counts, extra], 1).ravel()
    total = int(seg_len.sum())
    first = np.cumsum(seg_len) - seg_len
    idx = np.arange(total) + np.repeat(seg_start - first, seg_len)
    counts = s.counts + extra
    offsets = np.zeros(s.n_strands + 1, np.int64)
    np.cumsum(counts, out=offsets[1:])
    kw = {name: getattr(s, name)[idx] for name in ("widths", "colors") if getattr(s, name) is not None}
    moved = np.zeros((s.n_strands, 3))
    moved[k] = shift
    points = s.points[idx].astype(np.float64)
    is_added = np.tile([False, True], s.n_strands)  # per gathered segment: own points, then added
    added = np.repeat(is_added, seg_len)
    points[added] += np.repeat(moved, extra, axis=0)
    points = points.astype(s.points.dtype)
    return s.replace(points=points, offsets=offsets, **kw), int((extra > 0).sum())


def continue_tips_reference(s: Strands, cfg: TipConfig) -> Strands:
    """The plain per-strand version :func:`continue_tips` is tested against (points only)."""
    if cfg.max_mm <= 0 or s.n_strands < 2:
        return s
    polys = [s.strand(i).astype(np.float64) for i in range(s.n_strands)]
    arcs = [np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))] for p in polys]
    roots = np.array([p[0] for p in polys])
    lengths = np.array([a[-1] for a in arcs])
    out_polys = []
    for b, (p, a) in enumerate(zip(polys, arcs, strict=True)):
        near = np.linalg.norm(roots - p[0], axis=1) <= cfg.neighbour_root_mm
        room = min(cfg.max_mm, float(np.median(lengths[near])) - a[-1])
        best = None
        if len(p) >= 2 and room > 1e-9:
            i = min(max(int(np.searchsorted(a, a[-1] - cfg.window_mm)), 0), len(p) - 2)
            out = polyline.unit(p[-1] - p[i])
            for q, (pq, aq) in enumerate(zip(polys, arcs, strict=True)):
                if q == b:
                    continue
                for jj in range(len(pq)):
                    if np.linalg.norm(pq[jj] - p[-1]) > cfg.reach_mm or aq[-1] - aq[jj] < cfg.margin_mm:
                        continue
                    if np.dot(pq[jj] - p[-1], out) < 0:
                        continue
                    ahead = min(int(np.searchsorted(aq, aq[jj] + cfg.window_mm)), len(pq) - 1)
                    follow = polyline.unit(pq[ahead] - pq[jj])
                    turn = np.degrees(np.arccos(np.clip(np.dot(out, follow), -1, 1)))
                    if turn <= cfg.angle_deg and (best is None or turn < best[0]):
                        best = (turn, q, jj)
        if best is not None:
            _, q, jj = best
            stop = int(np.searchsorted(arcs[q], arcs[q][jj] + room, side="right"))
            ahead = min(int(np.searchsorted(arcs[q], arcs[q][jj] + cfg.window_mm)), len(polys[q]) - 1)
            u = polyline.unit(polys[q][ahead] - polys[q][jj])
            off = p[-1] - polys[q][jj]
            off = off - np.dot(off, u) * u
            if np.linalg.norm(off) < 1e-9:
                off = polyline.unit(np.cross(u, np.eye(3)[np.argmin(np.abs(u))])) * cfg.side_mm
            else:
                off = off * max(np.linalg.norm(off), cfg.side_mm) / np.linalg.norm(off)
            p = np.vstack([p, polys[q][jj + 1 : stop] + off])
        out_polys.append(p)
    offsets = np.r_[0, np.cumsum([len(p) for p in out_polys])]
    return s.replace(points=np.concatenate(out_polys), offsets=offsets, widths=None, colors=None)
