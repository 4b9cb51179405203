"""A uniform grid over 3D points (numba) for radius queries inside kernels.

Hair lies in a thin shell over the skin, so almost all cells of a box around it are empty: the
grid stores only the occupied cells, as sorted cell keys with an index of where each (i, j)
column's cells begin, and a query finds a run of cells along the last axis with two short
binary searches inside its column (:func:`cell_span`). The cell stays the requested size at
any scale (a dense grid of a 4M-Gaussian beard at 0.2 mm would need 10^9 cells; before this
grid, cells grew to 0.68 mm there and each query scanned 40x the points it needed).
"""

from __future__ import annotations

import itertools

import numba
import numpy as np
from scipy.spatial import cKDTree

#: Upper bound on cells of the dense grid :func:`bucket_points` (the evaluation's segment grid)
#: and on the (i, j) columns of :class:`PointGrid`.
MAX_CELLS = 1 << 25


def ball_pairs(tree: cKDTree, centers: np.ndarray, radius: float, **kw) -> tuple[np.ndarray, np.ndarray]:
    """Every (query row, tree point) pair within ``radius``, from one batched
    ``query_ball_point``: rows [K], points [K] (each query's hits in the tree's order; ``kw``
    goes to the query, e.g. ``return_sorted=True``)."""
    hits = tree.query_ball_point(centers, radius, workers=-1, **kw)
    cnt = np.fromiter((len(h) for h in hits), np.int64, len(hits))
    rows = np.repeat(np.arange(len(hits)), cnt)
    return rows, np.fromiter(itertools.chain.from_iterable(hits), np.int64, int(cnt.sum()))


class PointGrid:
    """Points bucketed by occupied cell.

    ``order[cell_start[m]:cell_start[m + 1]]`` are the points of the cell whose key
    ``(i * dims[1] + j) * dims[2] + k`` is ``keys[m]``; ``keys`` is sorted, so the points of
    consecutive cells along the last axis are one contiguous run of ``order``, and within a cell
    points keep their input order. ``keys[col_start[c]:col_start[c + 1]]`` are the occupied
    cells of column ``c = i * dims[1] + j``.

    Args:
        points: ``(N, 3)`` positions, mm.
        cell: cell width, mm (at least the query radius, so a query visits 3^3 cells).
    """

    def __init__(self, points: np.ndarray, cell: float):
        pts = np.ascontiguousarray(points, np.float64)
        if len(pts):
            lo, hi = point_bounds(pts)
            lo, hi = lo - 1e-6, hi + 1e-6
        else:
            lo, hi = np.zeros(3), np.ones(3)
        cell = max(float(cell), 1e-6)
        # the column index holds one entry per (i, j): grow the cell only for absurd extents
        while np.prod(np.ceil((hi - lo)[:2] / cell) + 1) > MAX_CELLS:
            cell *= 1.5
        self.origin, self.cell = lo, cell
        self.dims = (np.ceil((hi - lo) / cell) + 1).astype(np.int64)
        self.order, self.keys, self.cell_start, self.col_start = _build_sparse(pts, lo, cell, self.dims)

    def arrays(self) -> tuple:
        """The grid as the tuple compiled kernels take: ``(order, cell_start, keys, col_start,
        origin, cell, dims)`` (see :func:`cell_block`, :func:`cell_span`)."""
        return (
            self.order,
            self.cell_start,
            self.keys,
            self.col_start,
            self.origin,
            float(self.cell),
            self.dims,
        )


@numba.njit(cache=True)
def point_bounds(pts):
    """``(lo (3,), hi (3,))``, the corners of the box around ``pts (N, 3)``, N > 0 (numpy's
    ``min(0)`` on an ``(N, 3)`` array strides across rows: 0.37 s on 4.4M points, this 0.02 s)."""
    lo = pts[0].copy()
    hi = pts[0].copy()
    for i in range(1, pts.shape[0]):
        for c in range(3):
            v = pts[i, c]
            if v < lo[c]:
                lo[c] = v
            elif v > hi[c]:
                hi[c] = v
    return lo, hi


@numba.njit(cache=True)
def cell_keys(pts, lo, cell, dims):
    """Cell key ``(i * dims[1] + j) * dims[2] + k`` of each point ``(N, 3)``."""
    n = pts.shape[0]
    key = np.empty(n, np.int64)
    for i in range(n):
        ci = int((pts[i, 0] - lo[0]) / cell)
        cj = int((pts[i, 1] - lo[1]) / cell)
        ck = int((pts[i, 2] - lo[2]) / cell)
        key[i] = (ci * dims[1] + cj) * dims[2] + ck
    return key


