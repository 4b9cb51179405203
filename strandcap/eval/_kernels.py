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


@numba.njit(cache=True)
def group_pairs(rows, ok, dst_strand, dst_arc, dist, src_strand, closest_only):
    """Reduce candidate matches to (src strand, dst strand) pairs.

    ``rows`` are sorted src point ids (candidates of one point are contiguous) and
    ``src_strand[row]`` is non-decreasing. Per pair: the number of distinct src points matched,
    and the first/last such point with the dst arc parameter there. With ``closest_only`` a
    point contributes only its closest passing candidate. Returns arrays
    ``(src, dst, count, first_row, last_row, first_arc, last_arc)``.
    """
    m = rows.shape[0]
    out_s = np.empty(m, np.int64)
    out_d = np.empty(m, np.int64)
    out_c = np.empty(m, np.int64)
    out_f = np.empty(m, np.int64)
    out_l = np.empty(m, np.int64)
    out_fa = np.empty(m)
    out_la = np.empty(m)
    n_out = 0
    cap = 512
    keys = np.empty(cap, np.int64)
    cnt = np.empty(cap, np.int64)
    first = np.empty(cap, np.int64)
    last = np.empty(cap, np.int64)
    farc = np.empty(cap)
    larc = np.empty(cap)
    n_local = 0
    cur_strand = -1
    row_d = np.empty(64, np.int64)
    row_a = np.empty(64)
    row_best = np.empty(64)
    k = 0
    while k <= m:
        # flush a finished src strand
        if k == m or (src_strand[rows[k]] != cur_strand and cur_strand >= 0):
            for j in range(n_local):
                out_s[n_out] = cur_strand
                out_d[n_out] = keys[j]
                out_c[n_out] = cnt[j]
                out_f[n_out] = first[j]
                out_l[n_out] = last[j]
                out_fa[n_out] = farc[j]
                out_la[n_out] = larc[j]
                n_out += 1
            n_local = 0
            if k == m:
                break
        cur_strand = src_strand[rows[k]]
        r = rows[k]
        # distinct passing dst strands of this row (or its closest passing candidate)
        n_row = 0
        while k < m and rows[k] == r:
            if ok[k]:
                d = dst_strand[k]
                found = -1
                for q in range(n_row):
                    if row_d[q] == d:
                        found = q
                        break
                if found < 0 and n_row < 64:
                    row_d[n_row] = d
                    row_a[n_row] = dst_arc[k]
                    row_best[n_row] = dist[k]
                    n_row += 1
                elif found >= 0 and dist[k] < row_best[found]:
                    row_a[found] = dst_arc[k]
                    row_best[found] = dist[k]
            k += 1
        if closest_only and n_row > 1:
            b = 0
            for q in range(1, n_row):
                if row_best[q] < row_best[b]:
                    b = q
            row_d[0], row_a[0], row_best[0] = row_d[b], row_a[b], row_best[b]
            n_row = 1
        for q in range(n_row):
            d = row_d[q]
            found = -1
            for j in range(n_local):
                if keys[j] == d:
                    found = j
                    break
            if found < 0:
                if n_local == cap:  # grow the local map
                    cap *= 2
                    keys2 = np.empty(cap, np.int64)
                    cnt2 = np.empty(cap, np.int64)
                    first2 = np.empty(cap, np.int64)
                    last2 = np.empty(cap, np.int64)
                    farc2 = np.empty(cap)
                    larc2 = np.empty(cap)
                    keys2[:n_local] = keys[:n_local]
                    cnt2[:n_local] = cnt[:n_local]
                    first2[:n_local] = first[:n_local]
                    last2[:n_local] = last[:n_local]
                    farc2[:n_local] = farc[:n_local]
                    larc2[:n_local] = larc[:n_local]
                    keys, cnt, first, last, farc, larc = keys2, cnt2, first2, last2, farc2, larc2
                keys[n_local] = d
                cnt[n_local] = 1
                first[n_local] = r
                last[n_local] = r
                farc[n_local] = row_a[q]
                larc[n_local] = row_a[q]
                n_local += 1
            else:
                cnt[found] += 1
                last[found] = r
                larc[found] = row_a[q]
    return (
        out_s[:n_out],
        out_d[:n_out],
        out_c[:n_out],
        out_f[:n_out],
        out_l[:n_out],
        out_fa[:n_out],
        out_la[:n_out],
    )


def group_pairs_reference(rows, ok, dst_strand, dst_arc, dist, src_strand, closest_only):
    """Plain numpy version of :func:`group_pairs` (outputs sorted by (src, dst))."""
    k = np.flatnonzero(ok)
    r, d, a, di = rows[k], dst_strand[k], dst_arc[k], dist[k]
    # the closest candidate per (row, dst strand), or per row
    group = r if closest_only else r * (d.max() + 1 if d.size else 1) + d
    order = np.lexsort((di, group))
    first = np.ones(len(order), bool)
    first[1:] = group[order][1:] != group[order][:-1]
    sel = order[first]
    r, d, a = r[sel], d[sel], a[sel]
    s = src_strand[r]
    out = []
    for key in sorted(set(zip(s.tolist(), d.tolist(), strict=True))):
        m = (s == key[0]) & (d == key[1])
        rr, aa = r[m], a[m]
        i_f, i_l = np.argmin(rr), np.argmax(rr)
        out.append((key[0], key[1], m.sum(), rr[i_f], rr[i_l], aa[i_f], aa[i_l]))
    if not out:
        return tuple(np.zeros(0) for _ in range(7))
    return tuple(np.array(col) for col in zip(*out, strict=True))
