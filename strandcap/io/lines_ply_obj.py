"""Polylines as ``.ply`` (vertex + edge elements) and ``.obj`` (``v`` and ``l`` lines).

PLY layout written by strandcap (binary little-endian):

- ``vertex``: float x, y, z; optional float width; optional float red, green, blue (0-1).
- ``edge``: int vertex1, vertex2 (consecutive points of one strand).
- ``strand`` (strandcap extension, ignored by other tools): float root_u, root_v, int
  root_face, float root_b0..root_b2, char region, uchar grounded.

Readers rebuild strands from the edges, whatever their order or direction, so PLY polylines
from other tools load too. Neither format carries a unit; ``unit_mm`` defaults to 1.
"""

from __future__ import annotations

import io

import numpy as np
from plyfile import PlyData, PlyElement

from strandcap.core import Strands
from strandcap.core.errors import FormatError
from strandcap.io.atomic import atomic_path, write_bytes_atomic
from strandcap.io.registry import Format, register


def write_ply_lines(strands: Strands, path, unit_mm: float = 1.0) -> None:
    fields = [("x", "<f4"), ("y", "<f4"), ("z", "<f4")]
    if strands.widths is not None:
        fields.append(("width", "<f4"))
    if strands.colors is not None:
        fields += [("red", "<f4"), ("green", "<f4"), ("blue", "<f4")]
    v = np.empty(strands.n_points, dtype=fields)
    pts = strands.points.astype(np.float64) / unit_mm
    v["x"], v["y"], v["z"] = pts[:, 0], pts[:, 1], pts[:, 2]
    if strands.widths is not None:
        v["width"] = strands.widths / unit_mm
    if strands.colors is not None:
        v["red"], v["green"], v["blue"] = strands.colors.T
    a = np.arange(strands.n_points - 1, dtype=np.int64)
    a = a[~np.isin(a + 1, strands.offsets[:-1])]  # no edge into a strand's first point
    e = np.empty(a.size, dtype=[("vertex1", "<i4"), ("vertex2", "<i4")])
    e["vertex1"], e["vertex2"] = a, a + 1
    s = np.empty(
        strands.n_strands,
        dtype=[
            ("root_u", "<f4"),
            ("root_v", "<f4"),
            ("root_face", "<i4"),
            ("root_b0", "<f4"),
            ("root_b1", "<f4"),
            ("root_b2", "<f4"),
            ("region", "i1"),
            ("grounded", "u1"),
            ("first_vertex", "<i4"),
        ],
    )
    s["root_u"], s["root_v"] = strands.root_uv.T
    s["root_face"] = strands.root_face
    s["root_b0"], s["root_b1"], s["root_b2"] = strands.root_bary.T
    s["region"], s["grounded"] = strands.region, strands.grounded
    s["first_vertex"] = strands.offsets[:-1]
    ply = PlyData(
        [PlyElement.describe(v, "vertex"), PlyElement.describe(e, "edge"), PlyElement.describe(s, "strand")],
        text=False,
        byte_order="<",
    )
    with atomic_path(path) as tmp:
        ply.write(str(tmp))


def _chains_from_edges(n_points: int, e1: np.ndarray, e2: np.ndarray, path):
    """Order points into strands from undirected edges; returns ``(order (P,), offsets)``."""
    if e1.size and (min(e1.min(), e2.min()) < 0 or max(e1.max(), e2.max()) >= n_points):
        raise FormatError(path, "an edge refers to a vertex that does not exist")
    # Fast path: strandcap and most tools write edges (i, i + 1) in order.
    if np.all(e2 - e1 == 1):
        linked = np.zeros(max(n_points - 1, 0), bool)
        linked[e1] = True
        starts = np.concatenate([[0], np.flatnonzero(~linked) + 1]) if n_points else np.zeros(0)
        offsets = np.concatenate([starts, [n_points]]).astype(np.int64)
        return np.arange(n_points), offsets
    deg = np.bincount(np.concatenate([e1, e2]), minlength=n_points)
    if deg.size and deg.max() > 2:
        raise FormatError(path, "edges branch (a vertex has more than two edges); not polylines")
    nbr = np.full((n_points, 2), -1, np.int64)
    fill = np.zeros(n_points, np.int64)
    for a, b in zip(e1.tolist(), e2.tolist(), strict=True):  # foreign layout only
        nbr[a, fill[a]] = b
        fill[a] += 1
        nbr[b, fill[b]] = a
        fill[b] += 1
    seen = np.zeros(n_points, bool)
    order, offsets = [], [0]
    for start in [*np.flatnonzero(deg < 2).tolist(), *range(n_points)]:
        if seen[start]:
            continue
        prev, cur = -1, start
        while cur != -1 and not seen[cur]:
            seen[cur] = True
            order.append(cur)
            a, b = nbr[cur]
            prev, cur = cur, (b if a == prev else a)
        offsets.append(len(order))
    return np.asarray(order, np.int64), np.asarray(offsets, np.int64)


