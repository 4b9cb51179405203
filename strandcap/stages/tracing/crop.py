"""Cropping Gaussians before stage II: to a ball, or to the skin a hair region grows from.

A stage I scene can hold more than the hair to trace: a full-head capture's scalp and beard
around one brow, floaters, or more Gaussians than the machine's memory allows for one trace
(:mod:`strandcap.resources`). ``strandcap trace --crop`` keeps the Gaussians whose centres lie
in a ball (``'X Y Z R'``, mm in the mesh's frame) or within a distance of the faces the mesh
labels with the traced region (``'labels D'``). A crop is by position only: which region a
Gaussian's hair belongs to is decided by tracing (``--region auto``,
:mod:`strandcap.stages.tracing.regions`), so a crop to one region's faces may keep the ends of
a neighbouring region's hairs that reach within ``D`` of them.
"""

from __future__ import annotations

import numpy as np

from strandcap.core import HeadMesh, region_code
from strandcap.geometry.hair_regions import face_hair_codes

#: Gaussians per closest-point query in :func:`near_region_mask` (bounds its memory)
CHUNK = 500_000


def ball_mask(means: np.ndarray, centre, radius_mm: float) -> np.ndarray:
    """``(N,)`` bool: which centres ``means (N, 3)`` mm lie within ``radius_mm`` of ``centre (3,)``."""
    d = np.asarray(means, np.float64) - np.asarray(centre, np.float64)
    return np.einsum("ij,ij->i", d, d) <= float(radius_mm) ** 2


def region_faces(mesh: HeadMesh, regions) -> np.ndarray:
    """``(F,)`` bool: the faces whose label stands for one of ``regions`` (hair region names)."""
    codes = face_hair_codes(mesh)
    return np.isin(codes, [region_code(r) for r in regions])


def _labelled_part(mesh: HeadMesh, regions) -> HeadMesh | None:
    """The faces of ``mesh`` labelled with one of ``regions``, as a mesh; None when none is."""
    faces = region_faces(mesh, regions)
    return HeadMesh(mesh.vertices, mesh.faces[faces]) if faces.any() else None


def near_region_mask(means: np.ndarray, mesh: HeadMesh, regions, reach_mm: float) -> np.ndarray:
    """``(N,)`` bool: which centres ``means (N, 3)`` mm lie within ``reach_mm`` of a face of
    ``mesh`` labelled with one of ``regions`` (an exact closest-point query on those faces).
    All False when no face carries such a label."""
    from strandcap.geometry import MeshQuery

    part = _labelled_part(mesh, regions)
    keep = np.zeros(len(means), bool)
    if part is None or not len(means):
        return keep
    query = MeshQuery(part)
    pts = np.asarray(means, np.float64)
    for lo in range(0, len(pts), CHUNK):
        keep[lo : lo + CHUNK] = query.closest(pts[lo : lo + CHUNK]).distance <= reach_mm
    return keep


def near_region_mask_reference(means: np.ndarray, mesh: HeadMesh, regions, reach_mm: float) -> np.ndarray:
    """Plain version of :func:`near_region_mask` over every labelled triangle at once
    (:func:`strandcap.geometry.mesh_query.closest_points_reference`), for tests on small sets."""
    from strandcap.geometry.mesh_query import closest_points_reference

    part = _labelled_part(mesh, regions)
    if part is None or not len(means):
        return np.zeros(len(means), bool)
    pts = np.asarray(means, np.float64)
    closest = closest_points_reference(part, pts)[0]
    return np.linalg.norm(closest - pts, axis=1) <= reach_mm