@numba.njit(cache=True)
def _build_sparse(pts, lo, cell, dims):
    """``(order, keys, cell_start, col_start)`` of :class:`PointGrid`: a counting sort of the
    points by (i, j) column, then a stable sort by k inside each column."""
    key = cell_keys(pts, lo, cell, dims)
    n = key.shape[0]
    n_cols = dims[0] * dims[1]
    order, col_count = _counting_sort(key // dims[2], n_cols)
    n_keys = 0
    keys = np.empty(n, np.int64)
    cell_start = np.empty(n + 1, np.int64)
    col_start = np.empty(n_cols + 1, np.int64)
    for c in range(n_cols):
        a, b = col_count[c], col_count[c + 1]
        col_start[c] = n_keys
        if b - a > 1:
            seg = order[a:b].copy()
            srt = np.argsort(key[seg], kind="mergesort")  # stable: input order within a cell
            order[a:b] = seg[srt]
        for q in range(a, b):
            if q == a or key[order[q]] != key[order[q - 1]]:
                keys[n_keys] = key[order[q]]
                cell_start[n_keys] = q
                n_keys += 1
    col_start[n_cols] = n_keys
    cell_start[n_keys] = n
    return order, keys[:n_keys].copy(), cell_start[: n_keys + 1].copy(), col_start


@numba.njit(cache=True, inline="always")
def cell_of(x, y, z, origin, cell):
    """``(i, j, k)`` of the cell holding the point (x, y, z) (may lie outside the grid)."""
    return int((x - origin[0]) / cell), int((y - origin[1]) / cell), int((z - origin[2]) / cell)


@numba.njit(cache=True, inline="always")
def cell_block(x, y, z, origin, cell, dims):
    """The 3^3 block of cells around the point (x, y, z), clipped to the grid: column ranges
    ``a0..a1 - 1``, ``b0..b1 - 1`` and the cell range ``c0..c1`` along the last axis (inclusive,
    as :func:`cell_span` takes it)."""
    ci, cj, ck = cell_of(x, y, z, origin, cell)
    a0, a1 = max(ci - 1, 0), min(ci + 2, dims[0])
    b0, b1 = max(cj - 1, 0), min(cj + 2, dims[1])
    return a0, a1, b0, b1, max(ck - 1, 0), min(ck + 1, dims[2] - 1)


@numba.njit(cache=True, inline="always")
def _lower_bound(keys, lo, hi, key):
    while lo < hi:
        mid = (lo + hi) >> 1
        if keys[mid] < key:
            lo = mid + 1
        else:
            hi = mid
    return lo


@numba.njit(cache=True, inline="always")
def cell_span(keys, cell_start, col_start, dims, i, j, k0, k1):
    """``(q0, q1)``: the run of ``order`` holding the points of cells ``(i, j, k0..k1)``."""
    col = i * dims[1] + j
    lo, hi = col_start[col], col_start[col + 1]
    if lo == hi or k0 > k1:
        return 0, 0
    row = col * dims[2]
    a = _lower_bound(keys, lo, hi, row + k0)
    b = _lower_bound(keys, a, hi, row + k1 + 1)
    return cell_start[a], cell_start[b]


@numba.njit(cache=True)
def _counting_sort(bucket, n_buckets):
    """Stable counting sort of items by ``bucket (N,)`` in ``[0, n_buckets)``:
    ``(order (N,), start (n_buckets + 1,))``, bucket b's items being ``order[start[b]:start[b + 1]]``."""
    n = bucket.shape[0]
    start = np.zeros(n_buckets + 1, np.int64)
    for i in range(n):
        start[bucket[i] + 1] += 1
    for c in range(n_buckets):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    order = np.empty(n, np.int64)
    for i in range(n):
        order[fill[bucket[i]]] = i
        fill[bucket[i]] += 1
    return order, start


@numba.njit(cache=True)
def bucket_points(pts, lo, cell, dims):
    """Counting sort of ``pts (N, 3)`` into a dense grid: ``(order (N,), cell_start (n_cells + 1,))``."""
    return _counting_sort(cell_keys(pts, lo, cell, dims), dims[0] * dims[1] * dims[2])


@numba.njit(cache=True, inline="always")
def _keep_nearest(q0, q1, x, y, z, pts, order, r2, near_k, near_d, n_near):
    """Insert the points ``order[q0:q1]`` within ``r2`` of (x, y, z) into the sorted buffer
    ``near_k / near_d`` of the nearest ``len(near_k)`` so far; returns its new fill."""
    n_max = near_k.shape[0]
    for q in range(q0, q1):
        k = order[q]
        ex, ey, ez = pts[k, 0] - x, pts[k, 1] - y, pts[k, 2] - z
        d2 = ex * ex + ey * ey + ez * ez
        if d2 > r2 or (n_near == n_max and d2 >= near_d[n_near - 1]):
            continue
        u = min(n_near, n_max - 1)
        while u > 0 and near_d[u - 1] > d2:
            near_d[u], near_k[u] = near_d[u - 1], near_k[u - 1]
            u -= 1
        near_d[u], near_k[u] = d2, k
        n_near = min(n_near + 1, n_max)
    return n_near


@numba.njit(cache=True)
def nearest_within(x, y, z, pts, order, keys, cell_start, col_start, origin, cell, dims, r2, near_k, near_d):
    """The nearest ``len(near_k)`` points of ``pts (N, 3)`` within sqrt(``r2``) of (x, y, z),
    written to ``near_k`` (indices) and ``near_d`` (squared distances) in increasing distance;
    returns how many were found. The grid may be finer than the radius: shells of cells are
    searched outward from the point's own cell, stopping once every unvisited point is farther
    than the last one kept (a shell L cells out lies at least L cells away) or than the radius,
    so a crowded neighbourhood is searched only as far as its nearest few."""
    ci, cj, ck = cell_of(x, y, z, origin, cell)
    n_near = 0
    shell = 0
    while True:
        for i in range(max(ci - shell, 0), min(ci + shell + 1, dims[0])):
            edge = i == ci - shell or i == ci + shell
            for j in range(max(cj - shell, 0), min(cj + shell + 1, dims[1])):
                k0, k1 = max(ck - shell, 0), min(ck + shell, dims[2] - 1)
                if edge or j == cj - shell or j == cj + shell:  # a face of the shell: whole run
                    q0, q1 = cell_span(keys, cell_start, col_start, dims, i, j, k0, k1)
                    n_near = _keep_nearest(q0, q1, x, y, z, pts, order, r2, near_k, near_d, n_near)
                else:  # inside the shell's footprint: its two end cells only
                    if ck - shell >= 0:
                        q0, q1 = cell_span(keys, cell_start, col_start, dims, i, j, ck - shell, ck - shell)
                        n_near = _keep_nearest(q0, q1, x, y, z, pts, order, r2, near_k, near_d, n_near)
                    if ck + shell <= dims[2] - 1:
                        q0, q1 = cell_span(keys, cell_start, col_start, dims, i, j, ck + shell, ck + shell)
                        n_near = _keep_nearest(q0, q1, x, y, z, pts, order, r2, near_k, near_d, n_near)
        covered = shell * cell  # every point within this distance has been visited
        if covered * covered >= r2 or (n_near == near_k.shape[0] and near_d[n_near - 1] <= covered * covered):
            return n_near
        if shell > max(dims[0], dims[1], dims[2]):  # the whole grid searched
            return n_near
        shell += 1


@numba.njit(parallel=True, cache=True)
def take_rows(a, order):
    """``a[order]`` for ``a (N, C)``, ``order (M,)``: a parallel gather (numpy's fancy indexing of
    an ``(N, 3)`` float array takes 0.4 s on 4.4M rows, this 0.05 s on 2 cores)."""
    out = np.empty((order.shape[0], a.shape[1]), a.dtype)
    for i in numba.prange(order.shape[0]):
        for c in range(a.shape[1]):
            out[i, c] = a[order[i], c]
    return out


@numba.njit(parallel=True, cache=True)
def put_rows(a, order):
    """The inverse of :func:`take_rows` for a permutation ``order (N,)``: ``out[order] = a``."""
    out = np.empty_like(a)
    for i in numba.prange(order.shape[0]):
        for c in range(a.shape[1]):
            out[order[i], c] = a[i, c]
    return out


def balanced_cell_runs(cell_start: np.ndarray, n_runs: int) -> np.ndarray:
    """Boundaries ``(R + 1,)`` splitting the occupied cells ``0 .. len(cell_start) - 1`` of a
    :class:`PointGrid` into at most ``n_runs`` runs of consecutive cells holding about equal
    numbers of points (``cell_start``: the grid's ``(K + 1,)`` point offsets), for kernels that
    give each thread whole cells."""
    n_cells = len(cell_start) - 1
    targets = np.linspace(0, cell_start[-1], max(int(n_runs), 1) + 1)
    runs = np.searchsorted(cell_start, targets, side="left")
    runs[0], runs[-1] = 0, n_cells
    return np.unique(np.clip(runs, 0, n_cells)).astype(np.int64)
