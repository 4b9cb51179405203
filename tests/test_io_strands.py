"""Round trips for every strand/Gaussian/mesh format, and byte-exact layouts."""

import struct

import numpy as np
import pytest
from helpers import random_strands, uv_sphere

from strandcap.core import GaussianSet, Strands
from strandcap.io import (
    read_gaussians,
    read_mesh,
    read_strands,
    write_gaussians,
    write_mesh,
    write_strands,
)
from strandcap.io.hair_yuksel import read_hair_header

FULL = ("root_uv", "root_face", "root_bary", "region", "grounded", "widths", "colors")


def same(a: Strands, b: Strands, attrs, atol=1e-5):
    np.testing.assert_array_equal(a.offsets, b.offsets)
    np.testing.assert_allclose(a.points, b.points, atol=atol, rtol=1e-6)
    for k in attrs:
        x, y = getattr(a, k), getattr(b, k)
        assert y is not None, k
        if x.dtype.kind == "f":
            np.testing.assert_allclose(x, y, atol=atol, equal_nan=True, err_msg=k)
        else:
            np.testing.assert_array_equal(x, y, err_msg=k)


@pytest.mark.parametrize(
    "ext, attrs",
    [
        (".npz", FULL),
        (".usda", FULL),
        (".usdc", FULL),
        (".usd", FULL),
        (".ply", FULL),
        (".hair", ("widths", "colors")),
        (".data", ()),
        (".obj", ()),
    ],
)
def test_strand_round_trip(tmp_path, ext, attrs):
    s = random_strands(25, seed=3)
    # ungrounded strands carry NaN root attributes; keep a few to test NaN survival
    s.root_uv[:3] = np.nan
    s.root_bary[:3] = np.nan
    s.root_face[:3] = -1
    path = tmp_path / f"s{ext}"
    write_strands(s, path)
    back = read_strands(path)
    same(s, back, attrs)
    if ext == ".npz":
        assert back.allclose(s, atol=0)


def test_empty_and_single_point_strands_round_trip(tmp_path):
    one = Strands.from_list([np.zeros((1, 3)), np.ones((3, 3))])
    for ext in (".npz", ".usdc", ".hair", ".data", ".ply"):
        write_strands(one, tmp_path / f"a{ext}")
        assert read_strands(tmp_path / f"a{ext}").allclose(one, atol=1e-6) or ext not in (".npz",)
        np.testing.assert_array_equal(read_strands(tmp_path / f"a{ext}").counts, [1, 3])
    empty = Strands.empty()
    for ext in (".npz", ".usdc", ".hair", ".data"):
        write_strands(empty, tmp_path / f"e{ext}")
        assert read_strands(tmp_path / f"e{ext}").n_strands == 0


def test_units_convert_on_read_and_write(tmp_path):
    s = random_strands(5, attributes=False)
    write_strands(s, tmp_path / "m.data")  # USC: metres by default
    raw = np.frombuffer((tmp_path / "m.data").read_bytes()[8:20], "<f4")
    np.testing.assert_allclose(raw, s.points[0] / 1000, rtol=1e-6)
    np.testing.assert_allclose(read_strands(tmp_path / "m.data").points, s.points, rtol=1e-5, atol=1e-4)
    write_strands(s, tmp_path / "cm.hair", unit_mm=10)
    np.testing.assert_allclose(read_strands(tmp_path / "cm.hair", unit_mm=10).points, s.points, atol=1e-4)
    np.testing.assert_allclose(read_strands(tmp_path / "cm.hair").points, s.points / 10, atol=1e-5)


def test_hair_header_byte_by_byte(tmp_path):
    s = Strands.from_list([np.zeros((3, 3)), np.ones((5, 3))], widths=np.full(8, 0.05))
    write_strands(s, tmp_path / "h.hair")
    data = (tmp_path / "h.hair").read_bytes()
    assert data[0:4] == b"HAIR"
    assert struct.unpack("<I", data[4:8])[0] == 2  # strands
    assert struct.unpack("<I", data[8:12])[0] == 8  # points
    assert struct.unpack("<I", data[12:16])[0] == 1 | 2 | 4  # segments, points, thickness
    assert struct.unpack("<I", data[16:20])[0] == 2  # default segments (first strand)
    assert struct.unpack("<f", data[20:24])[0] == pytest.approx(0.08)  # default thickness
    assert struct.unpack("<f", data[24:28])[0] == 0.0  # default transparency
    assert struct.unpack("<3f", data[28:40]) == pytest.approx((0.35, 0.25, 0.15))
    assert data[40:128].rstrip(b"\0").startswith(b"strandcap")
    assert len(data[40:128]) == 88
    # body: uint16 segments, float32 points, float32 thickness
    assert struct.unpack("<2H", data[128:132]) == (2, 4)
    np.testing.assert_array_equal(np.frombuffer(data, "<f4", 24, 132).reshape(8, 3), s.points)
    np.testing.assert_allclose(np.frombuffer(data, "<f4", 8, 132 + 96), 0.05)
    assert len(data) == 128 + 4 + 96 + 32
    h = read_hair_header(data)
    assert h["n_strands"] == 2 and h["flags"] == 7


