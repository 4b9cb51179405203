"""Broken captures end `strandcap reconstruct` with exit 1, one sentence naming the file and the
problem, no traceback, and no run folder (nothing written)."""

import json
import shutil
import subprocess
import sys

import numpy as np
import pytest
from helpers import write_native_capture

from strandcap.core import HeadMesh
from strandcap.io import read_mesh, write_image, write_mesh


@pytest.fixture(scope="module")
def good(tmp_path_factory):
    d = tmp_path_factory.mktemp("good") / "cap"
    write_native_capture(d, n_views=4, size=(96, 72), hair=True)
    return d


def meta(cap):
    return json.loads((cap / "capture.json").read_text())


def put_meta(cap, m):
    (cap / "capture.json").write_text(json.dumps(m))


def edit_view(key, value, view=1):
    def f(cap):
        m = meta(cap)
        m["views"][view][key] = value
        put_meta(cap, m)

    return f


def missing_image(cap):
    (cap / "images" / "cam02.png").unlink()


def corrupt_image(cap):
    (cap / "images" / "cam01.png").write_bytes(b"\x89PNG\r\n\x1a\n not really")


def extra_view_without_image(cap):
    m = meta(cap)
    v = dict(m["views"][0], name="cam09", image="images/cam09.png")
    m["views"].append(v)
    put_meta(cap, m)


def wrong_image_size(cap):
    write_image(cap / "images" / "cam03.png", np.zeros((50, 60, 3)))


def empty_mattes(cap):
    for p in (cap / "mattes" / "eyebrow").glob("*.png"):
        write_image(p, np.zeros((72, 96)))


def wrong_matte_size(cap):
    write_image(cap / "mattes" / "eyebrow" / "cam00.png", np.ones((10, 10)))


def missing_matte(cap):
    (cap / "mattes" / "eyebrow" / "cam01.png").unlink()


def corrupt_matte(cap):
    (cap / "mattes" / "eyebrow" / "cam02.png").write_bytes(b"GIF89a")


def nan_camera(cap):
    m = meta(cap)
    m["views"][0]["K"][0][0] = float("nan")
    put_meta(cap, m)


def degenerate_camera(cap):
    m = meta(cap)
    m["views"][1]["K"][0][0] = 0.0
    put_meta(cap, m)


def non_rotation_viewmat(cap):
    m = meta(cap)
    m["views"][2]["viewmat"][0][0] = 3.0
    put_meta(cap, m)


def cameras_look_away(cap):
    m = meta(cap)
    for v in m["views"]:
        vm = np.array(v["viewmat"])
        centre = -vm[:3, :3].T @ vm[:3, 3]
        vm[:3, :3] = np.diag([-1.0, 1.0, -1.0]) @ vm[:3, :3]  # turned around its own y axis
        vm[:3, 3] = -vm[:3, :3] @ centre
        v["viewmat"] = vm.tolist()
    put_meta(cap, m)


def mesh_without_uvs(cap):
    mesh = read_mesh(cap / "head.obj")
    write_mesh(HeadMesh(mesh.vertices, mesh.faces), cap / "head.obj")


def mesh_with_nan(cap):
    text = (cap / "head.obj").read_text().splitlines()
    i = next(k for k, line in enumerate(text) if line.startswith("v "))
    text[i] = "v nan 0 0"
    (cap / "head.obj").write_text("\n".join(text) + "\n")


def mesh_missing(cap):
    (cap / "head.obj").unlink()


def unknown_unit(cap):
    m = meta(cap)
    m["unit_mm"] = "furlongs"
    put_meta(cap, m)


def no_unit(cap):
    m = meta(cap)
    del m["unit_mm"]
    put_meta(cap, m)


def bad_json(cap):
    (cap / "capture.json").write_text('{"format": "strandcap-capture", "views": [')


def no_views(cap):
    m = meta(cap)
    m["views"] = []
    put_meta(cap, m)


def duplicate_names(cap):
    m = meta(cap)
    m["views"][1]["name"] = m["views"][0]["name"]
    put_meta(cap, m)


