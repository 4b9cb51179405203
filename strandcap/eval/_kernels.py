"""Geometry of (point, segment) pairs: the plain numpy version the compiled matcher in
``strandcap.eval._grid`` is tested against, and the compiled test the stacking and chaining
kernels share."""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True, inline="always")
def segment_near(i, e, pts, tan, sa, sb, cos_max):
    """Sample ``i`` (``pts``, unit ``tan``) against segment ``e`` (``sa`` -> ``sb``): ``(d2, arc)``,
    the squared distance to the segment and how far along it (mm) its closest point lies, or
    ``(inf, 0)`` where the segment is degenerate or runs more than ``arccos(cos_max)`` off the
    tangent (either way)."""
    dx, dy, dz = sb[e, 0] - sa[e, 0], sb[e, 1] - sa[e, 1], sb[e, 2] - sa[e, 2]
    ln2 = dx * dx + dy * dy + dz * dz
    if ln2 <= 0:
        return np.inf, 0.0
    ln = np.sqrt(ln2)
    if abs(dx * tan[i, 0] + dy * tan[i, 1] + dz * tan[i, 2]) < cos_max * ln:
        return np.inf, 0.0
    ex, ey, ez = pts[i, 0] - sa[e, 0], pts[i, 1] - sa[e, 1], pts[i, 2] - sa[e, 2]
    t = min(max((ex * dx + ey * dy + ez * dz) / ln2, 0.0), 1.0)
    ex, ey, ez = ex - t * dx, ey - t * dy, ez - t * dz
    return ex * ex + ey * ey + ez * ez, t * ln


def pair_geometry_reference(src, src_tan, seg_a, seg_b, seg_ta, seg_tb, rows, segs):
    """Per (src point, dst segment) pair: distance, segment parameter t and undirected angle
    (degrees) between the src tangent and the dst tangent interpolated at t."""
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
