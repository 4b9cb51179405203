"""Hair regions from a head mesh's face labels (``HeadMesh.face_regions`` / ``region_names``).

A label names a part of the face (``"eyebrow_l"``, ``"upper_lid_r"``, ``"chin"``); the hair
region it stands for (eyelash, eyebrow, mustache, stubble, beard) comes from
:data:`LABEL_ALIASES` after any side suffix. Labels that stand for no hair region (``"skin"``,
``"eye_l"``) and unlabelled faces have none. Stage II traces each region with its preset
(``TracingConfig(region="auto")``) and stage III grounds each with its rule
(``GroundingConfig(region="auto")``); both take a strand's region from
:func:`strand_region_codes`: the region its points lie nearest to, weighted toward the points on
the skin (a lash's tip curls up toward the brow's faces while its root sits on the lid; a
strand with an end on the lids is a lash, ``LID_END_MM``), for
a strand over unlabelled skin the nearest labelled region within ``LABEL_REACH_MM`` (hair grows
past its label), and for a strand that floats off the skin the region of the strands around it
(``FLOAT_MM``). :func:`strand_region_codes_reference` is the plain version the tests compare
with.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from strandcap.core import HAIR_REGIONS, HeadMesh, Strands, polyline, region_code
from strandcap.geometry.mesh_query import MeshQuery

#: Mesh label names (lower case, before any ``_l``/``_r``/``.L`` suffix) that mean a hair region.
LABEL_ALIASES = {
    "eyelash": "eyelash",
    "lash": "eyelash",
    "lashes": "eyelash",
    "lash_strip": "eyelash",
    "lashstrip": "eyelash",
    "lashstrip_upper": "eyelash",
    "lashstrip_lower": "eyelash",
    "lid": "eyelash",
    "upper_lid": "eyelash",
    "lower_lid": "eyelash",
    "eyebrow": "eyebrow",
    "brow": "eyebrow",
    "mustache": "mustache",
    "moustache": "mustache",
    "stubble": "stubble",
    "beard": "beard",
    "chin": "beard",
    "jaw": "beard",
    "cheek": "beard",
    "cheeks": "beard",
    "neck": "beard",
}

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

#: a strand with an end this near a face of the lids (mm) is a lash, whatever its other points
#: vote: lashes alone grow from the lid margin, while a long upper lash can curl back until its
#: tip lies on the skin under the brow, where the brow's faces outvote the lid's (seven of the
#: 450 synthetic lashes, thirty-sixth session). 1.5 mm: a trace may stop a few steps short of
#: the root; on the synthetic head no brow hair ends within 2 mm of a lid face.
LID_END_MM = 1.5

#: a strand whose every point lies farther than this from the mesh (mm) floats: the faces
#: under it say little, and it takes the region of the strands around it instead (each of its
#: points votes for the region of the nearest point of a strand that does not float, within
#: ``LABEL_REACH_MM``, weighted by exp(-d / ``VOTE_MM``)). A lash's upper half, traced apart
#: from its root, floats 2-4 mm over the skin under the brow, where the brow's faces lie
#: nearest (on the synthetic full face 191 of 9,900 lash Gaussians went to the brow so,
#: thirty-seventh session); brow hair lies on the skin (99% of its points within 1.9 mm, 90%
#: within 1 mm), so a floating brow piece is rare and has brow hair around it.
FLOAT_MM = 1.0

_SIDE_SUFFIXES = ("_l", "_r", ".l", ".r", "_left", "_right", "-l", "-r")


def hair_region_of_label(name: str) -> str | None:
    """The hair region a mesh label stands for (``"eyebrow_l"`` -> ``"eyebrow"``), or None."""
    key = name.lower().strip()
    for suffix in _SIDE_SUFFIXES:
        if key.endswith(suffix):
            key = key[: -len(suffix)]
            break
    return LABEL_ALIASES.get(key)


def has_region_labels(mesh: HeadMesh) -> bool:
    """Whether ``mesh`` carries face labels with names."""
    return mesh.face_regions is not None and bool(mesh.region_names)


def face_hair_codes(mesh: HeadMesh) -> np.ndarray:
    """``(F,)`` int8 hair region code per face (an index into ``HAIR_REGIONS``; 0: the face's
    label stands for no hair region, or it has none)."""
    if not has_region_labels(mesh):
        return np.zeros(mesh.n_faces, np.int8)
    codes = np.array(
        [region_code(r) if (r := hair_region_of_label(n)) else 0 for n in mesh.region_names] + [0], np.int8
    )
    labels = mesh.face_regions.astype(np.int64)
    return codes[np.where((labels >= 0) & (labels < len(mesh.region_names)), labels, len(mesh.region_names))]


def require_region_labels(mesh: HeadMesh | None) -> None:
    """ValueError, one sentence, unless ``mesh`` carries named face labels."""
    if mesh is None or not has_region_labels(mesh):
        raise ValueError("region 'auto' needs a head mesh with region labels; give the region instead")


def strand_region_codes(s: Strands, mesh: HeadMesh, query) -> np.ndarray:
    """``(S,)`` int8 hair region code per strand (an index into ``HAIR_REGIONS``): the region
    whose faces its points lie nearest to, each point's vote weighted by exp(-d / ``VOTE_MM``)
    with d its distance from the mesh, counting points nearest a face whose label names a
    region (ties: the earlier region in ``HAIR_REGIONS``). A strand with no such point votes
    with the faces whose label names a region nearest its points, within ``LABEL_REACH_MM``;
    the fallback region where none is. A strand with an end within ``LID_END_MM`` of the lids
    is a lash; one whose every point lies farther than ``FLOAT_MM`` from the mesh takes the
    vote of the nearest points of the strands that do not.

    Args:
        s: traced strands, mm.
        mesh: head mesh with face labels (ValueError without).
        query: a ``MeshQuery`` of ``mesh``.
    """
    require_region_labels(mesh)
    if s.n_strands == 0:
        return np.zeros(0, np.int8)
    face_codes = face_hair_codes(mesh)
    sid = polyline.strand_index(s.offsets)
    hit = query.closest(s.points)
    votes = _votes(face_codes[hit.faces], hit.distance, sid, s.n_strands, np.ones(s.n_points, bool))
    unlabelled = votes.max(1) == 0
    if unlabelled.any() and (face_codes > 0).any():
        # those strands' points against the faces that name a region
        hair = np.flatnonzero(face_codes > 0)
        sub = MeshQuery(HeadMesh(mesh.vertices, mesh.faces[hair]))
        pts = unlabelled[sid]
        near = sub.closest(s.points[pts])
        codes = np.zeros(s.n_points, np.int64)
        dist = np.full(s.n_points, np.inf)
        codes[pts] = face_codes[hair[near.faces]]
        dist[pts] = near.distance
        votes[unlabelled] = _votes(codes, dist, sid, s.n_strands, dist <= LABEL_REACH_MM)[unlabelled]
    won = np.argmax(votes, 1).astype(np.int8)
    won[votes.max(1) == 0] = region_code(FALLBACK_REGION)
    won[_ends_on_the_lids(s.roots, s.tips, _lid_query(mesh, face_codes))] = region_code("eyelash")
    floating = np.minimum.reduceat(np.asarray(hit.distance, np.float64), s.offsets[:-1]) > FLOAT_MM
    return _floating_take_neighbours(s, sid, won, floating)


def _floating_take_neighbours(s: Strands, sid: np.ndarray, won: np.ndarray, floating: np.ndarray):
    """``won`` with each ``floating`` strand's code replaced by the vote of the nearest points of
    the strands that do not float (:data:`FLOAT_MM`), where any lies within ``LABEL_REACH_MM``."""
    if not floating.any() or floating.all():
        return won
    on_skin = ~floating[sid]
    dist, idx = cKDTree(s.points[on_skin]).query(
        s.points[~on_skin], distance_upper_bound=LABEL_REACH_MM, workers=-1
    )
    near = np.isfinite(dist)
    codes = np.zeros(len(dist), np.int64)
    codes[near] = won[sid[on_skin][idx[near]]]
    votes = _votes(codes, np.where(near, dist, 0.0), sid[~on_skin], s.n_strands, near)
    heard = votes.max(1) > 0
    out = won.copy()
    out[heard] = np.argmax(votes[heard], 1)
    return out


def _lid_query(mesh: HeadMesh, face_codes: np.ndarray) -> MeshQuery | None:
    """A ``MeshQuery`` of the faces labelled with the eyelash region (None without any)."""
    lid = np.flatnonzero(face_codes == region_code("eyelash"))
    return MeshQuery(HeadMesh(mesh.vertices, mesh.faces[lid])) if len(lid) else None


def _ends_on_the_lids(first, last, lids: MeshQuery | None) -> np.ndarray:
    """``(S,)`` whether a strand's ``first`` or ``last`` point (``(S, 3)``) lies within
    ``LID_END_MM`` of the lids' faces (``lids``: :func:`_lid_query`)."""
    if lids is None or not len(first):
        return np.zeros(len(first), bool)
    d = lids.closest(np.concatenate([first, last])).distance
    return np.minimum(d[: len(first)], d[len(first) :]) <= LID_END_MM


