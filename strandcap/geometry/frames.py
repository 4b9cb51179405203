"""Root tangent frames: an orthonormal (tangent, bitangent, normal) basis at mesh points.

The tangent follows the UV layout's +u direction (so a frame is stable across re-meshing that
keeps UVs, which is what a groom editor needs); without usable UVs it falls back to the
projection of a fixed world axis onto the tangent plane.
"""

from __future__ import annotations

import numpy as np

from strandcap.core import HeadMesh


def face_uv_tangents(mesh: HeadMesh) -> np.ndarray:
    """Per-face unit tangent along +u ``(F, 3)``; NaN where UVs are missing or degenerate."""
    f = mesh.n_faces
    if not mesh.has_uvs:
        return np.full((f, 3), np.nan)
    tri = mesh.triangles()
    uv = mesh.uvs.astype(np.float64)[mesh.face_uvs]
    e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    d1, d2 = uv[:, 1] - uv[:, 0], uv[:, 2] - uv[:, 0]
    det = d1[:, 0] * d2[:, 1] - d2[:, 0] * d1[:, 1]
    ok = np.abs(det) > 1e-14
    t = (e1 * d2[:, 1:2] - e2 * d1[:, 1:2]) / np.where(ok, det, 1.0)[:, None]
    norm = np.linalg.norm(t, axis=1, keepdims=True)
    t = t / np.where(norm > 0, norm, 1.0)
    t[~ok | (norm[:, 0] == 0)] = np.nan
    return t


def root_frames(mesh: HeadMesh, faces: np.ndarray, bary: np.ndarray) -> np.ndarray:
    """Frames ``(N, 3, 3)`` at surface points ``faces (N,)``, ``bary (N, 3)``.

    Columns are (tangent, bitangent, normal): right-handed, orthonormal, normal = smooth mesh
    normal, tangent = UV +u projected onto the tangent plane.
    """
    n = mesh.normal_at(faces, bary)
    t = face_uv_tangents(mesh)[faces]
    bad = ~np.all(np.isfinite(t), axis=1)
    # Fallback: world X (or Y when X is nearly normal) projected on the tangent plane.
    alt = np.where(np.abs(n[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    t = np.where(bad[:, None], alt, t)
    t = t - np.sum(t * n, axis=1, keepdims=True) * n
    norm = np.linalg.norm(t, axis=1, keepdims=True)
    degenerate = norm[:, 0] < 1e-9
    t[degenerate] = (
        alt[degenerate] - np.sum(alt[degenerate] * n[degenerate], 1, keepdims=True) * n[degenerate]
    )
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    b = np.cross(n, t)
    return np.stack([t, b, n], axis=2)


def vertex_normals(mesh: HeadMesh) -> np.ndarray:
    """Per-vertex unit normals ``(V, 3)`` (area-weighted face normals)."""
    return mesh.vertex_normals
