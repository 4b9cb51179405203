"""The ``Cameras`` container: calibrated OpenCV pinhole cameras (undistorted)."""

from __future__ import annotations

import numpy as np

from strandcap.core._checks import as_array, check_len


class Cameras:
    """C pinhole cameras in OpenCV convention (x right, y down, z forward), millimetres.

    Args:
        viewmats: ``(C, 4, 4)`` float64 world-to-camera transforms; ``[R | t]`` on top, last
            row ``[0, 0, 0, 1]``, ``R`` orthonormal with det +1.
        Ks: ``(C, 3, 3)`` float64 intrinsics ``[[fx, s, cx], [0, fy, cy], [0, 0, 1]]`` in pixels,
            with the centre of pixel (col i, row j) at (i + 0.5, j + 0.5).
        widths, heights: ``(C,)`` int image size in pixels.
        names: optional C view names (default ``view000`` ...).
    """

    __slots__ = ("viewmats", "Ks", "widths", "heights", "names")

    def __init__(self, viewmats, Ks, widths, heights, names=None):
        own = "Cameras"
        self.viewmats = as_array("viewmats", viewmats, np.float64, (None, 4, 4), owner=own)
        c = self.viewmats.shape[0]
        self.Ks = as_array("Ks", Ks, np.float64, (None, 3, 3), owner=own)
        self.widths = as_array("widths", np.reshape(widths, -1), np.int64, (None,), owner=own)
        self.heights = as_array("heights", np.reshape(heights, -1), np.int64, (None,), owner=own)
        for name in ("Ks", "widths", "heights"):
            check_len(name, getattr(self, name), c, "cameras", own)
        self.names = [f"view{i:03d}" for i in range(c)] if names is None else [str(n) for n in names]
        if len(self.names) != c:
            raise ValueError(f"Cameras.names has {len(self.names)} entries for {c} cameras")
        problems = camera_problems(self.viewmats, self.Ks, self.widths, self.heights, self.names)
        if problems:
            raise ValueError(problems[0])

    def __len__(self) -> int:
        return self.viewmats.shape[0]

    @property
    def R(self) -> np.ndarray:  # noqa: N802 - the usual name
        """World-to-camera rotations ``(C, 3, 3)``."""
        return self.viewmats[:, :3, :3]

    @property
    def t(self) -> np.ndarray:
        """World-to-camera translations ``(C, 3)``."""
        return self.viewmats[:, :3, 3]

    @property
    def centers(self) -> np.ndarray:
        """Camera centres in world space ``(C, 3)``: -R^T t."""
        return -np.einsum("cji,cj->ci", self.R, self.t)

    @property
    def c2w(self) -> np.ndarray:
        """Camera-to-world transforms ``(C, 4, 4)`` (OpenCV axes)."""
        return np.linalg.inv(self.viewmats)

    def subset(self, index) -> Cameras:
        idx = np.arange(len(self))[index]
        return Cameras(
            self.viewmats[idx],
            self.Ks[idx],
            self.widths[idx],
            self.heights[idx],
            [self.names[i] for i in np.atleast_1d(idx)],
        )

    def to_camera(self, points: np.ndarray, cam: int | None = None) -> np.ndarray:
        """World ``points (N, 3)`` in camera coordinates: ``(C, N, 3)``, or ``(N, 3)`` for one."""
        p = np.asarray(points, dtype=np.float64)
        if cam is not None:
            return p @ self.R[cam].T + self.t[cam]
        return np.einsum("cij,nj->cni", self.R, p) + self.t[:, None, :]

    def project(self, points: np.ndarray, cam: int | None = None):
        """Project world ``points (N, 3)`` to pixels.

        Returns ``(pixels, depths)``: ``(C, N, 2)`` and ``(C, N)`` (or ``(N, 2)``/``(N,)`` for
        one camera). Depth is the camera-space z (mm); pixels of points with z <= 0 are NaN.
        """
        pc = self.to_camera(points, cam)
        z = pc[..., 2]
        K = self.Ks if cam is None else self.Ks[cam]
        safe = np.where(z > 0, z, np.nan)
        x = pc[..., 0] / safe
        y = pc[..., 1] / safe
        if cam is None:
            fx, s, cx = K[:, 0, 0, None], K[:, 0, 1, None], K[:, 0, 2, None]
            fy, cy = K[:, 1, 1, None], K[:, 1, 2, None]
        else:
            fx, s, cx, fy, cy = K[0, 0], K[0, 1], K[0, 2], K[1, 1], K[1, 2]
        u = fx * x + s * y + cx
        v = fy * y + cy
        return np.stack([u, v], axis=-1), z

    def unproject(self, pixels: np.ndarray, depths: np.ndarray, cam: int) -> np.ndarray:
        """World points ``(N, 3)`` at camera-space ``depths (N,)`` behind ``pixels (N, 2)``."""
        return self.ray_points(pixels, cam, depths)

    def ray_points(self, pixels, cam, depths):
        pix = np.asarray(pixels, dtype=np.float64).reshape(-1, 2)
        z = np.asarray(depths, dtype=np.float64).reshape(-1)
        K = self.Ks[cam]
        y = (pix[:, 1] - K[1, 2]) / K[1, 1]
        x = (pix[:, 0] - K[0, 2] - K[0, 1] * y) / K[0, 0]
        pc = np.stack([x * z, y * z, z], axis=1)
        return (pc - self.t[cam]) @ self.R[cam]

    def rays(self, cam: int, pixels: np.ndarray | None = None):
        """Ray origins and unit directions in world space.

        Args:
            cam: camera index.
            pixels: ``(N, 2)`` pixel coordinates; default every pixel centre, row-major.
        Returns:
            ``(origins (N, 3), directions (N, 3), z_per_unit (N,))`` where ``z_per_unit`` is the
            camera-space depth gained per unit of ray length (to turn hit distance into depth).
        """
        if pixels is None:
            w, h = int(self.widths[cam]), int(self.heights[cam])
            jj, ii = np.meshgrid(np.arange(h) + 0.5, np.arange(w) + 0.5, indexing="ij")
            pixels = np.stack([ii.ravel(), jj.ravel()], axis=1)
        far = self.ray_points(pixels, cam, np.ones(len(pixels)))
        d = far - self.centers[cam]
        norm = np.linalg.norm(d, axis=1, keepdims=True)
        d = d / norm
        return np.broadcast_to(self.centers[cam], d.shape), d, 1.0 / norm[:, 0]

    def allclose(self, other: Cameras, atol: float = 1e-6) -> bool:
        return (
            isinstance(other, Cameras)
            and len(self) == len(other)
            and np.allclose(self.viewmats, other.viewmats, atol=atol)
            and np.allclose(self.Ks, other.Ks, atol=atol)
            and np.array_equal(self.widths, other.widths)
            and np.array_equal(self.heights, other.heights)
        )

    def __repr__(self) -> str:
        return f"Cameras({len(self)} views)"


