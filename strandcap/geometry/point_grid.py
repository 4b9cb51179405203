"""A uniform grid over 3D points (counting sort, numba) for radius queries inside kernels."""

from __future__ import annotations

import numba
import numpy as np

#: Upper bound on grid cells (cells grow past the requested size to stay below it).
MAX_CELLS = 1 << 25


class PointGrid:
    """Points bucketed by cell; ``order[cell_start[c]:cell_start[c+1]]`` are cell c's points.

    Args:
        points: ``(N, 3)`` positions, mm.
        cell: cell width, mm (at least the query radius, so a query visits 3^3 cells).
    """

    def __init__(self, points: np.ndarray, cell: float):
        pts = np.ascontiguousarray(points, np.float64)
        if len(pts):
            lo, hi = pts.min(0) - 1e-6, pts.max(0) + 1e-6
        else:
            lo, hi = np.zeros(3), np.ones(3)
        cell = max(float(cell), 1e-6)
        while np.prod(np.ceil((hi - lo) / cell) + 1) > MAX_CELLS:
            cell *= 1.5
        self.origin, self.cell = lo, cell
        self.dims = (np.ceil((hi - lo) / cell) + 1).astype(np.int64)
        self.order, self.cell_start = bucket_points(pts, lo, cell, self.dims)


@numba.njit(cache=True)
def bucket_points(pts, lo, cell, dims):
    """Counting sort of ``pts (N, 3)`` into cells: ``(order (N,), cell_start (n_cells + 1,))``."""
    n = pts.shape[0]
    key = np.empty(n, np.int64)
    for i in range(n):
        ci = int((pts[i, 0] - lo[0]) / cell)
        cj = int((pts[i, 1] - lo[1]) / cell)
        ck = int((pts[i, 2] - lo[2]) / cell)
        key[i] = (ci * dims[1] + cj) * dims[2] + ck
    n_cells = dims[0] * dims[1] * dims[2]
    start = np.zeros(n_cells + 1, np.int64)
    for i in range(n):
        start[key[i] + 1] += 1
    for c in range(n_cells):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    order = np.empty(n, np.int64)
    for i in range(n):
        order[fill[key[i]]] = i
        fill[key[i]] += 1
    return order, start
