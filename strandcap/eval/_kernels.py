"""Compiled inner loops of the metrics (numba), with plain numpy references for the tests."""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(parallel=True, cache=True)
def pair_geometry(src, src_tan, seg_a, seg_b, seg_ta, seg_tb, rows, segs):
    """Per (src point, dst segment) pair: distance, segment parameter t and undirected angle
    (degrees) between the src tangent and the dst tangent interpolated at t."""
    m = rows.shape[0]
    dist = np.empty(m)
    tt = np.empty(m)
    ang = np.empty(m)
    for k in numba.prange(m):
        i, j = rows[k], segs[k]
        abx = seg_b[j, 0] - seg_a[j, 0]
        aby = seg_b[j, 1] - seg_a[j, 1]
        abz = seg_b[j, 2] - seg_a[j, 2]
        px = src[i, 0] - seg_a[j, 0]
        py = src[i, 1] - seg_a[j, 1]
        pz = src[i, 2] - seg_a[j, 2]
        den = abx * abx + aby * aby + abz * abz
        t = 0.0
        if den > 0:
            t = min(max((px * abx + py * aby + pz * abz) / den, 0.0), 1.0)
        qx, qy, qz = px - t * abx, py - t * aby, pz - t * abz
        dist[k] = np.sqrt(qx * qx + qy * qy + qz * qz)
        tt[k] = t
        tx = seg_ta[j, 0] * (1 - t) + seg_tb[j, 0] * t
        ty = seg_ta[j, 1] * (1 - t) + seg_tb[j, 1] * t
        tz = seg_ta[j, 2] * (1 - t) + seg_tb[j, 2] * t
        tn = np.sqrt(tx * tx + ty * ty + tz * tz)
        sx, sy, sz = src_tan[i, 0], src_tan[i, 1], src_tan[i, 2]
        sn = np.sqrt(sx * sx + sy * sy + sz * sz)
        if sn == 0.0 or tn == 0.0:
            ang[k] = 0.0  # a one-point strand has no tangent: match on distance alone
        else:
            c = abs(sx * tx + sy * ty + sz * tz) / (sn * tn)
            ang[k] = np.degrees(np.arccos(min(c, 1.0)))
    return dist, tt, ang


def pair_geometry_reference(src, src_tan, seg_a, seg_b, seg_ta, seg_tb, rows, segs):
    """Plain numpy version of :func:`pair_geometry`."""
    p, a, b = src[rows], seg_a[segs], seg_b[segs]
    ab = b - a
    den = np.einsum("nd,nd->n", ab, ab)
    t = np.where(den > 0, np.einsum("nd,nd->n", p - a, ab) / np.where(den > 0, den, 1.0), 0.0)
    t = np.clip(t, 0.0, 1.0)
    dist = np.linalg.norm(p - (a + t[:, None] * ab), axis=1)
    tan = seg_ta[segs] * (1 - t)[:, None] + seg_tb[segs] * t[:, None]
    tn = np.linalg.norm(tan, axis=1)
    st = src_tan[rows]
    sn = np.linalg.norm(st, axis=1)
    c = np.abs(np.einsum("nd,nd->n", st, tan)) / np.maximum(sn * tn, 1e-300)
    ang = np.degrees(np.arccos(np.clip(c, 0.0, 1.0)))
    ang[(sn == 0) | (tn == 0)] = 0.0
    return dist, t, ang


@numba.njit(cache=True)
def argmin_per_group(group, value, n_groups):
    """Index of the smallest ``value`` in each group ``0..n_groups-1`` (-1 for empty groups)."""
    best = np.full(n_groups, np.inf)
    idx = np.full(n_groups, -1, np.int64)
    for k in range(group.shape[0]):
        g = group[k]
        if value[k] < best[g]:
            best[g] = value[k]
            idx[g] = k
    return idx