def test_hair_without_segments_array_uses_default(tmp_path):
    header = struct.pack("<4sIIIIff3f88s", b"HAIR", 2, 6, 2, 2, 1.0, 0.0, 1, 1, 1, b"")
    pts = np.arange(18, dtype="<f4")
    (tmp_path / "d.hair").write_bytes(header + pts.tobytes())
    s = read_strands(tmp_path / "d.hair")
    np.testing.assert_array_equal(s.counts, [3, 3])
    np.testing.assert_array_equal(s.points.ravel(), pts)


def test_usc_data_layout_is_exact(tmp_path):
    s = Strands.from_list([np.full((2, 3), 1000.0), np.full((1, 3), 2000.0)])
    write_strands(s, tmp_path / "u.data")
    data = (tmp_path / "u.data").read_bytes()
    want = struct.pack("<i", 2) + struct.pack("<i6f", 2, *[1.0] * 6) + struct.pack("<i3f", 1, 2.0, 2.0, 2.0)
    assert data == want


def test_usd_opens_with_pxr_and_passes_schema_checks(tmp_path):
    from pxr import Usd, UsdGeom, UsdValidation

    s = random_strands(30)
    mesh = uv_sphere(n_lat=6, n_lon=8)
    path = tmp_path / "groom.usda"
    write_strands(s, path, mesh=mesh)
    stage = Usd.Stage.Open(str(path))
    assert UsdGeom.GetStageMetersPerUnit(stage) == pytest.approx(0.001)
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.y
    curves = UsdGeom.BasisCurves(stage.GetPrimAtPath("/Groom/strands"))
    assert curves and curves.GetTypeAttr().Get() == UsdGeom.Tokens.linear
    counts = curves.GetCurveVertexCountsAttr().Get()
    # schema-level consistency: interpolation sizes match the topology
    t = Usd.TimeCode.Default()
    assert curves.ComputeVertexDataSize(t) == len(s.points) == len(curves.GetWidthsAttr().Get())
    assert curves.ComputeUniformDataSize(t) == len(counts) == s.n_strands
    assert curves.GetWidthsInterpolation() == UsdGeom.Tokens.vertex
    for name in ("root_uv", "region", "root_face", "root_bary", "grounded"):
        pv = UsdGeom.PrimvarsAPI(curves.GetPrim()).GetPrimvar(name)
        assert pv.GetInterpolation() == UsdGeom.Tokens.uniform and len(pv.Get()) == s.n_strands
    assert (
        UsdGeom.PrimvarsAPI(curves.GetPrim()).GetPrimvar("root_uv").GetTypeName().role == "TextureCoordinate"
    )
    m = UsdGeom.Mesh(stage.GetPrimAtPath("/Groom/head"))
    st = UsdGeom.PrimvarsAPI(m.GetPrim()).GetPrimvar("st")
    assert st.GetInterpolation() == UsdGeom.Tokens.faceVarying and st.IsIndexed()
    valid, why = m.ValidateTopology(
        m.GetFaceVertexIndicesAttr().Get(), m.GetFaceVertexCountsAttr().Get(), len(m.GetPointsAttr().Get())
    )
    assert valid, why
    # extent covers every point
    ext = np.asarray(curves.GetExtentAttr().Get())
    assert np.all(s.points >= ext[0] - 1e-5) and np.all(s.points <= ext[1] + 1e-5)
    # Pixar's validation framework (what usdchecker runs) reports nothing
    validators = UsdValidation.ValidationRegistry().GetOrLoadAllValidators()
    errors = UsdValidation.ValidationContext(validators).Validate(stage)
    assert [e.GetMessage() for e in errors] == []
    # and the mesh reads back with its UVs
    back = read_mesh(path)
    assert back.allclose(mesh)


