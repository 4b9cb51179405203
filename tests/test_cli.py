"""The strandcap command: subcommands, help, and clean failures on bad input."""

import subprocess
import sys

import numpy as np
import pytest
from helpers import random_strands, uv_sphere, write_native_capture

from strandcap.io import read_strands, write_mesh, write_strands


def run(*args):
    return subprocess.run(
        [sys.executable, "-m", "strandcap.cli", *map(str, args)], capture_output=True, text=True, timeout=120
    )


@pytest.mark.parametrize("cmd", ["convert", "info", "formats", "validate", "version"])
def test_every_subcommand_has_help(cmd):
    r = run(cmd, "--help")
    assert r.returncode == 0 and "Usage" in r.stdout


def test_convert_between_formats_with_units_and_mesh(tmp_path):
    s = random_strands(12)
    write_strands(s, tmp_path / "a.npz")
    write_mesh(uv_sphere(n_lat=6, n_lon=8), tmp_path / "head.obj")
    r = run("convert", tmp_path / "a.npz", tmp_path / "b.usdc", "--mesh", tmp_path / "head.obj")
    assert r.returncode == 0, r.stderr
    assert read_strands(tmp_path / "b.usdc").allclose(s, atol=1e-5)
    r = run("convert", tmp_path / "b.usdc", tmp_path / "c.data", "--out-unit", "m")
    assert r.returncode == 0, r.stderr
    np.testing.assert_allclose(read_strands(tmp_path / "c.data").points, s.points, atol=1e-3)
    r = run("convert", tmp_path / "c.data", tmp_path / "d.hair")
    assert r.returncode == 0 and read_strands(tmp_path / "d.hair").n_strands == 12
    r = run("convert", tmp_path / "d.hair", tmp_path / "e.hair")
    r = run("convert", tmp_path / "d.hair", tmp_path / "e.hair")
    assert r.returncode == 1 and "already exists" in r.stderr
    r = run("info", tmp_path / "b.usdc")
    assert r.returncode == 0 and "12 strands" in r.stdout


def test_bad_input_is_one_sentence_without_traceback_and_no_output(tmp_path):
    (tmp_path / "bad.hair").write_bytes(b"HAIX" + b"\0" * 200)
    r = run("convert", tmp_path / "bad.hair", tmp_path / "out.usdc")
    assert r.returncode == 1
    assert "Traceback" not in r.stderr and "wrong magic" in r.stderr and "bad.hair" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "out.usdc").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.hair"]
    r = run("convert", tmp_path / "missing.npz", tmp_path / "o.ply")
    assert r.returncode == 1 and "not found" in r.stderr


def test_validate_reports_ok_and_problems(tmp_path):
    write_native_capture(tmp_path / "cap")
    r = run("validate", tmp_path / "cap")
    assert r.returncode == 0 and "OK" in r.stdout, r.stderr
    (tmp_path / "cap" / "images" / "cam00.png").unlink()
    (tmp_path / "cap" / "images" / "cam01.png").write_bytes(b"nope")
    r = run("validate", tmp_path / "cap")
    assert r.returncode == 1 and "Traceback" not in r.stderr
    assert "cam00.png: image file not found" in r.stderr and "cam01.png" in r.stderr
    assert "2 problems found" in r.stderr
    r = run("info", tmp_path / "cap")
    assert r.returncode == 1 and len(r.stderr.strip().splitlines()) == 1
