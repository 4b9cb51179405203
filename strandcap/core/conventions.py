"""strandcap's conventions, written once (see docs/conventions.md).

- **Units**: millimetres everywhere inside strandcap. Inputs declare ``unit_mm`` (how many mm one
  of their units is); loaders multiply by it. Thresholds in configs are mm or degrees.
- **Cameras**: OpenCV pinhole. ``viewmats`` are world-to-camera 4x4 (x right, y down, z forward),
  ``Ks`` 3x3 intrinsics; the pixel (col i, row j) covers [i, i+1) x [j, j+1) so its centre is at
  (i + 0.5, j + 0.5). NeRF/Blender camera-to-world matrices (OpenGL axes) convert on load.
- **Quaternions**: (w, x, y, z), not necessarily normalised on disk; normalised before use.
  Scales are stored as natural-log scales, opacities as logits.
- **Strands**: ragged polylines ``points (P, 3)`` + ``offsets (S + 1,)``. After grounding, the
  first point of a strand is its root, on the mesh.
- **Orientation is undirected**: a 2D angle lies in [0, pi), measured from the image +x axis
  toward +y (down). Anything averaged or compared is sign-invariant.
- **Gravity** is a capture property: a unit vector in world space.
- **Images**: RGB float32 in [0, 1] as stored (sRGB). Alpha mattes float32 in [0, 1].
"""

from __future__ import annotations

import numpy as np

from strandcap.core.errors import StrandcapError

#: Hair types a strand can belong to. A strand's ``region`` is an index into this tuple.
HAIR_REGIONS: tuple[str, ...] = ("unknown", "eyelash", "eyebrow", "mustache", "stubble", "beard")

#: OpenGL/Blender camera axes (x right, y up, z backward) -> OpenCV (x right, y down, z forward).
GL_TO_CV = np.diag([1.0, -1.0, -1.0, 1.0])

#: Named units accepted wherever ``unit_mm`` is (value: millimetres per unit).
UNIT_NAMES: dict[str, float] = {
    "mm": 1.0,
    "millimeter": 1.0,
    "millimetre": 1.0,
    "cm": 10.0,
    "dm": 100.0,
    "m": 1000.0,
    "meter": 1000.0,
    "metre": 1000.0,
    "in": 25.4,
    "inch": 25.4,
}


def region_code(name: str) -> int:
    """Index of a hair region name in :data:`HAIR_REGIONS` (ValueError if unknown)."""
    try:
        return HAIR_REGIONS.index(name)
    except ValueError:
        raise ValueError(f"unknown hair region {name!r}; expected one of {', '.join(HAIR_REGIONS)}") from None


class UnitError(StrandcapError, ValueError):
    """A unit is neither a known name nor a positive number of millimetres."""


def parse_unit_mm(value: float | str) -> float:
    """Millimetres per unit from a number (``1000`` for metres) or a unit name (``"m"``);
    :class:`UnitError` (a ``ValueError``) otherwise."""
    if isinstance(value, str):
        key = value.strip().lower()
        if key in UNIT_NAMES:
            return UNIT_NAMES[key]
        try:
            value = float(key)
        except ValueError:
            raise UnitError(
                f"unknown unit {value!r}; give millimetres per unit or one of "
                f"{', '.join(sorted(set(UNIT_NAMES)))}"
            ) from None
    value = float(value)
    if not np.isfinite(value) or value <= 0:
        raise UnitError(f"unit_mm must be a positive number of millimetres per unit, got {value}")
    return value


def undirected_angle_diff(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Smallest difference between undirected 2D angles (radians, period pi), in [0, pi/2]."""
    d = np.mod(np.asarray(a) - np.asarray(b), np.pi)
    return np.minimum(d, np.pi - d)


def undirected_angle_3d(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Angle in radians in [0, pi/2] between undirected 3D directions ``u (..., 3)``, ``v (..., 3)``."""
    u = np.asarray(u, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    nu = np.linalg.norm(u, axis=-1)
    nv = np.linalg.norm(v, axis=-1)
    c = np.abs(np.sum(u * v, axis=-1)) / np.maximum(nu * nv, 1e-30)
    return np.arccos(np.clip(c, 0.0, 1.0))
