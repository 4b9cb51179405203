"""The standard 3D Gaussian Splatting ``.ply`` (as written by the 3DGS reference code).

One binary little-endian ``vertex`` element with float properties, in this order:
``x y z nx ny nz f_dc_0..2 f_rest_0..(3(K-1)-1) opacity scale_0..2 rot_0..3`` (+ strandcap's
optional int ``label``). ``f_rest`` is channel-major: ``f_rest[c * (K - 1) + k]`` is coefficient
``k + 1`` of colour channel ``c``. ``opacity`` is the logit, ``scale_*`` log-scales, ``rot_*``
a wxyz quaternion: exactly GaussianSet's storage, so the file is lossless. ``unit_mm`` (default
1) scales positions and log-scales for files made in other units.

A Gaussian with a NaN or infinite value or a zero-length rotation (a diverged training's) makes
the file unreadable, in one sentence that counts them; ``drop_invalid=True`` reads the others
and logs how many it left out (:func:`screened_gaussians`, the native ``.npz`` reader's too).
"""

from __future__ import annotations

import logging

import numpy as np
from plyfile import PlyData, PlyElement

from strandcap.core import GaussianSet
from strandcap.core.errors import FormatError
from strandcap.io.atomic import atomic_path
from strandcap.io.registry import Format, register


def write_gaussians_ply(g: GaussianSet, path, unit_mm: float = 1.0) -> None:
    k = g.sh.shape[1]
    names = ["x", "y", "z", "nx", "ny", "nz", "f_dc_0", "f_dc_1", "f_dc_2"]
    names += [f"f_rest_{i}" for i in range(3 * (k - 1))]
    names += ["opacity", "scale_0", "scale_1", "scale_2", "rot_0", "rot_1", "rot_2", "rot_3"]
    dtype = [(n, "<f4") for n in names] + ([("label", "<i4")] if g.labels is not None else [])
    v = np.zeros(len(g), dtype=dtype)
    means = g.means.astype(np.float64) / unit_mm
    for i, c in enumerate("xyz"):
        v[c] = means[:, i]
    for c in range(3):
        v[f"f_dc_{c}"] = g.sh[:, 0, c]
        for j in range(k - 1):
            v[f"f_rest_{c * (k - 1) + j}"] = g.sh[:, j + 1, c]
    v["opacity"] = g.opacity_logits
    log_s = g.log_scales.astype(np.float64) - np.log(unit_mm)
    for i in range(3):
        v[f"scale_{i}"] = log_s[:, i]
    for i in range(4):
        v[f"rot_{i}"] = g.quats[:, i]
    if g.labels is not None:
        v["label"] = g.labels
    with atomic_path(path) as tmp:
        PlyData([PlyElement.describe(v, "vertex")], text=False, byte_order="<").write(str(tmp))


log = logging.getLogger(__name__)


def screened_gaussians(path, drop_invalid: bool, means, log_scales, quats, opacity_logits, sh, labels=None):
    """A GaussianSet of the given rows (``means (N, 3)``, ``log_scales (N, 3)``, ``quats (N, 4)``,
    ``opacity_logits (N,)``, ``sh (N, K, 3)``, ``labels (N,)`` or None) read from ``path``.
    Rows with a non-finite value or a zero-length quaternion raise one FormatError, or with
    ``drop_invalid`` are left out (a warning counts them; all of them invalid is an error)."""
    arrays = [np.asarray(a) for a in (means, log_scales, quats, opacity_logits, sh)]
    n = len(arrays[0])
    bad = np.zeros(n, bool)
    for a in arrays:
        bad |= ~np.isfinite(a.reshape(n, -1)).all(1)
    with np.errstate(invalid="ignore", over="ignore"):
        bad |= ~(np.linalg.norm(np.asarray(quats, np.float64), axis=1) >= 1e-12)
    if bad.any():
        what = f"{int(bad.sum())} of {n} Gaussians hold non-finite values (NaN or inf)"
        what += " or zero-length rotations"
        if not drop_invalid or bad.all():
            hint = "" if bad.all() else "; trace, convert and merge read the others with --drop-invalid"
            raise FormatError(path, what + hint)
        log.warning("%s: %s; left out", path, what)
        keep = ~bad
        arrays = [a[keep] for a in arrays]
        labels = None if labels is None else np.asarray(labels)[keep]
    return GaussianSet(*arrays, labels)


def read_gaussians_ply(path, unit_mm: float = 1.0, drop_invalid: bool = False) -> GaussianSet:
    ply = PlyData.read(str(path))
    if "vertex" not in [e.name for e in ply.elements]:
        raise FormatError(path, "has no vertex element")
    v = ply["vertex"].data
    have = set(v.dtype.names)
    need = (
        ["x", "y", "z", "opacity", "f_dc_0", "f_dc_1", "f_dc_2"]
        + [f"scale_{i}" for i in range(3)]
        + [f"rot_{i}" for i in range(4)]
    )
    missing = [n for n in need if n not in have]
    if missing:
        raise FormatError(path, f"is not a 3DGS .ply (missing {', '.join(missing[:4])})")
    n_rest = sum(1 for n in have if n.startswith("f_rest_"))
    if n_rest % 3 or int(round(np.sqrt(n_rest // 3 + 1))) ** 2 != n_rest // 3 + 1:
        raise FormatError(path, f"has {n_rest} f_rest properties, not 3((deg+1)^2 - 1)")
    k = n_rest // 3 + 1
    col = lambda n: np.asarray(v[n], np.float64)  # noqa: E731
    means = np.stack([col("x"), col("y"), col("z")], 1) * unit_mm
    sh = np.zeros((len(v), k, 3), np.float32)
    for c in range(3):
        sh[:, 0, c] = col(f"f_dc_{c}")
        for j in range(k - 1):
            sh[:, j + 1, c] = col(f"f_rest_{c * (k - 1) + j}")
    log_scales = np.stack([col(f"scale_{i}") for i in range(3)], 1) + np.log(unit_mm)
    quats = np.stack([col(f"rot_{i}") for i in range(4)], 1)
    labels = np.asarray(v["label"]) if "label" in have else None
    with np.errstate(invalid="ignore", over="ignore"):  # +-inf scales or units: screened below
        return screened_gaussians(path, drop_invalid, means, log_scales, quats, col("opacity"), sh, labels)


register(
    Format(
        "3dgs-ply",
        "gaussians",
        (".ply",),
        read_gaussians_ply,
        write_gaussians_ply,
        "standard 3D Gaussian Splatting PLY (opens in splat viewers)",
    )
)
