"""Cem Yuksel's ``.hair`` format (cyHairFile), read and write.

Layout (little-endian), exactly as published:

=======  ==========================================================
bytes    header field
=======  ==========================================================
0-3      ``"HAIR"``
4-7      uint32 number of strands
8-11     uint32 total number of points
12-15    uint32 bit array: 1 segments, 2 points, 4 thickness, 8 transparency, 16 color
16-19    uint32 default segments per strand (used without a segments array)
20-23    float32 default thickness
24-27    float32 default transparency
28-39    float32[3] default color
40-127   char[88] file information
=======  ==========================================================

Then, in this order and only if their bit is set: uint16 segments per strand, float32[3]
points, float32 thickness per point, float32 transparency per point, float32[3] color per
point. The format has no unit; strandcap writes millimetres unless told otherwise.
"""

from __future__ import annotations

import struct

import numpy as np

from strandcap import __version__
from strandcap.core import Strands
from strandcap.core.errors import FormatError
from strandcap.io.atomic import write_bytes_atomic
from strandcap.io.registry import Format, register

HEADER = struct.Struct("<4sIIIIff3f88s")
assert HEADER.size == 128

BIT_SEGMENTS, BIT_POINTS, BIT_THICKNESS, BIT_TRANSPARENCY, BIT_COLOR = 1, 2, 4, 8, 16
DEFAULT_THICKNESS_MM = 0.08


def write_hair(strands: Strands, path, unit_mm: float = 1.0, info: str | None = None) -> None:
    """Write ``strands`` to ``path`` (points divided by ``unit_mm``)."""
    segs = strands.counts - 1
    if segs.size and segs.max() > 0xFFFF:
        raise FormatError(path, f"a strand has {segs.max()} segments; .hair allows at most 65535")
    flags = BIT_SEGMENTS | BIT_POINTS
    if strands.widths is not None:
        flags |= BIT_THICKNESS
    if strands.colors is not None:
        flags |= BIT_COLOR
    default_segs = int(segs[0]) if segs.size else 0
    text = (info or f"strandcap {__version__}; unit_mm={unit_mm:g}").encode("ascii", "replace")
    header = HEADER.pack(
        b"HAIR",
        strands.n_strands,
        strands.n_points,
        flags,
        default_segs,
        DEFAULT_THICKNESS_MM / unit_mm,
        0.0,
        0.35,
        0.25,
        0.15,
        text[:88].ljust(88, b"\0"),
    )
    parts = [
        header,
        segs.astype("<u2").tobytes(),
        (strands.points.astype(np.float64) / unit_mm).astype("<f4").tobytes(),
    ]
    if strands.widths is not None:
        parts.append((strands.widths.astype(np.float64) / unit_mm).astype("<f4").tobytes())
    if strands.colors is not None:
        parts.append(strands.colors.astype("<f4").tobytes())
    write_bytes_atomic(path, b"".join(parts))


def read_hair_header(data: bytes, path=None) -> dict:
    """The 128-byte header as a dict (raises FormatError on a bad header)."""
    if len(data) < HEADER.size:
        raise FormatError(path, f"truncated: {len(data)} bytes, a .hair header needs 128")
    magic, ns, npts, flags, dseg, dthick, dtrans, r, g, b, info = HEADER.unpack_from(data)
    if magic != b"HAIR":
        raise FormatError(path, f"wrong magic {magic!r}, expected b'HAIR'")
    if flags >> 5:
        raise FormatError(path, f"header sets reserved flag bits (0x{flags:08x})")
    return {
        "n_strands": ns,
        "n_points": npts,
        "flags": flags,
        "default_segments": dseg,
        "default_thickness": dthick,
        "default_transparency": dtrans,
        "default_color": (r, g, b),
        "info": info.split(b"\0", 1)[0].decode("ascii", "replace"),
    }


def read_hair(path, unit_mm: float = 1.0) -> Strands:
    """Read a ``.hair`` file; points and thickness are multiplied by ``unit_mm``."""
    data = open(path, "rb").read()
    h = read_hair_header(data, path)
    ns, npts, flags = h["n_strands"], h["n_points"], h["flags"]
    if not flags & BIT_POINTS:
        raise FormatError(path, "has no points array")
    expected = HEADER.size + (2 * ns if flags & BIT_SEGMENTS else 0) + 12 * npts
    expected += 4 * npts * bool(flags & BIT_THICKNESS) + 4 * npts * bool(flags & BIT_TRANSPARENCY)
    expected += 12 * npts * bool(flags & BIT_COLOR)
    if len(data) < expected:
        raise FormatError(path, f"truncated: header promises {expected} bytes, file has {len(data)}")
    pos = HEADER.size
    if flags & BIT_SEGMENTS:
        segs = np.frombuffer(data, "<u2", ns, pos).astype(np.int64)
        pos += 2 * ns
    else:
        segs = np.full(ns, h["default_segments"], np.int64)
    counts = segs + 1
    if int(counts.sum()) != npts:
        raise FormatError(
            path, f"segment counts add up to {int(counts.sum())} points but the header says {npts}"
        )

    def take(n, width):
        nonlocal pos
        arr = (
            np.frombuffer(data, "<f4", n * width, pos).reshape(n, width)
            if width > 1
            else np.frombuffer(data, "<f4", n, pos)
        )
        pos += 4 * n * width
        return arr

    points = take(npts, 3).astype(np.float64) * unit_mm
    widths = take(npts, 1).astype(np.float64) * unit_mm if flags & BIT_THICKNESS else None
    if flags & BIT_TRANSPARENCY:
        take(npts, 1)  # strandcap keeps no per-point transparency
    colors = take(npts, 3) if flags & BIT_COLOR else None
    offsets = np.zeros(ns + 1, np.int64)
    np.cumsum(counts, out=offsets[1:])
    return Strands(points, offsets, widths=widths, colors=colors)


register(
    Format(
        "hair", "strands", (".hair",), read_hair, write_hair, "Cem Yuksel's HAIR (points, thickness, color)"
    )
)
