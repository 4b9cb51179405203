"""The run report: closed-form pieces, and a whole report.html from a real (tiny) run."""

import base64
import json
import re
import shutil
import subprocess
import sys

import numpy as np
import pytest
from helpers import write_native_capture

from strandcap.core import Cameras, GaussianSet, HeadMesh, Strands
from strandcap.report import ReportConfig, render_gaussians, uv_density_map

SECTIONS = ("summary", "metrics", "views", "orientation", "filtering", "strands", "uv", "timings", "config")


def _plane(side_mm=10.0, n=8):
    """A flat ``side_mm`` square in z=0 with UV = (x, y) / side_mm, split into 2 n^2 triangles."""
    g = np.linspace(0, 1, n + 1)
    u, v = np.meshgrid(g, g)
    uv = np.stack([u.ravel(), v.ravel()], 1)
    verts = np.concatenate([uv * side_mm, np.zeros((len(uv), 1))], 1)
    faces = []
    for j in range(n):
        for i in range(n):
            a = j * (n + 1) + i
            faces += [[a, a + 1, a + n + 2], [a, a + n + 2, a + n + 1]]
    faces = np.array(faces)
    return HeadMesh(verts, faces, uvs=uv, face_uvs=faces)


def test_uv_density_reads_roots_per_square_millimetre():
    mesh = _plane(side_mm=10.0)
    rng = np.random.default_rng(0)
    n = 20000  # 200 roots per mm^2 on a 10 x 10 mm square
    uv = rng.uniform(0, 1, (n, 2))
    pts = np.concatenate([uv * 10, np.zeros((n, 1))], 1)
    s = Strands.from_fixed(
        np.stack([pts, pts + [0, 0, 1]], 1),
        root_uv=uv,
        root_face=np.zeros(n, np.int64),  # every face has the same UV-to-skin ratio
        grounded=np.ones(n, bool),
    )
    img, info = uv_density_map(s, mesh, ReportConfig(uv_size=128, uv_blur_px=6.0), window=(0, 0, 1))
    assert img.shape == (128, 128, 3)
    assert info["roots"] == n
    # the peak of a blurred uniform field sits a little above the mean, never far
    assert 200 < info["peak_roots_per_mm2"] < 300


def test_uv_density_scales_with_the_skin_not_the_uv_layout():
    small, big = _plane(side_mm=10.0), _plane(side_mm=20.0)  # same UVs, 4x the skin
    rng = np.random.default_rng(1)
    uv = rng.uniform(0, 1, (5000, 2))
    s = Strands.from_fixed(
        np.zeros((5000, 2, 3)) + [[0, 0, 0], [0, 0, 1]],
        root_uv=uv,
        root_face=np.zeros(5000, np.int64),
        grounded=np.ones(5000, bool),
    )
    cfg = ReportConfig(uv_size=64, uv_blur_px=5.0)
    _, a = uv_density_map(s, small, cfg, window=(0, 0, 1))
    _, b = uv_density_map(s, big, cfg, window=(0, 0, 1))
    assert a["peak_roots_per_mm2"] == pytest.approx(4 * b["peak_roots_per_mm2"], rel=1e-4)


def test_render_gaussians_draws_a_gaussian_and_the_gate_hides_it():
    K = np.array([[100.0, 0, 32], [0, 100.0, 32], [0, 0, 1]])
    cams = Cameras(np.eye(4)[None], K[None], [64], [64])
    g = GaussianSet(
        means=[[0.0, 0.0, 50.0]],
        log_scales=np.log([[2.0, 2.0, 2.0]]),
        quats=[[1.0, 0, 0, 0]],
        opacity_logits=[4.0],
    )
    img = render_gaussians(g, cams, 0, background=(1, 1, 1))
    assert img[32, 32].max() < 0.7 and img[0, 0].min() > 0.99  # grey blob on white
    wall = np.full((64, 64), 10.0, np.float32)  # skin 10 mm away: the Gaussian is behind it
    hidden = render_gaussians(g, cams, 0, mesh_depth=wall, eps=3.0, background=(1, 1, 1))
    assert hidden.min() > 0.99


