"""Exact neighbour matching of strand samples against strand segments on a uniform grid
(numba, parallel over source strands), with per-strand reductions done in the same pass.

For every source point, every destination segment within ``radius`` is examined (no k-nearest
truncation), so precision, recall, SC and root accuracy are exact.
"""

from __future__ import annotations

import numba
import numpy as np

from strandcap.geometry.point_grid import bucket_points

#: Upper bound on grid cells (the cell size grows past the radius to stay below it).
MAX_CELLS = 1 << 25
#: Distinct partner strands tracked per source strand (more are ignored for SC/root accuracy).
MAP_CAP = 8192


class SegmentGrid:
    """Destination segments bucketed by the cell of their midpoint.

    Attributes: ``packed (N, 16)`` float32 rows in cell order (strand id, arc index, -, start,
    direction, start/end tangents, squared length), ``cell_start (n_cells + 1,)``, ``origin``,
    ``cell``, ``dims``, ``reach``. Cells are as wide as the reach, so a query visits the 3^3
    cells around it, culled by distance.
    """

    def __init__(self, seg_a, seg_b, seg_ta, seg_tb, seg_strand, seg_index, radius: float):
        n = len(seg_a)
        lo, hi, max_len = _bounds(seg_a, seg_b) if n else (np.zeros(3), np.ones(3), 0.0)
        self.reach = radius + 0.5 * max_len  # a segment within radius has its midpoint in reach
        cell = max(self.reach, 1e-6)  # cells as wide as the reach: a 3^3 neighbourhood
        while np.prod(np.ceil((hi - lo) / cell) + 1) > MAX_CELLS:
            cell *= 1.5
        self.origin, self.cell = lo, cell
        self.dims = (np.ceil((hi - lo) / cell) + 1).astype(np.int64)
        self.packed, self.cell_start = _build(
            seg_a,
            seg_b,
            seg_ta,
            seg_tb,
            seg_strand.astype(np.int64),
            seg_index.astype(np.float64),
            lo,
            cell,
            self.dims,
        )


@numba.njit(cache=True)
def _bounds(a, b):
    lo = np.full(3, np.inf)
    hi = np.full(3, -np.inf)
    max_len = 0.0
    for i in range(a.shape[0]):
        d2 = 0.0
        for c in range(3):
            m = 0.5 * (a[i, c] + b[i, c])
            lo[c] = min(lo[c], m)
            hi[c] = max(hi[c], m)
            d2 += (b[i, c] - a[i, c]) ** 2
        max_len = max(max_len, np.sqrt(d2))
    return lo - 1e-6, hi + 1e-6, max_len


def _build(a, b, ta, tb, strand, index, lo, cell, dims):
    """Segments bucketed by the cell of their midpoint (counting sort), packed into one float32
    row of 16 per segment: strand id, arc index, -, start, direction, start/end tangents,
    squared length."""
    order, start = bucket_points(0.5 * (a + b), lo, cell, dims)
    return _pack(order, a, b, ta, tb, strand, index), start


@numba.njit(cache=True)
def _pack(order, a, b, ta, tb, strand, index):
    n = order.shape[0]
    packed = np.empty((n, 16), np.float32)
    for j in range(n):
        i = order[j]
        sq = 0.0
        for c in range(3):
            packed[j, 3 + c] = a[i, c]
            packed[j, 6 + c] = b[i, c] - a[i, c]
            packed[j, 9 + c] = ta[i, c]
            packed[j, 12 + c] = tb[i, c]
            sq += (b[i, c] - a[i, c]) ** 2
        packed[j, 15] = sq
        # ids ride in the same cache line (exact in float32 below 2^24)
        packed[j, 0] = strand[i]
        packed[j, 1] = index[i]
        packed[j, 2] = 0.0
    return packed


