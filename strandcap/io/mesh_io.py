"""Head meshes: Wavefront OBJ with UVs (seams kept, faces triangulated), PLY/OFF/STL via trimesh.

The OBJ reader keeps vertex and texture indices apart (``faces`` and ``face_uvs``), so UV seams
survive; polygons are fan-triangulated; ``g``/``o`` group names become per-face region labels.
``unit_mm`` (default 1) converts the file's units to mm.
"""

from __future__ import annotations

import io

import numpy as np

from strandcap.core import HeadMesh
from strandcap.core.errors import FormatError
from strandcap.io.atomic import write_bytes_atomic
from strandcap.io.registry import Format, register


def read_obj_mesh(path, unit_mm: float = 1.0) -> HeadMesh:
    v, vt, vn = [], [], []
    tri_v, tri_t, tri_g = [], [], []
    groups: list[str] = []
    group = -1
    missing_uv = False
    with open(path, encoding="utf-8", errors="replace") as f:
        for no, line in enumerate(f, 1):
            tag, _, rest = line.strip().partition(" ")
            if tag == "v":
                v.append(rest)
            elif tag == "vt":
                vt.append(rest)
            elif tag == "vn":
                vn.append(rest)
            elif tag in ("g", "o"):
                name = rest.strip() or "default"
                if name not in groups:
                    groups.append(name)
                group = groups.index(name)
            elif tag == "f":
                corners = rest.split()
                if len(corners) < 3:
                    raise FormatError(path, f"line {no}: a face needs at least 3 corners")
                try:
                    vi = [int(c.split("/")[0]) for c in corners]
                    ti = [
                        int(c.split("/")[1]) if c.count("/") >= 1 and c.split("/")[1] else 0 for c in corners
                    ]
                except ValueError:
                    raise FormatError(path, f"line {no}: malformed face record") from None
                missing_uv |= 0 in ti
                for k in range(1, len(corners) - 1):  # fan triangulation
                    tri_v.append((vi[0], vi[k], vi[k + 1]))
                    tri_t.append((ti[0], ti[k], ti[k + 1]))
                    tri_g.append(group)
    if not v:
        raise FormatError(path, "has no vertices")
    if not tri_v:
        raise FormatError(path, "has no faces")
    verts = _parse_floats(v, 3, path, "v") * unit_mm
    faces = _fix_index(np.asarray(tri_v, np.int64), len(verts), path, "vertex")
    uvs = face_uvs = None
    if vt and not missing_uv:
        uvs = _parse_floats(vt, 2, path, "vt")
        face_uvs = _fix_index(np.asarray(tri_t, np.int64), len(uvs), path, "texture")
    regions = np.asarray(tri_g, np.int16) if groups else None
    return HeadMesh(verts, faces, uvs, face_uvs, face_regions=regions, region_names=groups)


def _parse_floats(rows, width, path, tag):
    try:
        arr = np.loadtxt(rows, dtype=np.float64, ndmin=2, usecols=range(width))
    except ValueError:
        raise FormatError(path, f"has a malformed '{tag}' record") from None
    return arr


def _fix_index(idx, n, path, what):
    idx = np.where(idx < 0, idx + n, idx - 1)  # 1-based; negatives count back from the end
    if idx.min() < 0 or idx.max() >= n:
        raise FormatError(path, f"a face refers to a {what} index that does not exist")
    return idx


def write_obj_mesh(mesh: HeadMesh, path, unit_mm: float = 1.0) -> None:
    buf = io.StringIO()
    buf.write(f"# strandcap head mesh, unit_mm={unit_mm:g}\n")
    np.savetxt(buf, mesh.vertices.astype(np.float64) / unit_mm, fmt="v %.7g %.7g %.7g")
    if mesh.has_uvs:
        np.savetxt(buf, mesh.uvs, fmt="vt %.7g %.7g")
    fv = mesh.faces + 1
    order = np.arange(mesh.n_faces)
    groups = mesh.face_regions
    if groups is not None:
        order = np.argsort(groups, kind="stable")
    last = None
    for i in order.tolist():
        if groups is not None and groups[i] != last:
            last = groups[i]
            name = mesh.region_names[last] if 0 <= last < len(mesh.region_names) else "default"
            buf.write(f"g {name}\n")
        if mesh.has_uvs:
            ft = mesh.face_uvs[i] + 1
            buf.write(f"f {fv[i, 0]}/{ft[0]} {fv[i, 1]}/{ft[1]} {fv[i, 2]}/{ft[2]}\n")
        else:
            buf.write(f"f {fv[i, 0]} {fv[i, 1]} {fv[i, 2]}\n")
    write_bytes_atomic(path, buf.getvalue().encode("utf-8"))


def read_trimesh_mesh(path, unit_mm: float = 1.0) -> HeadMesh:
    import trimesh

    m = trimesh.load(str(path), force="mesh", process=False)
    if not isinstance(m, trimesh.Trimesh) or len(m.faces) == 0:
        raise FormatError(path, "holds no triangle mesh")
    uv = getattr(getattr(m, "visual", None), "uv", None)
    faces = np.asarray(m.faces, np.int64)
    if uv is not None and len(uv) == len(m.vertices):
        return HeadMesh(np.asarray(m.vertices) * unit_mm, faces, uv, faces)
    return HeadMesh(np.asarray(m.vertices) * unit_mm, faces)


register(
    Format("obj", "mesh", (".obj",), read_obj_mesh, write_obj_mesh, "Wavefront OBJ with UVs (seams kept)")
)
register(
    Format(
        "trimesh",
        "mesh",
        (".ply", ".off", ".stl", ".glb", ".gltf"),
        read_trimesh_mesh,
        None,
        "other mesh formats through trimesh (per-vertex UVs only)",
    )
)
