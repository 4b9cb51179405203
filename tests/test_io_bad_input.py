"""Bad input to every reader: one clear FormatError sentence naming the file; no partial output."""

import struct

import numpy as np
import pytest
from helpers import random_strands, uv_sphere

from strandcap.core import FormatError, GaussianSet, Strands
from strandcap.io import read_gaussians, read_mesh, read_strands, write_gaussians, write_mesh, write_strands

STRAND_EXTS = [".npz", ".usdc", ".usda", ".hair", ".data", ".ply", ".obj"]


def one_sentence(exc: Exception, path) -> str:
    msg = str(exc)
    assert str(path) in msg, msg
    assert "\n" not in msg and "Traceback" not in msg, msg
    return msg


@pytest.mark.parametrize("ext", STRAND_EXTS)
def test_missing_file(tmp_path, ext):
    with pytest.raises(FormatError, match="not found") as e:
        read_strands(tmp_path / f"nope{ext}")
    one_sentence(e.value, tmp_path / f"nope{ext}")


@pytest.mark.parametrize("ext", STRAND_EXTS)
def test_truncated_file(tmp_path, ext):
    p = tmp_path / f"s{ext}"
    write_strands(random_strands(40), p)
    data = p.read_bytes()
    p.write_bytes(data[: len(data) // 2])
    with pytest.raises(FormatError) as e:
        read_strands(p)
    one_sentence(e.value, p)


@pytest.mark.parametrize("ext", STRAND_EXTS)
def test_garbage_file(tmp_path, ext):
    p = tmp_path / f"g{ext}"
    p.write_bytes(b"\x00\xffnot a strand file at all" * 10)
    with pytest.raises(FormatError) as e:
        read_strands(p)
    one_sentence(e.value, p)


def test_unknown_extension(tmp_path):
    p = tmp_path / "x.abc"
    p.write_bytes(b"x")
    with pytest.raises(FormatError, match="known:"):
        read_strands(p)
    with pytest.raises(FormatError, match="known:"):
        write_strands(random_strands(2), tmp_path / "y.xyz")


def test_hair_wrong_magic_reserved_bits_and_counts(tmp_path):
    def hdr(magic=b"HAIR", ns=1, npts=3, flags=3, dseg=2):
        return struct.pack("<4sIIIIff3f88s", magic, ns, npts, flags, dseg, 1, 0, 1, 1, 1, b"")

    cases = {
        "magic": (hdr(magic=b"HAIX") + b"\0" * 100, "wrong magic"),
        "reserved": (hdr(flags=3 | 64) + b"\0" * 100, "reserved"),
        "no points": (hdr(flags=1) + b"\0" * 100, "no points"),
        "counts": (hdr(ns=1, npts=3) + struct.pack("<H", 5) + b"\0" * 36, "add up to 6"),
        "short": (b"HAIR\0\0", "header needs 128"),
        "nan": (hdr(flags=2, ns=1, npts=3) + np.array([0, 0, np.nan] * 3, "<f4").tobytes(), "non-finite"),
    }
    for name, (data, msg) in cases.items():
        p = tmp_path / f"{name.replace(' ', '_')}.hair"
        p.write_bytes(data)
        with pytest.raises(FormatError, match=msg) as e:
            read_strands(p)
        one_sentence(e.value, p)


def test_usc_data_wrong_counts(tmp_path):
    p = tmp_path / "u.data"
    p.write_bytes(struct.pack("<ii3f", 2, 1, 0, 0, 0))  # promises 2 strands, holds 1
    with pytest.raises(FormatError, match="truncated"):
        read_strands(p)
    p.write_bytes(struct.pack("<ii", 1, 0))
    with pytest.raises(FormatError, match="0 vertices"):
        read_strands(p)
    p.write_bytes(struct.pack("<ii3fi", 1, 1, 0, 0, 0, 7))
    with pytest.raises(FormatError, match="trailing"):
        read_strands(p)
    p.write_bytes(struct.pack("<i", -3))
    with pytest.raises(FormatError, match="negative"):
        read_strands(p)


def test_npz_wrong_content(tmp_path):
    p = tmp_path / "x.npz"
    np.savez(p, a=np.zeros(3))
    with pytest.raises(FormatError, match="not a strandcap strands file"):
        read_strands(p)
    np.savez(p, format=np.array("strandcap.strands/1"), points=np.zeros((3, 3)))
    with pytest.raises(FormatError, match="lacks the array"):
        read_strands(p)
    np.savez(p, format=np.array("strandcap.strands/1"), points=np.zeros((3, 3)), offsets=[0, 2])
    with pytest.raises(FormatError, match="ends at 2"):
        read_strands(p)
    s = random_strands(3)
    bad = {k: getattr(s, k) for k in s.__slots__}
    bad["points"] = bad["points"].copy()
    bad["points"][0, 0] = np.nan
    np.savez(p, format=np.array("strandcap.strands/1"), **bad)
    with pytest.raises(FormatError, match="non-finite") as e:
        read_strands(p)
    one_sentence(e.value, p)


def test_obj_and_ply_wrong_counts(tmp_path):
    p = tmp_path / "l.obj"
    p.write_text("v 0 0 0\nv 1 0 0\nl 1 2 3\n")
    with pytest.raises(FormatError, match="does not exist"):
        read_strands(p)
    p.write_text("v 0 0 0\nv 1 0 0\n")
    with pytest.raises(FormatError, match="no 'l'"):
        read_strands(p)
    p.write_text("v 0 0 nan\nv 1 0 0\nl 1 2\n")
    with pytest.raises(FormatError, match="non-finite"):
        read_strands(p)
    from plyfile import PlyData, PlyElement

    v = np.zeros(3, dtype=[("x", "f4"), ("y", "f4"), ("z", "f4")])
    q = tmp_path / "p.ply"
    PlyData([PlyElement.describe(v, "vertex")]).write(str(q))
    with pytest.raises(FormatError, match="no edge element"):
        read_strands(q)
    e = np.array([(0, 5)], dtype=[("vertex1", "i4"), ("vertex2", "i4")])
    PlyData([PlyElement.describe(v, "vertex"), PlyElement.describe(e, "edge")]).write(str(q))
    with pytest.raises(FormatError, match="does not exist"):
        read_strands(q)
    e = np.array([(0, 1), (0, 2), (1, 2), (0, 1)], dtype=[("vertex1", "i4"), ("vertex2", "i4")])
    PlyData([PlyElement.describe(v, "vertex"), PlyElement.describe(e, "edge")]).write(str(q))
    with pytest.raises(FormatError, match="branch"):
        read_strands(q)


def test_usd_without_curves_and_bad_counts(tmp_path):
    from pxr import Usd, UsdGeom, Vt

    p = tmp_path / "n.usda"
    st = Usd.Stage.CreateNew(str(p))
    UsdGeom.Xform.Define(st, "/x")
    st.GetRootLayer().Save()
    with pytest.raises(FormatError, match="no BasisCurves"):
        read_strands(p)
    p2 = tmp_path / "c.usda"
    st = Usd.Stage.CreateNew(str(p2))
    c = UsdGeom.BasisCurves.Define(st, "/c")
    c.CreateCurveVertexCountsAttr(Vt.IntArray([5]))
    c.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(np.zeros((3, 3), np.float32)))
    st.GetRootLayer().Save()
    with pytest.raises(FormatError, match="add up to 5"):
        read_strands(p2)


def test_gaussian_ply_bad_input(tmp_path):
    from plyfile import PlyData, PlyElement

    p = tmp_path / "g.ply"
    v = np.zeros(3, dtype=[("x", "f4"), ("y", "f4"), ("z", "f4")])
    PlyData([PlyElement.describe(v, "vertex")]).write(str(p))
    with pytest.raises(FormatError, match="not a 3DGS"):
        read_gaussians(p)
    g = GaussianSet(np.zeros((4, 3)), np.zeros((4, 3)), np.ones((4, 4)), np.zeros(4))
    write_gaussians(g, p)
    data = p.read_bytes()
    p.write_bytes(data[:-20])
    with pytest.raises(FormatError) as e:
        read_gaussians(p)
    one_sentence(e.value, p)
    g.means[0, 0] = np.nan
    write_gaussians(g, p)
    with pytest.raises(FormatError, match="non-finite"):
        read_gaussians(p)


def test_mesh_bad_input(tmp_path):
    p = tmp_path / "m.obj"
    p.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n")
    with pytest.raises(FormatError, match="does not exist"):
        read_mesh(p)
    p.write_text("v 0 0 0\n")
    with pytest.raises(FormatError, match="no faces"):
        read_mesh(p)
    p.write_text("v 0 0 x\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    with pytest.raises(FormatError, match="malformed"):
        read_mesh(p)
    p.write_text("v 0 0 nan\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    with pytest.raises(FormatError, match="non-finite"):
        read_mesh(p)


def test_failed_writes_leave_no_partial_output(tmp_path):
    long = Strands.from_list([np.zeros((70000, 3))])
    with pytest.raises(FormatError, match="65535"):
        write_strands(long, tmp_path / "long.hair")
    with pytest.raises(FormatError, match="folder does not exist"):
        write_strands(random_strands(3), tmp_path / "missing" / "x.usdc")
    assert list(tmp_path.iterdir()) == []
    # a writer that fails half-way (e.g. disk full) removes its temp file and keeps the old file
    target = tmp_path / "keep.npz"
    write_strands(random_strands(3), target)
    before = target.read_bytes()

    class Boom(Exception):
        pass

    import strandcap.io.strands_npz as mod

    orig = mod.np.savez

    def exploding(*a, **k):
        raise Boom("simulated")

    mod.np.savez = exploding
    try:
        with pytest.raises(Boom):
            write_strands(random_strands(5), target)
    finally:
        mod.np.savez = orig
    assert target.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep.npz"]


def test_write_to_full_disk_is_reported_and_cleaned(tmp_path, monkeypatch):
    import errno
    import os as _os

    import strandcap.io.atomic as atomic

    def full(src, dst):
        raise OSError(errno.ENOSPC, _os.strerror(errno.ENOSPC))

    monkeypatch.setattr(atomic.os, "replace", full)
    with pytest.raises(FormatError, match="No space left") as e:
        write_mesh(uv_sphere(n_lat=4, n_lon=4), tmp_path / "m.obj")
    one_sentence(e.value, tmp_path / "m.obj")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("ext", [".ply", ".npz"])
def test_broken_gaussians_are_counted_or_left_out_on_request(tmp_path, ext, caplog):
    p = tmp_path / f"g{ext}"
    n = 6
    means = np.arange(3 * n, dtype=np.float32).reshape(n, 3)
    g = GaussianSet(means, np.zeros((n, 3)), [[1, 0, 0, 0]] * n, np.zeros(n), labels=np.arange(n))
    g.means[1, 2] = np.nan  # a diverged training's rows, past the container's own check
    g.log_scales[2, 0] = np.inf
    g.quats[4] = 0.0
    write_gaussians(g, p)
    with pytest.raises(FormatError, match="3 of 6 Gaussians hold non-finite values") as e:
        read_gaussians(p)
    one_sentence(e.value, p)
    assert "--drop-invalid" in str(e.value)
    with caplog.at_level("WARNING"):
        kept = read_gaussians(p, drop_invalid=True)
    assert len(kept) == 3 and "3 of 6 Gaussians" in caplog.text
    np.testing.assert_array_equal(kept.labels, [0, 3, 5])
    np.testing.assert_allclose(kept.means, means[[0, 3, 5]])
    g.opacity_logits[:] = -np.inf  # nothing left to read
    write_gaussians(g, p)
    with pytest.raises(FormatError, match="6 of 6"):
        read_gaussians(p, drop_invalid=True)