def _votes(codes, distance, sid, n_strands: int, counted) -> np.ndarray:
    """``(S, len(HAIR_REGIONS))`` summed votes: each point (of strand ``sid``) with ``counted``
    votes for its ``codes`` with weight exp(-distance / VOTE_MM); code 0 (no region) casts none."""
    n_codes = len(HAIR_REGIONS)
    weight = np.where(counted, np.exp(-np.asarray(distance, np.float64) / VOTE_MM), 0.0)
    votes = np.bincount(sid * n_codes + codes, weights=weight, minlength=n_strands * n_codes)
    votes = votes.reshape(-1, n_codes)
    votes[:, 0] = 0.0
    return votes


def strand_region_codes_reference(s: Strands, mesh: HeadMesh, query) -> np.ndarray:
    """Plain per-strand version of :func:`strand_region_codes` (tests)."""
    require_region_labels(mesh)
    face_codes = face_hair_codes(mesh)
    hair = np.flatnonzero(face_codes > 0)
    sub = MeshQuery(HeadMesh(mesh.vertices, mesh.faces[hair])) if len(hair) else None
    lids = _lid_query(mesh, face_codes)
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
        p = s.strand(i)
        if _ends_on_the_lids(p[:1], p[-1:], lids)[0]:
            out[i] = region_code("eyelash")
    floating = np.array([query.closest(s.strand(i)).distance.min() > FLOAT_MM for i in range(s.n_strands)])
    if floating.any() and not floating.all():
        anchored = [(s.strand(j).astype(np.float64), out[j]) for j in np.flatnonzero(~floating)]
        final = out.copy()
        for i in np.flatnonzero(floating):
            count = np.zeros(len(HAIR_REGIONS))
            for p in s.strand(i).astype(np.float64):
                d = [(float(np.linalg.norm(a - p, axis=1).min()), c) for a, c in anchored]
                dist, code = min(d, key=lambda x: x[0])
                if dist <= LABEL_REACH_MM and code > 0:
                    count[code] += np.exp(-dist / VOTE_MM)
            if count.max() > 0:
                final[i] = int(np.argmax(count))
        out = final
    return out