def test_usd_reader_converts_meters_per_unit(tmp_path):
    from pxr import Usd, UsdGeom, Vt

    path = tmp_path / "m.usda"
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageMetersPerUnit(stage, 0.01)  # centimetres
    c = UsdGeom.BasisCurves.Define(stage, "/c")
    c.CreateCurveVertexCountsAttr(Vt.IntArray([2]))
    c.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(np.array([[0, 0, 0], [1, 2, 3]], np.float32)))
    stage.GetRootLayer().Save()
    s = read_strands(path)
    np.testing.assert_allclose(s.points[1], [10, 20, 30])


def test_ply_polylines_from_other_tools_in_any_edge_order(tmp_path):
    from plyfile import PlyData, PlyElement

    v = np.zeros(5, dtype=[("x", "f4"), ("y", "f4"), ("z", "f4")])
    v["x"] = [0, 1, 2, 10, 11]
    e = np.array([(1, 0), (4, 3), (2, 1)], dtype=[("vertex1", "i4"), ("vertex2", "i4")])
    PlyData([PlyElement.describe(v, "vertex"), PlyElement.describe(e, "edge")], text=True).write(
        str(tmp_path / "x.ply")
    )
    s = read_strands(tmp_path / "x.ply")
    assert sorted(s.counts.tolist()) == [2, 3]
    runs = sorted(sorted(st[:, 0].tolist()) for st in s)
    assert runs == [[0, 1, 2], [10, 11]]
    # each strand is in path order (consecutive x differ by 1)
    for st in s:
        assert np.all(np.abs(np.diff(st[:, 0])) == 1)


def test_gaussians_3dgs_ply_layout_and_round_trip(tmp_path):
    from plyfile import PlyData

    rng = np.random.default_rng(0)
    n = 50
    g = GaussianSet(
        rng.normal(size=(n, 3)),
        rng.normal(size=(n, 3)),
        rng.normal(size=(n, 4)),
        rng.normal(size=n),
        rng.normal(size=(n, 16, 3)),
        rng.integers(0, 5, n),
    )
    write_gaussians(g, tmp_path / "g.ply")
    ply = PlyData.read(str(tmp_path / "g.ply"))
    names = ply["vertex"].data.dtype.names
    want = (
        ["x", "y", "z", "nx", "ny", "nz", "f_dc_0", "f_dc_1", "f_dc_2"]
        + [f"f_rest_{i}" for i in range(45)]
        + ["opacity", "scale_0", "scale_1", "scale_2", "rot_0", "rot_1", "rot_2", "rot_3", "label"]
    )
    assert list(names) == want
    assert ply.byte_order == "<" and not ply.text
    # channel-major f_rest: coefficient 1 of green is f_rest_15
    np.testing.assert_allclose(ply["vertex"]["f_rest_15"], g.sh[:, 1, 1], rtol=1e-6)
    np.testing.assert_allclose(ply["vertex"]["rot_0"], g.quats[:, 0], rtol=1e-6)  # w first
    back = read_gaussians(tmp_path / "g.ply")
    assert back.allclose(g, atol=1e-6)
    write_gaussians(g, tmp_path / "g.npz")
    assert read_gaussians(tmp_path / "g.npz").allclose(g, atol=0)
    # a unit change scales means and shifts log-scales
    write_gaussians(g, tmp_path / "m.ply", unit_mm=1000)
    gm = read_gaussians(tmp_path / "m.ply", unit_mm=1000)
    np.testing.assert_allclose(gm.means, g.means, atol=1e-5)
    np.testing.assert_allclose(gm.log_scales, g.log_scales, atol=1e-5)


def test_mesh_obj_round_trip_keeps_uv_seams_and_groups(tmp_path):
    m = uv_sphere(n_lat=8, n_lon=12)
    assert m.uvs.shape[0] != m.n_vertices  # seams
    write_mesh(m, tmp_path / "h.obj")
    back = read_mesh(tmp_path / "h.obj")
    assert back.allclose(m)
    # quads are fan-triangulated, groups become region labels, negative indices work
    (tmp_path / "q.obj").write_text(
        "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\n"
        "g skin\nf 1/1 2/2 3/3 4/4\ng lash\nf -4/-4 -3/-3 -2/-2\n"
    )
    q = read_mesh(tmp_path / "q.obj", unit_mm=100)
    assert q.n_faces == 3 and q.region_names == ("skin", "lash")
    np.testing.assert_array_equal(q.face_regions, [0, 0, 1])
    np.testing.assert_allclose(q.vertices[2], [100, 100, 0])
    np.testing.assert_allclose(q.uv_at([1], [[0, 1, 0]]), [[1, 1]])