def zero_gravity(cap):
    m = meta(cap)
    m["gravity"] = [0, 0, 0]
    put_meta(cap, m)


CASES = {
    "missing image": (missing_image, "cam02.png"),
    "corrupt image": (corrupt_image, "cam01.png"),
    "more views than images": (extra_view_without_image, "cam09.png"),
    "image of the wrong size": (wrong_image_size, "cam03"),
    "empty mattes": (empty_mattes, "empty"),
    "matte of the wrong size": (wrong_matte_size, "cam00"),
    "missing matte": (missing_matte, "cam01"),
    "corrupt matte": (corrupt_matte, "cam02.png"),
    "NaN in a camera": (nan_camera, "capture.json"),
    "zero focal length": (degenerate_camera, "capture.json"),
    "viewmat not a rotation": (non_rotation_viewmat, "capture.json"),
    "cameras do not see the mesh": (cameras_look_away, "mesh"),
    "mesh without UVs": (mesh_without_uvs, "head.obj"),
    "mesh with NaN vertices": (mesh_with_nan, "head.obj"),
    "mesh missing": (mesh_missing, "head.obj"),
    "unknown unit": (unknown_unit, "furlongs"),
    "no unit": (no_unit, "unit"),
    "capture.json not JSON": (bad_json, "capture.json"),
    "no views": (no_views, "capture.json"),
    "duplicate view names": (duplicate_names, "unique"),
    "zero gravity": (zero_gravity, "gravity"),
}


def run_reconstruct(cap, out, *extra, preexec_fn=None):
    cmd = [
        sys.executable,
        "-m",
        "strandcap.cli",
        "reconstruct",
        str(cap),
        "--out",
        str(out),
        "--iterations",
        "5",
    ]
    return subprocess.run([*cmd, *extra], capture_output=True, text=True, timeout=300, preexec_fn=preexec_fn)


def assert_clean_failure(r, word, out):
    assert r.returncode == 1, r.stderr
    assert "Traceback" not in r.stderr and "unexpected" not in r.stderr, r.stderr
    errors = [line for line in r.stderr.splitlines() if line.startswith("error:")]
    assert errors, r.stderr
    assert word.lower() in r.stderr.lower(), r.stderr
    assert not out.exists(), "a run folder was created for a broken capture"


@pytest.mark.parametrize("case", sorted(CASES))
def test_broken_capture_is_one_clear_sentence_and_writes_nothing(case, good, tmp_path):
    breaker, word = CASES[case]
    cap = tmp_path / "cap"
    shutil.copytree(good, cap)
    breaker(cap)
    out = tmp_path / "run"
    assert_clean_failure(run_reconstruct(cap, out), word, out)


def test_region_without_mattes(good, tmp_path):
    out = tmp_path / "run"
    assert_clean_failure(run_reconstruct(good, out, "--region", "beard"), "beard", out)


def test_unwritable_output_folder(good, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    out = blocker / "run"
    r = run_reconstruct(good, out)
    assert r.returncode == 1 and "Traceback" not in r.stderr, r.stderr
    assert str(blocker) in r.stderr


def test_full_disk_mid_run_fails_cleanly_without_partial_files(good, tmp_path):
    import resource
    import signal

    def small_files():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # writes then fail with EFBIG, like a full disk
        resource.setrlimit(resource.RLIMIT_FSIZE, (20_000, 20_000))

    out = tmp_path / "run"
    r = run_reconstruct(good, out, preexec_fn=small_files)
    assert r.returncode == 1, r.stderr
    assert "Traceback" not in r.stderr and "error:" in r.stderr, r.stderr
    assert not list(out.rglob(".*.tmp*")), "a temp file was left behind"
    for p in out.rglob("*.npz"):
        np.load(p)  # whatever was written is whole


def test_a_bad_unit_option_is_named_as_the_option_not_the_capture(good, tmp_path):
    out = tmp_path / "run"
    r = run_reconstruct(good, out, "--unit-mm", "furlong")
    assert_clean_failure(r, "--unit-mm: unknown unit 'furlong'", out)
    assert "capture.json" not in r.stderr, r.stderr
