"""Tracing each hair region with its own preset (``TracingConfig(region="auto")``; strandcap's:
the paper captures one region at a time, and a full-face capture holds several).

Which region a Gaussian belongs to is not read off its nearest mesh face: a mesh's labels mark
where hair grows, and the hair reaches past them (on the synthetic head 22% of the brow's
Gaussians and 8% of the lashes' lie nearest an unlabelled or hairless face, such as the eyeball
under a lash), and touching hairs of two regions join any patch of nearby Gaussians (the
synthetic head's upper lashes touch its brows). A traced strand knows better: it follows one
hair from root to tip. So stage II first traces every Gaussian with the fallback preset (the
beard's, as stage III's unlabelled places); each strand takes its region from the labels
(:func:`strandcap.geometry.hair_regions.strand_region_codes`); each Gaussian takes the region
of the strand that passes nearest it running its way, within ``ASSIGN_MM``
(:func:`gaussian_region_codes`, ``ALIGN_DEG``); and
the Gaussians of every region whose preset differs from the fallback's are traced again with
their own. :func:`gaussian_region_codes_reference` is the plain version the tests compare with.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from strandcap.core import Strands, polyline, region_code
from strandcap.geometry.hair_regions import FALLBACK_REGION

#: a Gaussian belongs to the region of the nearest traced strand within this, mm. Gaussians no
#: strand of the first pass follows (0.1-1% of the synthetic full face's) belong with the hair
#: around them all the same: the region's own preset may trace them. Farther ones (strays)
#: take the fallback region. On the synthetic full face (bench_tracing face) 0.5 mm left 0.3% of
#: the lashes' Gaussians and 0.1% of the brows' with the fallback, 3 mm 0.07% and 0.1%.
ASSIGN_MM = 3.0


#: a Gaussian with an axis takes the region of the nearest strand point whose tangent runs within
#: this of its axis (undirected, deg), among its ``ALIGN_NEIGHBOURS`` nearest within ``assign_mm``;
#: the nearest point where none does. Where two regions' hairs meet, the nearest strand point
#: can be the other region's: on the synthetic full face 25 brow Gaussians under the upper
#: lashes' tips lay nearest a lash, and the lash preset traced them into three short
#: lash-labelled strands across the brow (thirty-seventh session). A brow hair there runs
#: across the lashes, 60-90 deg from them.
ALIGN_DEG = 30.0
ALIGN_NEIGHBOURS = 16
#: Gaussians per batched query in :func:`gaussian_region_codes`
CHUNK = 200_000


def gaussian_region_codes(
    points: np.ndarray,
    s: Strands,
    codes: np.ndarray,
    assign_mm: float = ASSIGN_MM,
    axes: np.ndarray | None = None,
) -> np.ndarray:
    """``(N,)`` int8 region code per Gaussian centre ``points (N, 3)`` mm: that of the strand
    of ``s`` whose point lies nearest, within ``assign_mm``; the fallback region beyond.
    ``codes``: ``(S,)`` the strands' codes (:func:`strand_region_codes`). ``axes``: ``(N, 3)``
    unit axes of the Gaussians, or None; with them the nearest point counts among those whose
    strand runs along the axis (``ALIGN_DEG``)."""
    out = np.full(len(points), region_code(FALLBACK_REGION), np.int8)
    if s.n_strands == 0 or len(points) == 0:
        return out
    tree = cKDTree(s.points)
    sid = polyline.strand_index(s.offsets)
    if axes is None:
        dist, idx = tree.query(points, distance_upper_bound=assign_mm, workers=-1)
        near = np.isfinite(dist)
        out[near] = codes[sid[idx[near]]]
        return out
    k = min(ALIGN_NEIGHBOURS, s.n_points)
    tangents = polyline.tangents(s.points.astype(np.float64), s.offsets)
    cos_min = np.cos(np.radians(ALIGN_DEG))
    for lo in range(0, len(points), CHUNK):  # k neighbours each: bounded memory at millions
        hi = min(lo + CHUNK, len(points))
        dist, idx = tree.query(points[lo:hi], k=k, distance_upper_bound=assign_mm, workers=-1)
        dist, idx = dist.reshape(hi - lo, k), idx.reshape(hi - lo, k)
        found = np.isfinite(dist)
        safe = np.where(found, idx, 0)
        along = np.abs(np.einsum("nkc,nc->nk", tangents[safe], np.asarray(axes[lo:hi], np.float64)))
        aligned = found & (along >= cos_min)
        # columns come nearest first: the first aligned one, else the nearest found
        col = np.where(aligned.any(1), np.argmax(aligned, 1), 0)
        rows = np.flatnonzero(found[:, 0])
        out[lo + rows] = codes[sid[idx[rows, col[rows]]]]
    return out


def gaussian_region_codes_reference(
    points, s: Strands, codes, assign_mm: float = ASSIGN_MM, axes=None
) -> np.ndarray:
    """Plain all-pairs version of :func:`gaussian_region_codes` (tests, small sets)."""
    out = np.full(len(points), region_code(FALLBACK_REGION), np.int8)
    sid = polyline.strand_index(s.offsets)
    tangents = polyline.tangents(s.points.astype(np.float64), s.offsets)
    k = min(ALIGN_NEIGHBOURS, s.n_points)
    for i, p in enumerate(np.asarray(points, np.float64)):
        d = np.linalg.norm(s.points.astype(np.float64) - p, axis=1)
        order = [j for j in np.argsort(d, kind="stable")[:k] if d[j] <= assign_mm]
        if not order:
            continue
        pick = order[0]
        if axes is not None:
            aligned = [j for j in order if abs(tangents[j] @ axes[i]) >= np.cos(np.radians(ALIGN_DEG))]
            pick = aligned[0] if aligned else order[0]
        out[i] = codes[sid[pick]]
    return out
