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
of the strand that passes nearest it, within ``ASSIGN_MM`` (:func:`gaussian_region_codes`); and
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


def gaussian_region_codes(
    points: np.ndarray, s: Strands, codes: np.ndarray, assign_mm: float = ASSIGN_MM
) -> np.ndarray:
    """``(N,)`` int8 region code per Gaussian centre ``points (N, 3)`` mm: that of the strand
    of ``s`` whose point lies nearest, within ``assign_mm``; the fallback region beyond.
    ``codes``: ``(S,)`` the strands' codes (:func:`strand_region_codes`)."""
    out = np.full(len(points), region_code(FALLBACK_REGION), np.int8)
    if s.n_strands == 0 or len(points) == 0:
        return out
    dist, idx = cKDTree(s.points).query(points, distance_upper_bound=assign_mm, workers=-1)
    near = np.isfinite(dist)
    out[near] = codes[polyline.strand_index(s.offsets)[idx[near]]]
    return out


def gaussian_region_codes_reference(points, s: Strands, codes, assign_mm: float = ASSIGN_MM) -> np.ndarray:
    """Plain all-pairs version of :func:`gaussian_region_codes` (tests, small sets)."""
    out = np.full(len(points), region_code(FALLBACK_REGION), np.int8)
    sid = polyline.strand_index(s.offsets)
    for i, p in enumerate(np.asarray(points, np.float64)):
        d = np.linalg.norm(s.points.astype(np.float64) - p, axis=1)
        j = int(np.argmin(d)) if len(d) else -1
        if j >= 0 and d[j] <= assign_mm:
            out[i] = codes[sid[j]]
    return out
