"""Depth-tested rasterization of projected strand segments (numba), for mattes, ground-truth
orientation maps and hair depth maps of synthetic captures.

Each segment is a capsule of its projected width; a pixel's coverage by one segment is the
overlap of a 1-pixel box filter with that capsule (approximated by the distance from the pixel
centre). Coverages combine as independent occluders: alpha = 1 - prod(1 - a_i). Segments behind
the mesh (mesh depth + ``eps``) are hidden. The front-most segment covering a pixel with at
least ``min_cover`` of its peak coverage sets the pixel's orientation and depth.
"""

from __future__ import annotations

import numba
import numpy as np

from strandcap.core import polyline


@numba.njit(cache=True, nogil=True)
def _raster(p0, p1, z0, z1, half_w, mesh_depth, eps, min_cover, log_t, angle, depth):
    h, w = mesh_depth.shape
    for s in range(p0.shape[0]):
        ax, ay, bx, by = p0[s, 0], p0[s, 1], p1[s, 0], p1[s, 1]
        if not (np.isfinite(ax) and np.isfinite(ay) and np.isfinite(bx) and np.isfinite(by)):
            continue
        if z0[s] <= 0 or z1[s] <= 0:
            continue
        r = half_w[s]
        reach = max(r, 0.5) + 0.75
        x_lo = max(int(np.floor(min(ax, bx) - reach)), 0)
        x_hi = min(int(np.ceil(max(ax, bx) + reach)), w - 1)
        y_lo = max(int(np.floor(min(ay, by) - reach)), 0)
        y_hi = min(int(np.ceil(max(ay, by) + reach)), h - 1)
        dx, dy = bx - ax, by - ay
        ll = dx * dx + dy * dy
        theta = np.arctan2(dy, dx)
        if theta < 0:
            theta += np.pi
        if theta >= np.pi:
            theta -= np.pi
        for yy in range(y_lo, y_hi + 1):
            cy = yy + 0.5
            for xx in range(x_lo, x_hi + 1):
                cx = xx + 0.5
                t = 0.0
                if ll > 0:
                    t = ((cx - ax) * dx + (cy - ay) * dy) / ll
                    t = min(max(t, 0.0), 1.0)
                qx, qy = ax + t * dx - cx, ay + t * dy - cy
                dist = np.sqrt(qx * qx + qy * qy)
                # box-filtered coverage of a strip of width 2r at distance dist
                cover = min(dist + 0.5, r) - max(dist - 0.5, -r)
                cover = min(max(cover, 0.0), 1.0)
                if r < 0.5:
                    cover = min(cover, 2.0 * r)
                if cover <= 0:
                    continue
                z = z0[s] + t * (z1[s] - z0[s])
                if z > mesh_depth[yy, xx] + eps:
                    continue
                log_t[yy, xx] += np.log1p(-min(cover, 0.999))
                if cover >= min_cover * min(1.0, 2.0 * r) and z < depth[yy, xx]:
                    depth[yy, xx] = z
                    angle[yy, xx] = theta


def rasterize_strands(
    cameras,
    cam: int,
    strands,
    mesh_depth: np.ndarray,
    eps: float = 0.2,
    min_cover: float = 0.5,
    default_width: float = 0.07,
):
    """Hair coverage, orientation and depth of ``strands`` seen from view ``cam``.

    Args:
        mesh_depth: ``(H, W)`` z-depth of the head mesh in this view (inf = none), mm.
        eps: depth tolerance in mm before a segment counts as hidden by the skin.
    Returns:
        ``(alpha (H, W), angle (H, W), depth (H, W))``: coverage in [0, 1]; undirected 2D angle
        in [0, pi) from +x toward +y (NaN where no strand); hair z-depth (inf where none).
    """
    h, w = mesh_depth.shape
    uv, z = cameras.project(strands.points, cam)
    a = polyline.segment_starts(strands.offsets)
    b = a + 1
    widths = strands.widths if strands.widths is not None else np.full(strands.n_points, default_width)
    f = cameras.Ks[cam, 0, 0]
    zm = np.maximum(0.5 * (z[a] + z[b]), 1e-6)
    half_w = 0.5 * (0.5 * (widths[a] + widths[b])) * f / zm
    log_t = np.zeros((h, w))
    angle = np.full((h, w), np.nan)
    depth = np.full((h, w), np.inf)
    _raster(
        np.ascontiguousarray(uv[a]),
        np.ascontiguousarray(uv[b]),
        z[a].copy(),
        z[b].copy(),
        half_w.astype(np.float64),
        mesh_depth.astype(np.float64),
        float(eps),
        float(min_cover),
        log_t,
        angle,
        depth,
    )
    alpha = 1.0 - np.exp(log_t)
    return alpha.astype(np.float32), angle.astype(np.float32), depth.astype(np.float32)


def raster_reference(p0, p1, z0, z1, half_w, mesh_depth, eps=0.2, min_cover=0.5):
    """Plain numpy version of the kernel (one segment at a time over all pixels), for tests.

    Returns ``(alpha, angle, depth)`` like :func:`rasterize_strands`.
    """
    h, w = mesh_depth.shape
    jj, ii = np.mgrid[0:h, 0:w]
    cx, cy = ii + 0.5, jj + 0.5
    log_t = np.zeros((h, w))
    angle = np.full((h, w), np.nan)
    depth = np.full((h, w), np.inf)
    for s in range(len(p0)):
        (ax, ay), (bx, by) = p0[s], p1[s]
        dx, dy = bx - ax, by - ay
        ll = dx * dx + dy * dy
        t = np.clip(((cx - ax) * dx + (cy - ay) * dy) / ll, 0, 1) if ll > 0 else np.zeros((h, w))
        dist = np.hypot(ax + t * dx - cx, ay + t * dy - cy)
        r = half_w[s]
        cover = np.clip(np.minimum(dist + 0.5, r) - np.maximum(dist - 0.5, -r), 0, 1)
        if r < 0.5:
            cover = np.minimum(cover, 2 * r)
        # the kernel only visits pixels within reach of the segment's bounding box
        reach = max(r, 0.5) + 0.75
        box = (cx >= np.floor(min(ax, bx) - reach)) & (cx <= np.ceil(max(ax, bx) + reach) + 1)
        box &= (cy >= np.floor(min(ay, by) - reach)) & (cy <= np.ceil(max(ay, by) + reach) + 1)
        z = z0[s] + t * (z1[s] - z0[s])
        ok = box & (cover > 0) & (z <= mesh_depth + eps)
        log_t[ok] += np.log1p(-np.minimum(cover[ok], 0.999))
        front = ok & (cover >= min_cover * min(1.0, 2 * r)) & (z < depth)
        depth[front] = z[front]
        angle[front] = np.arctan2(dy, dx) % np.pi
    return 1 - np.exp(log_t), angle, depth
