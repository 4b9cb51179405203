"""Plain numpy geometry of (point, segment) pairs: the reference the compiled matcher in
``strandcap.eval._grid`` is tested against."""

from __future__ import annotations

import numpy as np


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
