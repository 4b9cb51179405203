"""Cameras that frame a set of points: the preview views of a groom that came without cameras
(``strandcap trace`` on a head mesh alone).

The views circle the points' centre about ``up`` (the image's up, e.g. against gravity) from
``view_dir`` (e.g. the mean skin normal under the roots), at a distance of a few times the
points' extent (a mild perspective), each with the focal length that fits the points' 0.5-99.5
percentile extent in the picture with a margin. OpenCV convention (x right, y down, z forward),
millimetres, as :class:`strandcap.core.Cameras`.
"""

from __future__ import annotations

import numpy as np

from strandcap.core import Cameras
from strandcap.core.cameras import look_at


def _unit(v) -> np.ndarray:
    v = np.asarray(v, np.float64)
    n = np.linalg.norm(v)
    return v / n if n > 0 else v


def _rotate(v: np.ndarray, axis: np.ndarray, deg: float) -> np.ndarray:
    """``v (3,)`` rotated by ``deg`` about the unit ``axis (3,)`` (Rodrigues)."""
    t = np.radians(deg)
    return v * np.cos(t) + np.cross(axis, v) * np.sin(t) + axis * np.dot(axis, v) * (1 - np.cos(t))


def framing_cameras(
    points: np.ndarray,
    view_dir,
    up=(0.0, 1.0, 0.0),
    azimuths_deg=(0.0, -40.0, 40.0),
    size: int = 640,
    margin: float = 1.15,
    max_elevation_deg: float = 15.0,
) -> Cameras:
    """One square ``size`` x ``size`` camera per azimuth, looking at ``points (N, 3)`` (mm).

    Args:
        view_dir: ``(3,)`` direction from the points towards the first camera (need not be unit).
        up: ``(3,)`` world direction shown up in the pictures; the part of it along ``view_dir``
            is removed (another axis is taken where the two are parallel).
        azimuths_deg: each camera's turn about ``up`` from ``view_dir``, degrees.
        margin: the framed extent over the points' 0.5-99.5 percentile extent.
        max_elevation_deg: ``view_dir`` is tilted towards the plane across ``up`` until it lies
            at most this far above or below it (90: as given).
    """
    pts = np.asarray(points, np.float64).reshape(-1, 3)
    if not len(pts):
        raise ValueError("framing_cameras needs at least one point")
    lo, hi = np.percentile(pts, 0.5, axis=0), np.percentile(pts, 99.5, axis=0)
    target = 0.5 * (lo + hi)
    extent = max(float(np.linalg.norm(hi - lo)), 1.0)
    d0 = _unit(view_dir)
    if not np.all(np.isfinite(d0)) or np.linalg.norm(d0) == 0:
        d0 = np.array([0.0, 0.0, 1.0])
    u = _unit(up)
    across = d0 - np.dot(d0, u) * u
    if np.linalg.norm(across) > 1e-3 and max_elevation_deg < 90:
        # no steeper than max_elevation_deg over or under the horizon: a beard's roots face down,
        # a portrait's camera looks level at the face
        el = np.degrees(np.arcsin(np.clip(np.dot(d0, u), -1.0, 1.0)))
        el = float(np.clip(el, -max_elevation_deg, max_elevation_deg))
        d0 = _unit(np.cos(np.radians(el)) * _unit(across) + np.sin(np.radians(el)) * u)
    u = u - np.dot(u, d0) * d0
    if np.linalg.norm(u) < 1e-3:  # looking along up: any axis across the view will do
        u = np.cross(d0, [1.0, 0.0, 0.0] if abs(d0[0]) < 0.9 else [0.0, 1.0, 0.0])
    u = _unit(u)
    distance = 3.0 * extent + 50.0
    vms, ks = [], []
    for az in azimuths_deg:
        eye = target + distance * _rotate(d0, u, float(az))
        vm = look_at(eye, target, up=u)
        cam = pts @ vm[:3, :3].T + vm[:3, 3]
        z = np.maximum(cam[:, 2], 1e-6)
        half = max(
            float(np.percentile(np.abs(cam[:, 0] / z), 99.5)),
            float(np.percentile(np.abs(cam[:, 1] / z), 99.5)),
            1e-6,
        )
        f = 0.5 * size / (half * margin)
        vms.append(vm)
        ks.append([[f, 0.0, size / 2], [0.0, f, size / 2], [0.0, 0.0, 1.0]])
    n = len(vms)
    return Cameras(np.stack(vms), np.array(ks), [size] * n, [size] * n, [f"view{i}" for i in range(n)])
