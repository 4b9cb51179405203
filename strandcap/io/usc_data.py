"""USC-HairSalon ``.data`` (Hu et al. 2015), read and write.

Layout (little-endian): int32 number of strands; then per strand int32 number of vertices
followed by that many float32 (x, y, z). Strands with a single vertex (placeholders in the
database) are kept. The database is in metres, so ``unit_mm`` defaults to 1000.
"""

from __future__ import annotations

import numpy as np

from strandcap.core import Strands
from strandcap.core.errors import FormatError
from strandcap.io.atomic import write_bytes_atomic
from strandcap.io.registry import Format, register

USC_UNIT_MM = 1000.0


def write_usc_data(strands: Strands, path, unit_mm: float = USC_UNIT_MM) -> None:
    s, p = strands.n_strands, strands.n_points
    buf = np.empty(1 + s + 3 * p, dtype="<i4")
    buf[0] = s
    # strand i's count sits after the counts and coordinates of all earlier strands
    header_pos = 1 + strands.offsets[:-1] * 3 + np.arange(s)
    buf[header_pos] = strands.counts
    is_coord = np.ones(buf.size, bool)
    is_coord[0] = False
    is_coord[header_pos] = False
    coords = (strands.points.astype(np.float64) / unit_mm).astype("<f4")
    buf[is_coord] = coords.reshape(-1).view("<i4")
    write_bytes_atomic(path, buf.tobytes())


def read_usc_data(path, unit_mm: float = USC_UNIT_MM) -> Strands:
    data = open(path, "rb").read()
    if len(data) < 4:
        raise FormatError(path, "truncated: no strand count")
    words = np.frombuffer(data[: len(data) // 4 * 4], "<i4")
    s = int(words[0])
    if s < 0:
        raise FormatError(path, f"negative strand count {s}")
    if len(data) % 4:
        raise FormatError(path, "size is not a multiple of 4 bytes")
    counts = np.empty(s, np.int64)
    pos = 1
    for i in range(s):  # each count's position depends on the previous counts
        if pos >= words.size:
            raise FormatError(path, f"truncated at strand {i} of {s}")
        n = int(words[pos])
        if n < 1:
            raise FormatError(path, f"strand {i} has {n} vertices")
        counts[i] = n
        pos += 1 + 3 * n
    if pos > words.size:
        raise FormatError(path, f"truncated: strand {s - 1} needs {pos * 4} bytes, file has {len(data)}")
    if pos < words.size:
        raise FormatError(path, f"{(words.size - pos) * 4} unexpected trailing bytes")
    offsets = np.zeros(s + 1, np.int64)
    np.cumsum(counts, out=offsets[1:])
    header_pos = 1 + offsets[:-1] * 3 + np.arange(s)
    is_coord = np.ones(words.size, bool)
    is_coord[0] = False
    is_coord[header_pos] = False
    points = words[is_coord].view("<f4").reshape(-1, 3).astype(np.float64) * unit_mm
    return Strands(points, offsets)


register(
    Format(
        "usc-data",
        "strands",
        (".data",),
        read_usc_data,
        write_usc_data,
        "USC-HairSalon .data (metres by default)",
    )
)
