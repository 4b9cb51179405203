"""Vectorised operations on ragged polylines (``points (P, 3)`` + ``offsets (S + 1,)``).

These are the numeric kernels behind :class:`strandcap.core.Strands`; they never loop in
Python over points or strands. Lengths are in the points' units (mm inside strandcap).
"""

from __future__ import annotations

import numpy as np


def counts_from_offsets(offsets: np.ndarray) -> np.ndarray:
    """Points per strand ``(S,)`` from ``offsets (S + 1,)``."""
    return np.diff(offsets)


def strand_index(offsets: np.ndarray) -> np.ndarray:
    """Strand id of every point ``(P,)``."""
    counts = np.diff(offsets)
    return np.repeat(np.arange(counts.size, dtype=np.int64), counts)


def gather_index(offsets: np.ndarray, select: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Point indices and new offsets for the strands ``select (K,)`` (in that order).

    Returns ``(point_index (P',), new_offsets (K + 1,))``.
    """
    select = np.asarray(select, dtype=np.int64)
    starts = offsets[:-1][select]
    counts = (offsets[1:] - offsets[:-1])[select]
    new_offsets = np.zeros(select.size + 1, dtype=np.int64)
    np.cumsum(counts, out=new_offsets[1:])
    # index = start of its strand + position inside the strand
    within = np.arange(new_offsets[-1], dtype=np.int64) - np.repeat(new_offsets[:-1], counts)
    return np.repeat(starts, counts) + within, new_offsets


def segment_starts(offsets: np.ndarray) -> np.ndarray:
    """Index of the first point of every segment ``(P - S,)``: each point but its strand's last
    (segment ``i`` runs from point ``starts[i]`` to ``starts[i] + 1``)."""
    n = int(offsets[-1]) if len(offsets) else 0
    last = np.zeros(n, bool)
    last[np.asarray(offsets[1:]) - 1] = True
    return np.flatnonzero(~last)


def segment_lengths(points: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Length of the segment that *ends* at each point ``(P,)``; 0 at each strand's first point."""
    if points.shape[0] == 0:
        return np.zeros(0, dtype=np.float64)
    d = np.zeros(points.shape[0], dtype=np.float64)
    d[1:] = np.linalg.norm(np.diff(points.astype(np.float64), axis=0), axis=1)
    d[offsets[:-1]] = 0.0
    return d


def cumulative_arc_length(points: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Arc length from the strand's first point to each point ``(P,)`` (float64)."""
    seg = segment_lengths(points, offsets)
    total = np.cumsum(seg)
    if total.size == 0:
        return total
    # subtract the running total at each strand's start
    base = total[offsets[:-1]]
    return total - np.repeat(base, np.diff(offsets))


def strand_arc_lengths(points: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Total arc length per strand ``(S,)`` (float64)."""
    seg = segment_lengths(points, offsets)
    if offsets.size <= 1:
        return np.zeros(0, dtype=np.float64)
    return np.add.reduceat(seg, offsets[:-1]) if seg.size else np.zeros(offsets.size - 1)


def _sample(points: np.ndarray, offsets: np.ndarray, targets: np.ndarray, sample_strand):
    """Points at arc-length ``targets (K,)`` along strands ``sample_strand (K,)``."""
    pts = points.astype(np.float64)
    c = cumulative_arc_length(points, offsets)
    lengths = c[offsets[1:] - 1]
    # A global, non-decreasing key: each strand's arc length shifted past all previous strands.
    base = np.zeros(lengths.size, dtype=np.float64)
    np.cumsum(lengths[:-1] + 1.0, out=base[1:])
    key = c + np.repeat(base, np.diff(offsets))
    t = np.clip(targets, 0.0, lengths[sample_strand])
    j = np.searchsorted(key, t + base[sample_strand], side="right") - 1
    lo = offsets[:-1][sample_strand]
    hi = np.maximum(offsets[1:][sample_strand] - 2, lo)  # last segment start
    j = np.clip(j, lo, hi)
    j1 = np.minimum(j + 1, offsets[1:][sample_strand] - 1)
    seg = c[j1] - c[j]
    w = np.where(seg > 0, (t - c[j]) / np.where(seg > 0, seg, 1.0), 0.0)
    w = np.clip(w, 0.0, 1.0)[:, None]
    return (pts[j] * (1.0 - w) + pts[j1] * w).astype(points.dtype)


def resample_count(points: np.ndarray, offsets: np.ndarray, n: int) -> np.ndarray:
    """Resample every strand to ``n`` points evenly spaced in arc length: ``(S * n, 3)``.

    Roots (first points) and tips (last points) are kept exactly.
    """
    if n < 2:
        raise ValueError(f"resampling needs at least 2 points per strand, got {n}")
    s = offsets.size - 1
    if s == 0:
        return np.zeros((0, 3), dtype=points.dtype)
    lengths = strand_arc_lengths(points, offsets)
    u = np.linspace(0.0, 1.0, n)
    targets = (lengths[:, None] * u[None, :]).reshape(-1)
    sid = np.repeat(np.arange(s), n)
    out = _sample(points, offsets, targets, sid)
    # exact end points (interpolation may round)
    out.reshape(s, n, 3)[:, 0] = points[offsets[:-1]]
    out.reshape(s, n, 3)[:, -1] = points[offsets[1:] - 1]
    return out


def resample_spacing(
    points: np.ndarray, offsets: np.ndarray, spacing: float
) -> tuple[np.ndarray, np.ndarray]:
    """Resample each strand with evenly spaced points no farther apart than ``spacing``.

    A strand of length L gets ``max(2, ceil(L / spacing) + 1)`` points (one-point strands stay
    one point). Returns ``(points (P', 3), offsets (S + 1,))``.
    """
    if not spacing > 0:
        raise ValueError(f"spacing must be positive, got {spacing}")
    s = offsets.size - 1
    if s == 0:
        return np.zeros((0, 3), dtype=points.dtype), np.zeros(1, dtype=np.int64)
    lengths = strand_arc_lengths(points, offsets)
    single = np.diff(offsets) == 1
    counts = np.maximum(2, np.ceil(lengths / spacing - 1e-9).astype(np.int64) + 1)
    counts[single] = 1
    new_offsets = np.zeros(s + 1, dtype=np.int64)
    np.cumsum(counts, out=new_offsets[1:])
    sid = np.repeat(np.arange(s), counts)
    k = np.arange(new_offsets[-1]) - new_offsets[:-1][sid]
    frac = k / np.maximum(counts[sid] - 1, 1)
    out = _sample(points, offsets, frac * lengths[sid], sid)
    out[new_offsets[1:] - 1] = points[offsets[1:] - 1]
    out[new_offsets[:-1]] = points[offsets[:-1]]
    return out, new_offsets


def bend_angles(points: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Angle between the segments into and out of every point, degrees ``(P,)``: NaN at each
    strand's first and last point (and where a segment has zero length)."""
    p = points.astype(np.float64)
    out = np.full(p.shape[0], np.nan)
    if p.shape[0] < 3:
        return out
    seg = np.diff(p, axis=0)
    length = np.linalg.norm(seg, axis=1)
    cos = np.sum(seg[1:] * seg[:-1], axis=1) / np.maximum(length[1:] * length[:-1], 1e-300)
    ang = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
    ang[(length[1:] == 0) | (length[:-1] == 0)] = np.nan
    out[1:-1] = ang
    out[np.asarray(offsets[:-1])] = np.nan
    out[np.asarray(offsets[1:]) - 1] = np.nan
    return out


def point_segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance from each point ``p (N, 3)`` to the segment ``a (N, 3)``-``b (N, 3)`` (a point
    where ``a == b``)."""
    ab = b - a
    den = np.einsum("nd,nd->n", ab, ab)
    t = np.einsum("nd,nd->n", p - a, ab) / np.where(den > 0, den, 1.0)
    t = np.clip(np.where(den > 0, t, 0.0), 0.0, 1.0)
    return np.linalg.norm(p - (a + t[:, None] * ab), axis=1)


def unit(v: np.ndarray) -> np.ndarray:
    """``v (..., 3)`` scaled to unit length along the last axis (zero vectors stay ~0)."""
    return v / (np.linalg.norm(v, axis=-1, keepdims=True) + 1e-12)


def tangents(points: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Unit tangent at every point ``(P, 3)``, pointing from root toward tip.

    Central differences inside a strand, one-sided at its ends; zero for one-point strands.
    """
    p = points.astype(np.float64)
    n = p.shape[0]
    if n == 0:
        return np.zeros((0, 3), dtype=points.dtype)
    starts = offsets[:-1]
    ends = offsets[1:] - 1
    nxt = np.minimum(np.arange(n) + 1, n - 1)
    prv = np.maximum(np.arange(n) - 1, 0)
    nxt[ends] = ends
    prv[starts] = starts
    t = p[nxt] - p[prv]
    norm = np.linalg.norm(t, axis=1, keepdims=True)
    return (t / np.where(norm > 0, norm, 1.0)).astype(points.dtype)


def reverse_index(offsets: np.ndarray, flip: np.ndarray) -> np.ndarray:
    """Point permutation ``(P,)`` that reverses the strands where ``flip (S,)`` is true."""
    sid = strand_index(offsets)
    idx = np.arange(offsets[-1], dtype=np.int64)
    f = flip[sid]
    start = offsets[:-1][sid]
    end = offsets[1:][sid] - 1
    idx[f] = (start + end - idx)[f]
    return idx


def smooth_reference(points: np.ndarray, offsets: np.ndarray, sigma: float, spacing: float):
    """Plain numpy version of :func:`resample_spacing` followed by
    :func:`strandcap.geometry.curves.smooth_uniform`: ``(points (P', 3), offsets)`` (for tests)."""
    pts, offs = resample_spacing(np.asarray(points, np.float64), offsets, spacing)
    r = int(np.ceil(3.0 * sigma / spacing))
    w = np.exp(-0.5 * (np.arange(-r, r + 1) * spacing / sigma) ** 2)
    w /= w.sum()
    out = pts.copy()
    for a, b in zip(offs[:-1], offs[1:], strict=True):
        n = b - a
        if n < 2:
            continue
        p = pts[a:b]
        ext = []
        for j in range(-r, n + r):  # point reflection past the ends, repeated while outside
            acc, sign = np.zeros(3), 1.0
            while j < 0 or j >= n:
                acc += sign * 2 * (p[0] if j < 0 else p[-1])
                j = -j if j < 0 else 2 * (n - 1) - j
                sign = -sign
            ext.append(acc + sign * p[j])
        ext = np.array(ext)
        for c in range(3):
            out[a:b, c] = np.convolve(ext[:, c], w, mode="valid")
    return out, offs