def camera_problems(viewmats, Ks, widths, heights, names) -> list[str]:
    """Every problem with camera matrices ``viewmats (C, 4, 4)``, ``Ks (C, 3, 3)`` and sizes
    ``widths, heights (C,)``, one sentence each (empty when all are valid)."""
    problems = []
    for i, name in enumerate(names):
        vm, K = viewmats[i], Ks[i]
        r = vm[:3, :3]
        if not np.allclose(vm[3], [0, 0, 0, 1], atol=1e-9):
            problems.append(f"camera {name}: viewmat's last row must be [0, 0, 0, 1]")
        if not np.allclose(r @ r.T, np.eye(3), atol=1e-4) or np.linalg.det(r) < 0:
            problems.append(f"camera {name}: rotation is not orthonormal with det +1")
        if not (K[0, 0] > 0 and K[1, 1] > 0) or not np.allclose(K[2], [0, 0, 1]) or K[1, 0] != 0:
            problems.append(f"camera {name}: intrinsics need fx > 0, fy > 0 and rows [.., 0 fy cy, 0 0 1]")
        if widths[i] <= 0 or heights[i] <= 0:
            problems.append(f"camera {name}: image size must be positive")
    return problems


def look_at(eye, target, up=(0.0, 1.0, 0.0)) -> np.ndarray:
    """OpenCV world-to-camera ``(4, 4)`` looking from ``eye (3,)`` at ``target (3,)``.

    ``up (3,)`` is the world direction that appears up in the image (image y points down).
    """
    eye, target, up = (np.asarray(x, np.float64) for x in (eye, target, up))
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, up)  # image right = forward x up, for a y-down image
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    vm = np.eye(4)
    vm[:3, :3] = np.stack([x, y, z])
    vm[:3, 3] = -vm[:3, :3] @ eye
    return vm
