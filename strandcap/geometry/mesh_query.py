"""Fast queries against the head mesh: closest point (face, barycentric, UV), inside/outside,
signed distance, and per-view depth maps by ray casting.

The engine is Open3D's ``RaycastingScene`` (Embree BVH, multi-threaded); pure-trimesh proximity
costs ~1 ms per point and cannot serve stage III at 10^6 queries. Positions go to the engine as
float32 (mm-scale heads keep ~1e-5 mm precision); results come back as numpy arrays.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from strandcap.core import Cameras, HeadMesh

#: Query batch size: bounds the engine's temporary memory for very large queries.
BATCH = 1 << 21


@dataclass
class ClosestPoints:
    """Result of :meth:`MeshQuery.closest`, for N query points.

    Attributes:
        points: ``(N, 3)`` closest surface points, mm.
        faces: ``(N,)`` int64 face ids.
        bary: ``(N, 3)`` barycentric coordinates in ``faces`` (sum to 1).
        uv: ``(N, 2)`` interpolated UVs (NaN if the mesh has none).
        distance: ``(N,)`` unsigned distance, mm.
        signed_distance: ``(N,)`` distance, negative inside (behind the surface normal).
        normals: ``(N, 3)`` smooth surface normals at the closest points.
    """

    points: np.ndarray
    faces: np.ndarray
    bary: np.ndarray
    uv: np.ndarray
    distance: np.ndarray
    signed_distance: np.ndarray
    normals: np.ndarray


def _o3d():
    try:
        import open3d as o3d
    except ImportError as exc:  # soft dependency: fail only when a query runs
        raise ImportError(f"mesh queries need open3d-cpu (and Debian's libusb-1.0-0): {exc}") from None
    return o3d


class MeshQuery:
    """A query engine built once per mesh (BVH build ~10 ms per 100k triangles).

    Args:
        mesh: the head mesh, mm.
        n_threads: worker threads for the engine (0 = all cores).
    """

    def __init__(self, mesh: HeadMesh, n_threads: int = 0):
        o3d = _o3d()
        self.mesh = mesh
        self.n_threads = n_threads
        self._scene = o3d.t.geometry.RaycastingScene()
        self._scene.add_triangles(
            o3d.core.Tensor(np.ascontiguousarray(mesh.vertices, np.float32)),
            o3d.core.Tensor(np.ascontiguousarray(mesh.faces, np.uint32)),
        )
        self._tensor = o3d.core.Tensor

    # ------------------------------------------------------------------ closest point
    def closest(self, points: np.ndarray) -> ClosestPoints:
        """Closest mesh point to each of ``points (N, 3)`` with face, barycentric and UV."""
        q = np.ascontiguousarray(np.asarray(points, np.float32).reshape(-1, 3))
        n = q.shape[0]
        cp = np.empty((n, 3), np.float32)
        face = np.empty(n, np.int64)
        uv2 = np.empty((n, 2), np.float32)
        for a in range(0, n, BATCH):
            r = self._scene.compute_closest_points(self._tensor(q[a : a + BATCH]), nthreads=self.n_threads)
            cp[a : a + BATCH] = r["points"].numpy()
            face[a : a + BATCH] = r["primitive_ids"].numpy()
            uv2[a : a + BATCH] = r["primitive_uvs"].numpy()
        # Open3D's (u, v) weight vertices 1 and 2: p = (1 - u - v) v0 + u v1 + v v2.
        bary = np.empty((n, 3), np.float32)
        bary[:, 1:] = uv2
        bary[:, 0] = 1.0 - uv2[:, 0] - uv2[:, 1]
        np.clip(bary, 0.0, 1.0, out=bary)
        bary /= bary.sum(axis=1, keepdims=True)
        normals = self.mesh.normal_at(face, bary)
        diff = q.astype(np.float64) - cp
        dist = np.linalg.norm(diff, axis=1)
        sign = np.where(np.einsum("nd,nd->n", diff, normals) < 0, -1.0, 1.0)
        uv = self.mesh.uv_at(face, bary) if self.mesh.has_uvs else np.full((n, 2), np.nan)
        return ClosestPoints(cp, face, bary, uv.astype(np.float32), dist, sign * dist, normals)

    # ------------------------------------------------------------------ inside / outside
    def contains(self, points: np.ndarray, method: str = "normal") -> np.ndarray:
        """Whether each of ``points (N, 3)`` lies inside the head: ``(N,)`` bool.

        ``method="normal"`` (default) takes the side of the closest point's smooth normal; it
        works on open meshes (a head cropped at the neck) near the surface, which is where hair
        is. ``method="parity"`` counts ray crossings and needs a watertight mesh.
        """
        if method == "normal":
            return self.closest(points).signed_distance < 0
        if method == "parity":
            q = np.ascontiguousarray(np.asarray(points, np.float32).reshape(-1, 3))
            out = np.empty(q.shape[0], bool)
            for a in range(0, q.shape[0], BATCH):
                occ = self._scene.compute_occupancy(self._tensor(q[a : a + BATCH]), nthreads=self.n_threads)
                out[a : a + BATCH] = occ.numpy() > 0.5
            return out
        raise ValueError(f"unknown inside test {method!r}; use 'normal' or 'parity'")

    # ------------------------------------------------------------------ rays and depth
    def cast(self, origins: np.ndarray, directions: np.ndarray):
        """First hit along rays ``origins (N, 3)``, unit ``directions (N, 3)``.

        Returns ``(t (N,), faces (N,), bary (N, 3))``; ``t`` is inf and ``faces`` -1 on a miss.
        """
        rays = np.empty((len(origins), 6), np.float32)
        rays[:, :3] = origins
        rays[:, 3:] = directions
        t = np.empty(len(rays), np.float32)
        face = np.empty(len(rays), np.int64)
        uv2 = np.empty((len(rays), 2), np.float32)
        for a in range(0, len(rays), BATCH):
            r = self._scene.cast_rays(self._tensor(rays[a : a + BATCH]), nthreads=self.n_threads)
            t[a : a + BATCH] = r["t_hit"].numpy()
            ids = r["primitive_ids"].numpy().astype(np.int64)
            ids[ids == np.iinfo(np.uint32).max] = -1
            face[a : a + BATCH] = ids
            uv2[a : a + BATCH] = r["primitive_uvs"].numpy()
        bary = np.stack([1.0 - uv2[:, 0] - uv2[:, 1], uv2[:, 0], uv2[:, 1]], axis=1)
        return t, face, bary

    def depth_map(self, cameras: Cameras, cam: int) -> np.ndarray:
        """Camera-space z-depth of the mesh at every pixel centre of view ``cam``: ``(H, W)``
        float32 mm, inf where no surface is hit (the D_mesh of the depth gate, paper eq. 1)."""
        h, w = int(cameras.heights[cam]), int(cameras.widths[cam])
        origins, dirs, z_per_unit = cameras.rays(cam)
        t, _, _ = self.cast(origins, dirs)
        return (t * z_per_unit).astype(np.float32).reshape(h, w)

    def depth_maps(self, cameras: Cameras) -> np.ndarray:
        """Depth maps of every view ``(C, H, W)`` (views must share a size)."""
        return np.stack([self.depth_map(cameras, i) for i in range(len(cameras))])


def closest_point_on_triangles(p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray):
    """Exact closest point of ``p (..., 3)`` on triangles ``a, b, c (..., 3)`` (float64).

    Ericson, Real-Time Collision Detection, 5.1.5: returns ``bary (..., 3)`` of the closest
    point. The plain reference the engine is tested against.
    """
    ab, ac, ap = b - a, c - a, p - a
    bp, cp = p - b, p - c
    dot = lambda x, y: np.sum(x * y, axis=-1)  # noqa: E731
    d1, d2 = dot(ab, ap), dot(ac, ap)
    d3, d4 = dot(ab, bp), dot(ac, bp)
    d5, d6 = dot(ab, cp), dot(ac, cp)
    vc = d1 * d4 - d3 * d2
    vb = d5 * d2 - d1 * d6
    va = d3 * d6 - d5 * d4
    with np.errstate(divide="ignore", invalid="ignore"):
        v_ab = d1 / (d1 - d3)
        w_ac = d2 / (d2 - d6)
        w_bc = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        denom = 1.0 / (va + vb + vc)
    v_in, w_in = vb * denom, vc * denom
    one, zero = np.ones_like(d1), np.zeros_like(d1)
    conds = [
        (d1 <= 0) & (d2 <= 0),
        (d3 >= 0) & (d4 <= d3),
        (vc <= 0) & (d1 >= 0) & (d3 <= 0),
        (d6 >= 0) & (d5 <= d6),
        (vb <= 0) & (d2 >= 0) & (d6 <= 0),
        (va <= 0) & ((d4 - d3) >= 0) & ((d5 - d6) >= 0),
    ]
    choices = [
        np.stack([one, zero, zero], -1),
        np.stack([zero, one, zero], -1),
        np.stack([1 - v_ab, v_ab, zero], -1),
        np.stack([zero, zero, one], -1),
        np.stack([1 - w_ac, zero, w_ac], -1),
        np.stack([zero, 1 - w_bc, w_bc], -1),
    ]
    default = np.stack([1 - v_in - w_in, v_in, w_in], -1)
    out = default
    for cond, choice in zip(conds[::-1], choices[::-1], strict=True):  # first match wins
        out = np.where(cond[..., None], choice, out)
    return out


def closest_points_reference(mesh: HeadMesh, points: np.ndarray, chunk: int = 64):
    """Brute-force closest points over all faces (float64), for tests on small meshes.

    Returns ``(points (N, 3), faces (N,), bary (N, 3))``.
    """
    tri = mesh.triangles()
    pts = np.asarray(points, np.float64)
    out_p, out_f, out_b = [], [], []
    for s in range(0, len(pts), chunk):
        p = pts[s : s + chunk, None, :]
        bary = closest_point_on_triangles(p, tri[None, :, 0], tri[None, :, 1], tri[None, :, 2])
        cp = np.einsum("nfk,fkd->nfd", bary, tri)
        d = np.linalg.norm(cp - p, axis=-1)
        best = np.argmin(d, axis=1)
        rows = np.arange(len(best))
        out_p.append(cp[rows, best])
        out_f.append(best)
        out_b.append(bary[rows, best])
    return np.concatenate(out_p), np.concatenate(out_f), np.concatenate(out_b)