def _run_cli(*args, timeout=300):
    return subprocess.run(
        [sys.executable, "-m", "strandcap.cli", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def _check_page(path):
    page = path.read_text()
    for sec in SECTIONS:
        assert f'id="{sec}"' in page, sec
    assert "<script" not in page and "http://" not in page and "https://" not in page  # offline
    uris = re.findall(r'src="data:image/png;base64,([^"]+)"', page)
    assert len(uris) >= 10
    for u in uris:
        assert base64.b64decode(u)[:8] == b"\x89PNG\r\n\x1a\n"
    assert not re.search(r'src="(?!data:)', page)  # every picture is inlined
    return page


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("report")
    write_native_capture(tmp / "cap", n_views=4, size=(96, 72), hair=True)
    r = _run_cli(
        "reconstruct", tmp / "cap", "--region", "eyebrow", "--out", tmp / "run", "--iterations", "30"
    )
    assert r.returncode == 0, r.stderr
    return tmp


def test_reconstruct_writes_a_self_contained_report(tiny_run):
    page = _check_page(tiny_run / "run" / "report.html")
    assert "no ground truth" in page
    # stage II got the orientation maps (step II.0 ran, or said why not)
    steps = json.loads((tiny_run / "run" / "summary.json").read_text())["stages"]["strands"]["steps"]
    assert list(steps)[:2] == ["filter", "reorient"]
    assert "report.html" in _run_cli("report", tiny_run / "run").stdout


def test_report_of_a_capture_with_ground_truth_has_the_metric_table(tiny_run, tmp_path):
    cap, run = tmp_path / "cap", tmp_path / "run"
    shutil.copytree(tiny_run / "cap", cap)
    shutil.copytree(tiny_run / "run", run)
    shutil.copy(run / "strands.npz", cap / "gt_strands.npz")  # the prediction is its own truth
    # a rerun skips every stage, evaluates against the new ground truth and rewrites the report
    r = _run_cli("reconstruct", cap, "--region", "eyebrow", "--out", run, "--iterations", "30")
    assert r.returncode == 0, r.stderr
    metrics = json.loads((run / "metrics.json").read_text())
    assert all(s["f1"] == pytest.approx(1.0) for s in metrics["scores"])
    # where SC is lost: nothing, the prediction being its own truth
    assert [b["sc"] for b in metrics["sc_breakdown"]] == pytest.approx([s["sc"] for s in metrics["scores"]])
    assert all(sum(b["loss"].values()) == pytest.approx(0.0, abs=1e-9) for b in metrics["sc_breakdown"])
    # the support bound is recorded (its figures are tested in test_eval_support.py)
    assert set(metrics["support"]) >= {"supported_share", "gap_share", "end_share", "bound"}
    # every GT hair traced once, by itself: covered whole, almost nothing drawn twice (a sample
    # as near to another hair as to its own may be attributed to either)
    assert metrics["doubling"]["covered"] == pytest.approx(1.0)
    assert metrics["doubling"]["doubled"] < 0.02
    page = _check_page(run / "report.html")
    assert "No GT strand loses any of its length to SC" in page
    assert "Stage I support bound SC" in page
    assert "by two or more" in page
    assert "no ground truth" not in page and "ground truth" in page
    assert page.count("1.000") >= 3
    assert "where SC is lost at 0.5 mm / 30 deg" in page  # the ground truth by coverage, per view


def test_report_of_a_folder_that_is_no_run_fails_cleanly(tmp_path):
    r = _run_cli("report", tmp_path)
    assert r.returncode == 1
    assert "summary.json" in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "report.html").exists()


def test_report_of_a_run_with_a_corrupt_summary_fails_cleanly(tiny_run, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(tiny_run / "run", run)
    (run / "summary.json").write_text("{ not json")
    before = (run / "report.html").read_bytes()
    r = _run_cli("report", run)
    assert r.returncode == 1 and "Traceback" not in r.stderr
    assert "summary.json" in r.stderr and "not readable JSON" in r.stderr
    assert (run / "report.html").read_bytes() == before  # the old report is left as it was


def test_batched_strand_lines_match_one_opencv_call_per_segment():
    import cv2

    from strandcap.render.preview import _draw_segments

    rng = np.random.default_rng(1)
    pa = rng.uniform(0, 64, (500, 2))
    pb = pa + rng.normal(0, 4, (500, 2))
    cols = rng.choice([0.0, 0.5, 1.0], (500, 3))  # a few distinct colours, interleaved
    fast = np.full((64, 64, 3), 255, np.uint8)
    _draw_segments(fast, pa, pb, cols, 1)
    ref = np.full((64, 64, 3), 255, np.uint8)
    key = (np.round(cols[:, ::-1] * 255).astype(int) * [1 << 16, 1 << 8, 1]).sum(1)
    # colour by colour in the order each first appears (later colours on top), then input order
    first = {c: i for i, c in reversed(list(enumerate(key.tolist())))}
    order = sorted(range(len(key)), key=lambda k: (first[int(key[k])], k))
    for k in order:
        c = tuple(int(x) for x in np.round(cols[k, ::-1] * 255))
        p0 = tuple(int(v) for v in np.round(pa[k] * 16))
        p1 = tuple(int(v) for v in np.round(pb[k] * 16))
        cv2.line(ref, p0, p1, c, 1, cv2.LINE_AA, 4)
    assert np.array_equal(fast, ref)


def test_trace_uses_the_orientation_maps_a_capture_holds(tiny_run, tmp_path):
    cap = tmp_path / "cap"
    shutil.copytree(tiny_run / "cap", cap)
    shutil.copytree(tiny_run / "run" / "orientation", cap / "orientation")
    out = tmp_path / "strands.npz"
    gs = tiny_run / "run" / "gaussians.ply"
    r = _run_cli("trace", gs, "--mesh", cap, "--region", "eyebrow", "--out", out)
    assert r.returncode == 0, r.stderr
    assert "reorient" in json.loads(out.with_name(out.name + ".json").read_text())["timings_s"]
    sorted((cap / "orientation").glob("*.npz"))[0].write_text("x")  # a corrupt map: one sentence
    r = _run_cli("trace", gs, "--mesh", cap, "--region", "eyebrow", "--out", tmp_path / "b.npz")
    assert r.returncode != 0 and "Traceback" not in r.stderr and "orientation" in r.stderr


def test_the_sc_breakdown_table_lists_only_what_loses_something():
    from strandcap.eval import sc_breakdown
    from strandcap.report import _sc_breakdown_section

    line = np.column_stack([np.linspace(0, 10, 101), np.zeros(101), np.zeros(101)])
    gt = Strands.from_list([line])
    pred = Strands.from_list([line[:61]])  # stops at x = 6
    rows = [r.to_dict() for r in sc_breakdown(pred, gt, region="beard")]
    page = "".join(_sc_breakdown_section(rows))
    assert "tip: best strand ends, nothing within d" in page
    assert "root:" not in page and "interior" not in page
