"""Native lossless ``.npz`` for Strands and GaussianSets."""

from __future__ import annotations

import io

import numpy as np

from strandcap.core import GaussianSet, Strands
from strandcap.core.conventions import HAIR_REGIONS
from strandcap.core.errors import FormatError
from strandcap.io.atomic import write_bytes_atomic
from strandcap.io.gaussian_rows import screened_gaussians
from strandcap.io.registry import Format, register

STRANDS_TAG = "strandcap.strands/1"
GAUSSIANS_TAG = "strandcap.gaussians/1"


def write_strands_npz(strands: Strands, path, compress: bool = False) -> None:
    arrays = {k: getattr(strands, k) for k in strands.__slots__ if getattr(strands, k) is not None}
    arrays["format"] = np.array(STRANDS_TAG)
    arrays["hair_regions"] = np.array(HAIR_REGIONS)
    buf = io.BytesIO()
    (np.savez_compressed if compress else np.savez)(buf, **arrays)
    write_bytes_atomic(path, buf.getbuffer())


def _load(path, tag: str, required: tuple[str, ...]):
    with np.load(path, allow_pickle=False) as z:
        data = {k: z[k] for k in z.files}
    if "format" not in data or str(data["format"]) != tag:
        found = str(data.get("format", "no format tag"))
        raise FormatError(path, f"is not a strandcap {tag.split('/')[0].split('.')[-1]} file ({found})")
    missing = [k for k in required if k not in data]
    if missing:
        raise FormatError(path, f"lacks the array(s) {', '.join(missing)}")
    return data


def read_strands_npz(path) -> Strands:
    data = _load(path, STRANDS_TAG, ("points", "offsets"))
    names = tuple(str(n) for n in data.get("hair_regions", HAIR_REGIONS))
    if names != HAIR_REGIONS[: len(names)]:
        raise FormatError(path, "uses a different hair-region table than this strandcap")
    keys = ("root_uv", "root_face", "root_bary", "region", "grounded", "widths", "colors")
    return Strands(data["points"], data["offsets"], **{k: data.get(k) for k in keys})


def write_gaussians_npz(g: GaussianSet, path, compress: bool = False) -> None:
    arrays = {k: getattr(g, k) for k in g.__slots__ if getattr(g, k) is not None}
    arrays["format"] = np.array(GAUSSIANS_TAG)
    buf = io.BytesIO()
    (np.savez_compressed if compress else np.savez)(buf, **arrays)
    write_bytes_atomic(path, buf.getbuffer())


def read_gaussians_npz(path, drop_invalid: bool = False) -> GaussianSet:
    """Read a native Gaussian ``.npz``; invalid Gaussians as in ``strandcap.io.gaussians_ply``."""
    d = _load(path, GAUSSIANS_TAG, ("means", "log_scales", "quats", "opacity_logits", "sh"))
    rows = (d["means"], d["log_scales"], d["quats"], d["opacity_logits"], d["sh"], d.get("labels"))
    return screened_gaussians(path, drop_invalid, *rows)


register(
    Format(
        "npz",
        "strands",
        (".npz",),
        read_strands_npz,
        write_strands_npz,
        "strandcap native, lossless (all attributes)",
    )
)
register(
    Format(
        "npz", "gaussians", (".npz",), read_gaussians_npz, write_gaussians_npz, "strandcap native, lossless"
    )
)
