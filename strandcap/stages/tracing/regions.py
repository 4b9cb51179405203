"""Tracing each hair region with its own preset (``TracingConfig(region="auto")``; strandcap's:
the paper captures one region at a time, and a full-face capture holds several).

Which region a Gaussian belongs to is not read off its nearest mesh face: a mesh's labels mark
where hair grows, and the hair reaches past them (on the synthetic head 22% of the brow's
Gaussians and 8% of the lashes' lie nearest an unlabelled or hairless face, such as the eyeball
under a lash), and touching hairs of two regions join any patch of nearby Gaussians (the
synthetic head's upper lashes touch its brows). A traced strand knows better: it follows one
hair from root to tip. So stage II first traces every Gaussian with the fallback preset (the
beard's, as stage III's unlabelled places); each strand takes the region its points lie nearest
to, a point's vote weighted by how near the skin it lies (:func:`strand_region_codes`: a lash's
tip curls up toward the brow's faces, its root sits on the lid; a strand over unlabelled skin
takes the nearest labelled region within ``LABEL_REACH_MM``, as hair grows past its label);
each Gaussian takes the region of the strand that passes nearest it, within ``ASSIGN_MM``
(:func:`gaussian_region_codes`); and the Gaussians of every region whose preset differs from the
fallback's are traced again with their own. :func:`strand_region_codes_reference` and
:func:`gaussian_region_codes_reference` are the plain versions the tests compare with.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from strandcap.core import HAIR_REGIONS, HeadMesh, Strands, region_code
from strandcap.geometry.hair_regions import face_hair_codes, has_region_labels
from strandcap.geometry.mesh_query import MeshQuery

#: the region of strands and Gaussians that no labelled face tells (as stage III's unlabelled
#: places: the beard's rule is the most general prior)
FALLBACK_REGION = "beard"
#: a strand point's vote for its nearest face's region weighs exp(-distance / VOTE_MM): the
#: points on the skin decide, the tip of a hair standing off it hardly counts (mm)
VOTE_MM = 1.0
#: a strand whose points all lie nearest unlabelled or hairless faces votes with the nearest
#: faces whose label names a region, up to this far, mm: brows and beards reach past their
#: labels, a lash tip stands over the eye. Farther, it takes the fallback region.
LABEL_REACH_MM = 5.0
#: a Gaussian belongs to the region of the nearest traced strand within this, mm. Gaussians no
#: strand of the first pass follows (0.1-1% of the synthetic full face's) belong with the hair
#: around them all the same: the region's own preset may trace them. Farther ones (strays)
#: take the fallback region. On the synthetic full face (bench_tracing face) 0.5 mm left 0.3% of
#: the lashes' Gaussians and 0.1% of the brows' with the fallback, 3 mm 0.07% and 0.1%.
ASSIGN_MM = 3.0


def require_region_labels(mesh: HeadMesh | None) -> None:
    if mesh is None or not has_region_labels(mesh):
        raise ValueError("region 'auto' needs a head mesh with region labels; give the region instead")


def strand_region_codes(s: Strands, mesh: HeadMesh, query) -> np.ndarray:
    """``(S,)`` int8 hair region code per strand (an index into ``HAIR_REGIONS``): the region
    whose faces its points lie nearest to, each point's vote weighted by exp(-d / ``VOTE_MM``)
    with d its distance from the mesh, counting points nearest a face whose label names a
    region (ties: the earlier region in ``HAIR_REGIONS``). A strand with no such point votes
    with the faces whose label names a region nearest its points, within ``LABEL_REACH_MM``;
    the fallback region where none is.

    Args:
        s: traced strands, mm.
        mesh: head mesh with face labels (ValueError without).
        query: a ``MeshQuery`` of ``mesh``.
    """
    require_region_labels(mesh)
    if s.n_strands == 0:
        return np.zeros(0, np.int8)
    face_codes = face_hair_codes(mesh)
    hit = query.closest(s.points)
    votes = _votes(face_codes[hit.faces], hit.distance, s, np.ones(s.n_points, bool))
    unlabelled = votes.max(1) == 0
    if unlabelled.any() and (face_codes > 0).any():
        # those strands' points against the faces that name a region
        hair = np.flatnonzero(face_codes > 0)
        sub = MeshQuery(HeadMesh(mesh.vertices, mesh.faces[hair]))
        pts = np.isin(np.repeat(np.arange(s.n_strands), s.counts), np.flatnonzero(unlabelled))
        near = sub.closest(s.points[pts])
        codes = np.zeros(s.n_points, np.int64)
        dist = np.full(s.n_points, np.inf)
        codes[pts] = face_codes[hair[near.faces]]
        dist[pts] = near.distance
        votes[unlabelled] = _votes(codes, dist, s, dist <= LABEL_REACH_MM)[unlabelled]
    won = np.argmax(votes, 1).astype(np.int8)
    won[votes.max(1) == 0] = region_code(FALLBACK_REGION)
    return won


def _votes(codes, distance, s: Strands, counted) -> np.ndarray:
    """``(S, len(HAIR_REGIONS))`` summed votes: each point with ``counted`` votes for its
    ``codes`` with weight exp(-distance / VOTE_MM); code 0 (no region) casts none."""
    sid = np.repeat(np.arange(s.n_strands), s.counts)
    n_codes = len(HAIR_REGIONS)
    weight = np.where(counted, np.exp(-np.asarray(distance, np.float64) / VOTE_MM), 0.0)
    votes = np.bincount(sid * n_codes + codes, weights=weight, minlength=s.n_strands * n_codes)
    votes = votes.reshape(-1, n_codes)
    votes[:, 0] = 0.0
    return votes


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
    sid = np.repeat(np.arange(s.n_strands), s.counts)
    out[near] = codes[sid[idx[near]]]
    return out


def strand_region_codes_reference(s: Strands, mesh: HeadMesh, query) -> np.ndarray:
    """Plain per-strand version of :func:`strand_region_codes` (tests)."""
    require_region_labels(mesh)
    face_codes = face_hair_codes(mesh)
    hair = np.flatnonzero(face_codes > 0)
    sub = MeshQuery(HeadMesh(mesh.vertices, mesh.faces[hair])) if len(hair) else None
    out = np.zeros(s.n_strands, np.int8)
    for i in range(s.n_strands):
        hit = query.closest(s.strand(i))
        codes, dist = face_codes[hit.faces], np.asarray(hit.distance, np.float64)
        if not np.any(codes > 0) and sub is not None:
            near = sub.closest(s.strand(i))
            codes, dist = face_codes[hair[near.faces]], np.asarray(near.distance, np.float64)
            codes = np.where(dist <= LABEL_REACH_MM, codes, 0)
        weight = np.exp(-dist / VOTE_MM)
        count = [float(weight[codes == c].sum()) for c in range(len(HAIR_REGIONS))]
        best = max(range(1, len(count)), key=lambda c: (count[c], -c))
        out[i] = best if count[best] > 0 else region_code(FALLBACK_REGION)
    return out


def gaussian_region_codes_reference(points, s: Strands, codes, assign_mm: float = ASSIGN_MM) -> np.ndarray:
    """Plain all-pairs version of :func:`gaussian_region_codes` (tests, small sets)."""
    out = np.full(len(points), region_code(FALLBACK_REGION), np.int8)
    sid = np.repeat(np.arange(s.n_strands), s.counts)
    for i, p in enumerate(np.asarray(points, np.float64)):
        d = np.linalg.norm(s.points.astype(np.float64) - p, axis=1)
        j = int(np.argmin(d)) if len(d) else -1
        if j >= 0 and d[j] <= assign_mm:
            out[i] = codes[sid[j]]
    return out
