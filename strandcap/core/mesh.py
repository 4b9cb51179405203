"""The ``HeadMesh`` container: the tracked head as a triangle mesh with UVs, in mm."""

from __future__ import annotations

import numpy as np

from strandcap.core._checks import as_array, check_len


class HeadMesh:
    """A triangle mesh with an optional UV layout and optional per-face region labels.

    Args:
        vertices: ``(V, 3)`` float32 positions, mm.
        faces: ``(F, 3)`` int64 vertex indices, counter-clockwise seen from outside (so face
            normals point out of the head).
        uvs: optional ``(T, 2)`` float32 UV coordinates (UV space, [0, 1]^2 nominally).
        face_uvs: ``(F, 3)`` int64 indices into ``uvs`` per face corner; required with ``uvs``
            (UV seams make ``T != V`` in general).
        normals: optional ``(V, 3)`` per-vertex unit normals; computed (area-weighted) if absent.
        face_regions: optional ``(F,)`` int16 region label per face, -1 for none.
        region_names: names of the labels in ``face_regions`` (index = label).
    """

    __slots__ = (
        "vertices",
        "faces",
        "uvs",
        "face_uvs",
        "_normals",
        "face_regions",
        "region_names",
    )

    def __init__(
        self,
        vertices,
        faces,
        uvs=None,
        face_uvs=None,
        normals=None,
        face_regions=None,
        region_names=(),
    ):
        own = "HeadMesh"
        self.vertices = as_array("vertices", vertices, np.float32, (None, 3), owner=own)
        self.faces = as_array("faces", faces, np.int64, (None, 3), owner=own)
        v = self.vertices.shape[0]
        if self.faces.size and (self.faces.min() < 0 or self.faces.max() >= v):
            raise ValueError(f"HeadMesh.faces index vertices outside 0..{v - 1}")
        if (uvs is None) != (face_uvs is None):
            raise ValueError("HeadMesh needs both uvs and face_uvs, or neither")
        self.uvs = self.face_uvs = None
        if uvs is not None:
            self.uvs = as_array("uvs", uvs, np.float32, (None, 2), owner=own)
            self.face_uvs = as_array("face_uvs", face_uvs, np.int64, (None, 3), owner=own)
            check_len("face_uvs", self.face_uvs, self.faces.shape[0], "faces", own)
            t = self.uvs.shape[0]
            if self.face_uvs.size and (self.face_uvs.min() < 0 or self.face_uvs.max() >= t):
                raise ValueError(f"HeadMesh.face_uvs index UVs outside 0..{t - 1}")
        self._normals = None
        if normals is not None:
            self._normals = as_array("normals", normals, np.float32, (None, 3), owner=own)
            check_len("normals", self._normals, v, "vertices", own)
        self.face_regions = None
        self.region_names = tuple(region_names)
        if face_regions is not None:
            self.face_regions = as_array("face_regions", face_regions, np.int16, (None,), owner=own)
            check_len("face_regions", self.face_regions, self.faces.shape[0], "faces", own)

    @property
    def n_vertices(self) -> int:
        return self.vertices.shape[0]

    @property
    def n_faces(self) -> int:
        return self.faces.shape[0]

    @property
    def has_uvs(self) -> bool:
        return self.uvs is not None

    def triangles(self) -> np.ndarray:
        """Corner positions ``(F, 3, 3)`` (float64)."""
        return self.vertices.astype(np.float64)[self.faces]

    def face_normals(self) -> np.ndarray:
        """Unit face normals ``(F, 3)`` (zero for degenerate faces)."""
        tri = self.triangles()
        n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        norm = np.linalg.norm(n, axis=1, keepdims=True)
        return n / np.where(norm > 0, norm, 1.0)

    def face_areas(self) -> np.ndarray:
        """Face areas ``(F,)``, mm^2."""
        tri = self.triangles()
        return 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)

    @property
    def vertex_normals(self) -> np.ndarray:
        """Unit per-vertex normals ``(V, 3)``: given, or the area-weighted face normals."""
        if self._normals is None:
            tri = self.triangles()
            n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])  # length = 2 * area
            acc = np.zeros((self.n_vertices, 3))
            for k in range(3):
                np.add.at(acc, self.faces[:, k], n)
            norm = np.linalg.norm(acc, axis=1, keepdims=True)
            self._normals = (acc / np.where(norm > 0, norm, 1.0)).astype(np.float32)
        return self._normals

    def point_at(self, face: np.ndarray, bary: np.ndarray) -> np.ndarray:
        """Surface points ``(N, 3)`` at barycentric ``bary (N, 3)`` in faces ``face (N,)``."""
        tri = self.triangles()[face]
        return np.einsum("nk,nkd->nd", np.asarray(bary, np.float64), tri)

    def uv_at(self, face: np.ndarray, bary: np.ndarray) -> np.ndarray:
        """UVs ``(N, 2)`` at barycentric ``bary (N, 3)`` in faces ``face (N,)``."""
        if not self.has_uvs:
            raise ValueError("HeadMesh has no UVs")
        corners = self.uvs.astype(np.float64)[self.face_uvs[face]]
        return np.einsum("nk,nkd->nd", np.asarray(bary, np.float64), corners)

    def normal_at(self, face: np.ndarray, bary: np.ndarray) -> np.ndarray:
        """Smooth unit normals ``(N, 3)``: vertex normals interpolated with ``bary``."""
        vn = self.vertex_normals.astype(np.float64)[self.faces[face]]
        n = np.einsum("nk,nkd->nd", np.asarray(bary, np.float64), vn)
        norm = np.linalg.norm(n, axis=1, keepdims=True)
        return n / np.where(norm > 0, norm, 1.0)

    def region_of_faces(self, face: np.ndarray) -> np.ndarray:
        """Region label of faces ``(N,)`` (-1 without labels)."""
        if self.face_regions is None:
            return np.full(np.shape(face), -1, np.int16)
        return self.face_regions[face]

    def scaled(self, factor: float) -> HeadMesh:
        return HeadMesh(
            self.vertices.astype(np.float64) * factor,
            self.faces,
            self.uvs,
            self.face_uvs,
            self._normals,
            self.face_regions,
            self.region_names,
        )

    def bounds(self) -> np.ndarray:
        """Axis-aligned bounds ``(2, 3)``."""
        return np.stack([self.vertices.min(0), self.vertices.max(0)])

    def allclose(self, other: HeadMesh, atol: float = 1e-5) -> bool:
        if not isinstance(other, HeadMesh):
            return False
        if not (
            np.array_equal(self.faces, other.faces) and np.allclose(self.vertices, other.vertices, atol=atol)
        ):
            return False
        if self.has_uvs != other.has_uvs:
            return False
        if self.has_uvs:
            # Compare per-corner UVs (index layouts may differ between writers).
            a = self.uvs[self.face_uvs]
            b = other.uvs[other.face_uvs]
            if not np.allclose(a, b, atol=atol):
                return False
        return True

    def __repr__(self) -> str:
        uv = "with UVs" if self.has_uvs else "no UVs"
        return f"HeadMesh({self.n_vertices} vertices, {self.n_faces} faces, {uv})"
