"""Closed-form test shapes with UVs (used by tests, benchmarks and synthetic scenes)."""

from __future__ import annotations

import numpy as np

from strandcap.core import HeadMesh


def uv_sphere(radius: float = 100.0, n_lat: int = 24, n_lon: int = 48, axes=(1.0, 1.0, 1.0)) -> HeadMesh:
    """A closed UV sphere (or ellipsoid with semi-axes ``radius * axes``), +Y up, in mm.

    UVs are equirectangular (u = longitude / 2pi, v = 1 - colatitude / pi) with a seam at
    u = 0/1, so the UV count exceeds the vertex count. Faces are CCW seen from outside.
    Triangles: ``2 * n_lon * (n_lat - 1)``.
    """
    lat = np.linspace(0, np.pi, n_lat + 1)
    lon = np.linspace(0, 2 * np.pi, n_lon + 1)
    t, p = np.meshgrid(lat[1:-1], lon[:-1], indexing="ij")
    ring = np.stack([np.sin(t) * np.cos(p), np.cos(t), -np.sin(t) * np.sin(p)], -1).reshape(-1, 3)
    verts = np.concatenate([[[0, 1, 0]], ring, [[0, -1, 0]]]) * radius * np.asarray(axes)
    n_verts = verts.shape[0]
    uu, vv = np.meshgrid(lon / (2 * np.pi), 1 - lat / np.pi)
    uvs = np.stack([uu.ravel(), vv.ravel()], 1)

    i, j = np.meshgrid(np.arange(n_lat), np.arange(n_lon), indexing="ij")

    def vid(ii, jj):
        inner = 1 + (ii - 1) * n_lon + (jj % n_lon)
        return np.where(ii == 0, 0, np.where(ii == n_lat, n_verts - 1, inner))

    def tid(ii, jj):
        return ii * (n_lon + 1) + jj

    # quad (i, j) -> (i+1, j) -> (i+1, j+1) -> (i, j+1) is CCW from outside with this param.
    a, b, c, d = (i, j), (i + 1, j), (i + 1, j + 1), (i, j + 1)
    f1v = np.stack([vid(*a), vid(*b), vid(*c)], -1).reshape(-1, 3)
    f1t = np.stack([tid(*a), tid(*b), tid(*c)], -1).reshape(-1, 3)
    f2v = np.stack([vid(*a), vid(*c), vid(*d)], -1).reshape(-1, 3)
    f2t = np.stack([tid(*a), tid(*c), tid(*d)], -1).reshape(-1, 3)
    fv = np.concatenate([f1v, f2v])
    ft = np.concatenate([f1t, f2t])
    keep = (fv[:, 0] != fv[:, 1]) & (fv[:, 1] != fv[:, 2]) & (fv[:, 0] != fv[:, 2])
    fv, ft = fv[keep], ft[keep]
    mesh = HeadMesh(verts, fv, uvs, ft)
    flip = np.sum(mesh.face_normals() * mesh.triangles().mean(1), 1) < 0
    fv[flip] = fv[flip][:, ::-1]
    ft[flip] = ft[flip][:, ::-1]
    return HeadMesh(verts, fv, uvs, ft)
