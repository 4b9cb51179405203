"""Stacked hair: how much of a groom lies on top of another strand of the same groom.

F1 and SC do not see a hair traced twice: both copies match the GT hair, and the second copy is
one more chance for some strand to cover it. A groomer does: the stacked copy renders the hair
twice as dense and collides with itself in simulation. The *stacked share* of a set of strands
is the fraction of its length within ``radius_mm`` of another of its strands' polylines with
tangents within ``angle_deg``. Hairs of a real groom touch only here and there (the synthetic
grooms: 0.2-3% at 0.03 mm); a tracer that retraces hairs shows far more (benchmarks/HISTORY.md,
eighteenth session).

Both sides are the strands resampled every ``spacing_mm`` (so no segment is longer than that,
and a query looks at a few cells whatever the input's vertex spacing): each sample against the
other strands' resampled segments. :func:`stacked_share` is one compiled pass over a
:class:`~strandcap.geometry.PointGrid` of segment midpoints; :func:`stacked_share_reference`
is the plain numpy / KD-tree version.
"""

from __future__ import annotations

import numba
import numpy as np
from scipy.spatial import cKDTree

from strandcap.core import Strands, polyline
from strandcap.eval._kernels import segment_near
from strandcap.geometry.point_grid import PointGrid, cell_block, cell_span

#: Defaults: a third of the spacing of neighbouring brow hairs (0.1-0.15 mm), twice the scatter
#: of a traced path; tangents as the evaluation's tightest angle threshold allows.
STACK_RADIUS_MM = 0.03
STACK_ANGLE_DEG = 20.0
#: length resolution of the share (samples along each strand)
STACK_SPACING_MM = 0.1


def _samples(r: Strands):
    """Sample points ``(P, 3)``, unit tangents ``(P, 3)`` and strand ids ``(P,)`` of the
    resampled strands ``r``."""
    return (
        np.ascontiguousarray(r.points, np.float64),
        np.ascontiguousarray(r.tangents(), np.float64),
        np.repeat(np.arange(r.n_strands), r.counts).astype(np.int64),
    )


def _segments(s: Strands):
    """Segment starts ``(E, 3)``, ends ``(E, 3)`` and strand ids ``(E,)`` of ``s``."""
    a = polyline.segment_starts(s.offsets)
    sid = np.repeat(np.arange(s.n_strands), s.counts)[a]
    p = np.asarray(s.points, np.float64)
    return p[a], p[a + 1], sid.astype(np.int64)


def _prepare(s: Strands, spacing: float):
    """Samples and segments of ``s`` resampled every ``spacing`` mm (see :func:`_samples`,
    :func:`_segments`), or None where there is nothing to compare (fewer than two strands)."""
    if s.n_strands < 2:
        return None
    r = s.resample(spacing=spacing)
    pts, tan, sid = _samples(r)
    sa, sb, ssid = _segments(r)
    if not len(pts) or not len(sa):
        return None
    return pts, tan, sid, sa, sb, ssid


@numba.njit(parallel=True, cache=True)
def _stacked_flags(pts, tan, sid, sa, sb, ssid, grid_arrays, r, cos_max):
    """Whether each sample lies within r of another strand's segment running within the angle
    whose cosine is ``cos_max``: ``(P,)`` bool. ``grid_arrays`` is a PointGrid of the segment
    midpoints: (order, cell_start, keys, col_start, origin, cell, dims)."""
    order, start, keys, col_start, origin, cell, dims = grid_arrays
    n = pts.shape[0]
    out = np.zeros(n, np.bool_)
    r2 = r * r
    for i in numba.prange(n):
        px, py, pz = pts[i, 0], pts[i, 1], pts[i, 2]
        a0, a1, b0, b1, c0, c1 = cell_block(px, py, pz, origin, cell, dims)
        hit = False
        for a in range(a0, a1):
            if hit:
                break
            for b in range(b0, b1):
                if hit:
                    break
                q0, q1 = cell_span(keys, start, col_start, dims, a, b, c0, c1)
                for q in range(q0, q1):
                    e = order[q]
                    if ssid[e] == sid[i]:
                        continue
                    if segment_near(i, e, pts, tan, sa, sb, cos_max)[0] <= r2:
                        hit = True
                        break
        out[i] = hit
    return out


def stacked_share(
    s: Strands,
    radius_mm: float = STACK_RADIUS_MM,
    angle_deg: float = STACK_ANGLE_DEG,
    spacing_mm: float = STACK_SPACING_MM,
) -> float:
    """Fraction of the length of ``s`` (mm) lying within ``radius_mm`` of another strand of
    ``s`` whose segment there runs within ``angle_deg`` of it (either way); 0 for fewer than
    two strands. Measured on samples every ``spacing_mm`` against the other strands' segments."""
    prepared = _prepare(s, spacing_mm)
    if prepared is None:
        return 0.0
    pts, tan, sid, sa, sb, ssid = prepared
    half = 0.5 * float(np.linalg.norm(sb - sa, axis=1).max())
    # a segment within r of a sample has its midpoint within r + half its length
    grid = PointGrid(0.5 * (sa + sb), radius_mm + half)
    flags = _stacked_flags(
        pts,
        tan,
        sid,
        sa,
        sb,
        ssid,
        grid.arrays(),
        float(radius_mm),
        float(np.cos(np.radians(angle_deg))),
    )
    return float(flags.mean())


def stacked_share_reference(
    s: Strands,
    radius_mm: float = STACK_RADIUS_MM,
    angle_deg: float = STACK_ANGLE_DEG,
    spacing_mm: float = STACK_SPACING_MM,
) -> float:
    """Plain numpy version of :func:`stacked_share` (a KD-tree over segment midpoints)."""
    prepared = _prepare(s, spacing_mm)
    if prepared is None:
        return 0.0
    pts, tan, sid, sa, sb, ssid = prepared
    d = sb - sa
    ln = np.linalg.norm(d, axis=1)
    reach = radius_mm + 0.5 * float(ln.max())
    hits = cKDTree(0.5 * (sa + sb)).query_ball_point(pts, reach)
    flags = np.zeros(len(pts), bool)
    cos_max = np.cos(np.radians(angle_deg))
    for i, h in enumerate(hits):
        e = np.asarray(h, np.int64)
        e = e[(ssid[e] != sid[i]) & (ln[e] > 0)]
        if not len(e):
            continue
        u = d[e] / ln[e, None]
        e = e[np.abs(u @ tan[i]) >= cos_max]
        if not len(e):
            continue
        t = np.clip(np.einsum("ij,ij->i", pts[i] - sa[e], d[e]) / ln[e] ** 2, 0.0, 1.0)
        dist = np.linalg.norm(pts[i] - (sa[e] + t[:, None] * d[e]), axis=1)
        flags[i] = bool((dist <= radius_mm).any())
    return float(flags.mean())
