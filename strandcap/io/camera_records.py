"""Per-view camera records shared by the capture readers (native, NeRF, COLMAP)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class ViewRecord:
    """One view as a camera file describes it, before images are read.

    Attributes:
        name: view name.
        image_path: absolute path of its photograph.
        K: ``(3, 3)`` intrinsics (pixel centres at +0.5).
        viewmat: ``(4, 4)`` world-to-camera, OpenCV axes, in the file's units.
        width, height: image size in pixels.
        dist: OpenCV distortion coefficients ``(k1, k2, p1, p2[, k3])``; empty if none.
        mattes: region -> matte path given explicitly by the file.
    """

    name: str
    image_path: str
    K: np.ndarray
    viewmat: np.ndarray
    width: int
    height: int
    dist: np.ndarray = field(default_factory=lambda: np.zeros(0))
    mattes: dict[str, str] = field(default_factory=dict)


def qvec_to_rotmat(q) -> np.ndarray:
    """Rotation matrix from a wxyz quaternion (normalised here)."""
    w, x, y, z = np.asarray(q, np.float64) / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def pinhole_K(fx, fy, cx, cy) -> np.ndarray:
    return np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