def read_ply_lines(path, unit_mm: float = 1.0) -> Strands:
    ply = PlyData.read(str(path))
    names = [el.name for el in ply.elements]
    if "vertex" not in names:
        raise FormatError(path, "has no vertex element")
    v = ply["vertex"].data
    for c in ("x", "y", "z"):
        if c not in v.dtype.names:
            raise FormatError(path, f"vertex element lacks property {c}")
    pts = np.stack([v["x"], v["y"], v["z"]], 1).astype(np.float64) * unit_mm
    if "edge" not in names:
        raise FormatError(path, "has no edge element, so it holds points, not polylines")
    e = ply["edge"].data
    if "vertex1" not in e.dtype.names or "vertex2" not in e.dtype.names:
        raise FormatError(path, "edge element lacks vertex1/vertex2")
    order, offsets = _chains_from_edges(
        len(pts), e["vertex1"].astype(np.int64), e["vertex2"].astype(np.int64), path
    )
    kw = {}
    if "width" in v.dtype.names:
        kw["widths"] = v["width"][order].astype(np.float64) * unit_mm
    if all(c in v.dtype.names for c in ("red", "green", "blue")):
        rgb = np.stack([v["red"], v["green"], v["blue"]], 1)[order].astype(np.float32)
        kw["colors"] = rgb / 255.0 if v["red"].dtype.kind == "u" else rgb
    if "strand" in names:
        s = ply["strand"].data
        if len(s) != len(offsets) - 1:
            raise FormatError(path, f"strand element has {len(s)} rows for {len(offsets) - 1} strands")
        kw.update(
            root_uv=np.stack([s["root_u"], s["root_v"]], 1),
            root_face=s["root_face"],
            root_bary=np.stack([s["root_b0"], s["root_b1"], s["root_b2"]], 1),
            region=s["region"],
            grounded=s["grounded"].astype(bool),
        )
    return Strands(pts[order], offsets, **kw)


def write_obj_lines(strands: Strands, path, unit_mm: float = 1.0) -> None:
    buf = io.StringIO()
    buf.write(f"# strandcap strands: {strands.n_strands} strands, {strands.n_points} points\n")
    np.savetxt(buf, strands.points.astype(np.float64) / unit_mm, fmt="v %.7g %.7g %.7g")
    idx = (np.arange(strands.n_points) + 1).astype(str)
    for a, b in zip(strands.offsets[:-1].tolist(), strands.offsets[1:].tolist(), strict=True):
        buf.write("l " + " ".join(idx[a:b]) + "\n")
    write_bytes_atomic(path, buf.getvalue().encode("ascii"))


def read_obj_lines(path, unit_mm: float = 1.0) -> Strands:
    verts, lines = [], []
    with open(path, encoding="utf-8") as f:
        for no, line in enumerate(f, 1):
            if line.startswith("v "):
                verts.append(line[2:])
            elif line.startswith("l "):
                try:
                    ids = [int(t.split("/")[0]) for t in line[2:].split()]
                except ValueError:
                    raise FormatError(path, f"line {no}: bad 'l' record") from None
                lines.append(ids)
    if not verts:
        raise FormatError(path, "has no vertices")
    try:
        pts = np.loadtxt(verts, dtype=np.float64, ndmin=2)[:, :3]
    except ValueError:
        raise FormatError(path, "has a malformed 'v' record") from None
    if not lines:
        raise FormatError(path, "has no 'l' (polyline) records")
    n = len(pts)
    flat = np.concatenate([np.asarray(ids, np.int64) for ids in lines])
    flat = np.where(flat < 0, flat + n, flat - 1)  # OBJ is 1-based; negatives count from the end
    if flat.min() < 0 or flat.max() >= n:
        raise FormatError(path, "an 'l' record refers to a vertex that does not exist")
    offsets = np.zeros(len(lines) + 1, np.int64)
    np.cumsum([len(ids) for ids in lines], out=offsets[1:])
    return Strands(pts[flat] * unit_mm, offsets)


register(
    Format(
        "ply-lines",
        "strands",
        (".ply",),
        read_ply_lines,
        write_ply_lines,
        "PLY polylines (vertex + edge), with strandcap's per-strand attributes",
    )
)
register(
    Format("obj-lines", "strands", (".obj",), read_obj_lines, write_obj_lines, "Wavefront OBJ 'l' polylines")
)
