"""Compiled curve utilities (numba) for large strand sets; ``strandcap.core.polyline`` holds the
plain numpy versions they are tested against."""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True)
def _resample_counts(points, offsets, spacing):
    s = offsets.shape[0] - 1
    lengths = np.zeros(s)
    counts = np.empty(s, np.int64)
    for k in range(s):
        a, b = offsets[k], offsets[k + 1]
        L = 0.0
        for i in range(a + 1, b):
            d = 0.0
            for c in range(3):
                d += (points[i, c] - points[i - 1, c]) ** 2
            L += np.sqrt(d)
        lengths[k] = L
        if b - a == 1:
            counts[k] = 1
        else:
            counts[k] = max(2, int(np.ceil(L / spacing - 1e-9)) + 1)
    return lengths, counts


@numba.njit(parallel=True, cache=True)
def _resample_fill(points, offsets, lengths, new_offsets, out):
    s = offsets.shape[0] - 1
    for k in numba.prange(s):
        a, b = offsets[k], offsets[k + 1]
        o, n = new_offsets[k], new_offsets[k + 1] - new_offsets[k]
        if n == 1:
            for c in range(3):
                out[o, c] = points[a, c]
            continue
        step = lengths[k] / (n - 1)
        seg = a  # current segment start
        seg_start = 0.0  # arc length at points[seg]
        seg_len = 0.0
        if b - a > 1:
            d = 0.0
            for c in range(3):
                d += (points[a + 1, c] - points[a, c]) ** 2
            seg_len = np.sqrt(d)
        for j in range(n):
            t = j * step if j < n - 1 else lengths[k]
            while seg < b - 2 and seg_start + seg_len < t:
                seg_start += seg_len
                seg += 1
                d = 0.0
                for c in range(3):
                    d += (points[seg + 1, c] - points[seg, c]) ** 2
                seg_len = np.sqrt(d)
            w = 0.0 if seg_len <= 0 else min(max((t - seg_start) / seg_len, 0.0), 1.0)
            for c in range(3):
                out[o + j, c] = points[seg, c] * (1.0 - w) + points[seg + 1, c] * w
        for c in range(3):  # exact ends
            out[o, c] = points[a, c]
            out[o + n - 1, c] = points[b - 1, c]


def resample_spacing(points: np.ndarray, offsets: np.ndarray, spacing: float):
    """Compiled :func:`strandcap.core.polyline.resample_spacing`: ``(points (P', 3), offsets)``."""
    if not spacing > 0:
        raise ValueError(f"spacing must be positive, got {spacing}")
    pts = np.ascontiguousarray(points, np.float64)
    offsets = np.ascontiguousarray(offsets, np.int64)
    lengths, counts = _resample_counts(pts, offsets, float(spacing))
    new_offsets = np.zeros(len(counts) + 1, np.int64)
    np.cumsum(counts, out=new_offsets[1:])
    out = np.empty((int(new_offsets[-1]), 3))
    _resample_fill(pts, offsets, lengths, new_offsets, out)
    return out, new_offsets


def gaussian_taps(sigma: float, spacing: float) -> np.ndarray:
    """``(2R + 1,)`` normalised Gaussian weights at offsets -R..R samples, R = ceil(3 sigma / spacing)."""
    r = int(np.ceil(3.0 * sigma / spacing))
    w = np.exp(-0.5 * (np.arange(-r, r + 1) * spacing / sigma) ** 2)
    return w / w.sum()


@numba.njit(cache=True, inline="always")
def _reflected(points, a, b, idx, c):
    """Coordinate ``c`` of sample ``idx`` of the strand ``points[a:b]`` (at least two points),
    extended past its ends by point reflection (x -> 2 end - x, repeated for strands shorter
    than the kernel), which keeps the ends in place and straight lines straight."""
    acc, sign = 0.0, 1.0
    while idx < a or idx >= b:
        if idx < a:
            acc += sign * 2.0 * points[a, c]
            idx = 2 * a - idx
        else:
            acc += sign * 2.0 * points[b - 1, c]
            idx = 2 * (b - 1) - idx
        sign = -sign
    return acc + sign * points[idx, c]


@numba.njit(parallel=True, cache=True)
def _smooth_fill(points, offsets, taps, out):
    r = (taps.shape[0] - 1) // 2
    for k in numba.prange(offsets.shape[0] - 1):
        a, b = offsets[k], offsets[k + 1]
        if b - a < 2:  # a one-point strand stays as it is
            for c in range(3):
                out[a, c] = points[a, c]
            continue
        for i in range(a, b):
            for c in range(3):
                acc = 0.0
                for t in range(-r, r + 1):
                    acc += taps[t + r] * _reflected(points, a, b, i + t, c)
                out[i, c] = acc


def smooth_uniform(points: np.ndarray, offsets: np.ndarray, sigma: float, spacing: float) -> np.ndarray:
    """Gaussian smoothing of strands already sampled every ``spacing`` mm: ``(P, 3)`` float64,
    each point the ``sigma``-mm Gaussian average of its strand, extended past its ends by point
    reflection (the ends stay where they are, and no strand shortens).
    :func:`strandcap.core.polyline.smooth_reference` is the plain version (resampling first)."""
    if not sigma > 0 or not spacing > 0:
        raise ValueError(f"sigma and spacing must be positive, got {sigma} and {spacing}")
    pts = np.ascontiguousarray(points, np.float64)
    out = np.empty_like(pts)
    _smooth_fill(
        pts, np.ascontiguousarray(offsets, np.int64), gaussian_taps(float(sigma), float(spacing)), out
    )
    return out