@numba.njit(parallel=True, cache=True)
def match_strands(src, grid, thresholds, out, strand_order):
    """Match every source point to destination segments and reduce per source strand.

    Arguments are tuples: ``src = (points, tangents, offsets)``, ``grid = (origin, cell, dims,
    cell_start, packed, reach)`` of a :class:`SegmentGrid`, ``thresholds = (dists, angles,
    radius, mode)``, ``out = (best_pred, matched, best_strand, best_count, forward, judged,
    dst_counts)``. Source strands are processed in ``strand_order`` (spatially sorted, so consecutive strands
    read neighbouring grid cells and stay in cache).

    mode 0 (GT -> pred): ``best_strand[t, s]``/``best_count[t, s]``: the destination strand that
    matches the most points of source strand s at threshold t.
    mode 1 (pred -> GT): for each GT strand g whose ``best_pred[t, g]`` is this source strand,
    ``forward[t, g]``: most of the source points whose closest match lies on g run the same way
    as g there (sign of the dot product of the directed tangents); ``judged[t, g]`` marks it
    decided (no tie).
    ``matched[t, i]`` flags source points matched at threshold t in both modes.
    """
    src_offsets = src[2]
    nt = thresholds[0].shape[0]
    dst_counts = out[6]
    n_strands = src_offsets.shape[0] - 1
    n_blocks = min(n_strands, 64)
    n_dst = dst_counts.shape[0]
    cap = min(MAP_CAP, n_dst)
    for blk in numba.prange(n_blocks):
        # per-block scratch, reused for every strand of the block
        keys = np.empty(cap, np.int64)
        cnt = np.zeros((nt, cap), np.int64)
        f_pos = np.full((nt, cap), -1, np.int64)
        l_pos = np.full((nt, cap), -1, np.int64)
        f_arc = np.zeros((nt, cap))
        l_arc = np.zeros((nt, cap))
        pt_strands = np.empty((nt, 256), np.int64)  # distinct passing strands at one point
        slot = np.full(n_dst, -1, np.int32)  # dst strand -> its entry in keys (dense map)
        stamp = np.full((nt, n_dst), -1, np.int32)  # last src point that matched dst strand
        n_pt = np.zeros(nt, np.int64)
        best_d = np.empty(nt)
        best_s = np.empty(nt, np.int64)
        best_arc = np.empty(nt)
        # contiguous strand ranges per block: neighbouring strands share grid cells in cache
        for r in range(blk * n_strands // n_blocks, (blk + 1) * n_strands // n_blocks):
            s = strand_order[r]
            _strand(
                s,
                src,
                grid,
                thresholds,
                out,
                (
                    keys,
                    cnt,
                    f_pos,
                    l_pos,
                    f_arc,
                    l_arc,
                    pt_strands,
                    n_pt,
                    best_d,
                    best_s,
                    best_arc,
                    slot,
                    stamp,
                ),
            )


@numba.njit(cache=True)
def _strand(s, src, grid, thresholds, out, scratch):
    """Match the points of source strand ``s`` and fold them into per-strand results."""
    pts, tans, src_offsets = src
    origin, cell, dims, cell_start, packed, reach = grid
    dists, angles, radius, mode = thresholds
    best_pred, matched, best_strand, best_count, forward, judged, dst_counts = out
    keys, cnt, f_pos, l_pos, f_arc, l_arc, pt_strands, n_pt, best_d, best_s, best_arc, slot, stamp = scratch
    nt = dists.shape[0]
    cap = keys.shape[0]
    n_keys = 0
    radius2 = radius * radius
    dists2 = dists * dists
    # angle < a  <=>  |cos| > cos(a); compare cosines, no arccos per pair
    cos_max = np.cos(np.radians(angles))
    cos2 = cos_max * cos_max
    for i in range(src_offsets[s], src_offsets[s + 1]):
        n_pt[:] = 0
        best_d[:] = np.inf
        best_s[:] = -1
        px, py, pz = pts[i, 0], pts[i, 1], pts[i, 2]
        sx, sy, sz = tans[i, 0], tans[i, 1], tans[i, 2]
        sn2 = sx * sx + sy * sy + sz * sz
        ci = int((px - origin[0]) / cell)
        cj = int((py - origin[1]) / cell)
        ck = int((pz - origin[2]) / cell)
        ox, oy, oz = origin[0], origin[1], origin[2]
        reach2 = reach * reach
        for di in range(max(ci - 1, 0), min(ci + 2, dims[0])):
            bx0 = ox + di * cell
            ddx = max(bx0 - px, 0.0, px - (bx0 + cell))
            for dj in range(max(cj - 1, 0), min(cj + 2, dims[1])):
                by0 = oy + dj * cell
                ddy = max(by0 - py, 0.0, py - (by0 + cell))
                for dk in range(max(ck - 1, 0), min(ck + 2, dims[2])):
                    bz0 = oz + dk * cell
                    ddz = max(bz0 - pz, 0.0, pz - (bz0 + cell))
                    if ddx * ddx + ddy * ddy + ddz * ddz > reach2:
                        continue  # this cell's midpoints are all out of reach
                    c = (di * dims[1] + dj) * dims[2] + dk
                    for j in range(cell_start[c], cell_start[c + 1]):
                        mx = packed[j, 3] + 0.5 * packed[j, 6] - px
                        my = packed[j, 4] + 0.5 * packed[j, 7] - py
                        mz = packed[j, 5] + 0.5 * packed[j, 8] - pz
                        if mx * mx + my * my + mz * mz > reach2:
                            continue
                        abx, aby, abz = packed[j, 6], packed[j, 7], packed[j, 8]
                        qx, qy, qz = px - packed[j, 3], py - packed[j, 4], pz - packed[j, 5]
                        den = packed[j, 15]
                        t = 0.0
                        if den > 0:
                            t = min(max((qx * abx + qy * aby + qz * abz) / den, 0.0), 1.0)
                        ex, ey, ez = qx - t * abx, qy - t * aby, qz - t * abz
                        d2 = ex * ex + ey * ey + ez * ez
                        if d2 > radius2:
                            continue
                        tx = packed[j, 9] * (1 - t) + packed[j, 12] * t
                        ty = packed[j, 10] * (1 - t) + packed[j, 13] * t
                        tz = packed[j, 11] * (1 - t) + packed[j, 14] * t
                        tn2 = tx * tx + ty * ty + tz * tz
                        dot = sx * tx + sy * ty + sz * tz
                        # a one-point strand has no tangent: it matches on distance alone
                        no_tan = sn2 == 0.0 or tn2 == 0.0
                        dd, nn = dot * dot, sn2 * tn2
                        g = int(packed[j, 0])
                        for th in range(nt):
                            # |cos| > c  <=>  dot^2 > c^2 |s|^2 |t|^2  (c >= 0), no sqrt per pair
                            ang_ok = no_tan or cos_max[th] < 0 or dd > cos2[th] * nn
                            if d2 <= dists2[th] and ang_ok:
                                matched[th, i] = True
                                if mode == 0:
                                    if stamp[th, g] != i and n_pt[th] < pt_strands.shape[1]:
                                        stamp[th, g] = i  # first match of strand g at point i
                                        pt_strands[th, n_pt[th]] = g
                                        n_pt[th] += 1
                                elif d2 < best_d[th]:
                                    best_d[th] = d2
                                    best_s[th] = g
                                    best_arc[th] = dot  # signed: do the two run the same way?
        # fold this point into the strand's map
        for th in range(nt):
            m = n_pt[th] if mode == 0 else (1 if best_s[th] >= 0 else 0)
            for q in range(m):
                g = pt_strands[th, q] if mode == 0 else best_s[th]
                k = slot[g]
                if k < 0:
                    if n_keys == cap:
                        continue  # more than MAP_CAP partner strands: ignore the rest
                    slot[g] = n_keys
                    keys[n_keys] = g
                    k = n_keys
                    n_keys += 1
                    for t2 in range(nt):
                        cnt[t2, k] = 0
                        f_pos[t2, k] = -1
                        f_arc[t2, k] = 0.0
                cnt[th, k] += 1
                if mode == 1 and best_arc[th] != 0.0:
                    # one vote per matched point: same or opposite running direction
                    f_arc[th, k] += 1.0 if best_arc[th] > 0.0 else -1.0
    for k in range(n_keys):
        slot[keys[k]] = -1  # leave the dense map empty for the block's next strand
    for th in range(nt):
        if mode == 0:
            bk, bc = -1, 0
            for k in range(n_keys):
                if cnt[th, k] > bc:
                    bc = cnt[th, k]
                    bk = keys[k]
            best_strand[th, s] = bk
            best_count[th, s] = bc
        else:
            for k in range(n_keys):
                g = keys[k]
                if cnt[th, k] > 0 and best_pred[th, g] == s and f_arc[th, k] != 0.0:
                    judged[th, g] = True
                    forward[th, g] = f_arc[th, k] > 0.0
