"""The standard 3D Gaussian Splatting ``.ply`` (as written by the 3DGS reference code).

One binary little-endian ``vertex`` element with float properties, in this order:
``x y z nx ny nz f_dc_0..2 f_rest_0..(3(K-1)-1) opacity scale_0..2 rot_0..3`` (+ strandcap's
optional int ``label``). ``f_rest`` is channel-major: ``f_rest[c * (K - 1) + k]`` is coefficient
``k + 1`` of colour channel ``c``. ``opacity`` is the logit, ``scale_*`` log-scales, ``rot_*``
a wxyz quaternion: exactly GaussianSet's storage, so the file is lossless. ``unit_mm`` (default
1) scales positions and log-scales for files made in other units.

A Gaussian with a NaN or infinite value or a zero-length rotation (a diverged training's) makes
the file unreadable, in one sentence that counts them; ``drop_invalid=True`` reads the others
and logs how many it left out (``strandcap.io.gaussian_rows.screened_gaussians``, the native
``.npz`` reader's too).
"""

from __future__ import annotations

import numpy as np
from plyfile import PlyData, PlyElement

from strandcap.core import GaussianSet
from strandcap.core.errors import FormatError
from strandcap.io.atomic import atomic_path
from strandcap.io.gaussian_rows import screened_gaussians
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
