"""The strandcap command: subcommands, help, and clean failures on bad input."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers import random_strands, uv_sphere, write_native_capture

from strandcap.io import read_strands, write_mesh, write_strands


def run(*args, env=None):
    return subprocess.run(
        [sys.executable, "-m", "strandcap.cli", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=120,
        env=None if env is None else {**os.environ, **env},
    )


@pytest.mark.parametrize(
    "cmd",
    [
        "convert",
        "info",
        "formats",
        "validate",
        "version",
        "synth",
        "eval",
        "trace",
        "orient",
        "gaussians",
        "reconstruct",
        "demo",
    ],
)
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
    # per region (random regions) and the roots with a UV
    from strandcap.core.conventions import HAIR_REGIONS

    for code in np.unique(s.region):
        n = int((s.region == code).sum())
        assert f"  {HAIR_REGIONS[code]}: {n} strands" in r.stdout, r.stdout
    assert f"roots: {int(s.grounded.sum())} on the skin, {int(s.grounded.sum())} with a UV" in r.stdout


def test_merge_joins_grooms_and_gaussian_sets_and_refuses_in_one_sentence(tmp_path):
    from strandcap.core import GaussianSet, Strands
    from strandcap.io import read_gaussians, write_gaussians

    a, b = random_strands(12, seed=1), random_strands(7, seed=2, attributes=False)
    write_strands(a, tmp_path / "a.usdc")
    write_strands(b, tmp_path / "b.npz")
    r = run("merge", tmp_path / "a.usdc", tmp_path / "b.npz", "--out", tmp_path / "ab.npz")
    assert r.returncode == 0, r.stderr
    ab = read_strands(tmp_path / "ab.npz")
    assert ab.n_strands == 19
    np.testing.assert_allclose(ab.points, np.concatenate([a.points, b.points]), atol=1e-5)
    np.testing.assert_array_equal(ab.region[:12], a.region)
    np.testing.assert_array_equal(ab.root_face[:12], a.root_face)
    # b has no widths: its strands take the USD writer's default instead of a's being dropped
    np.testing.assert_allclose(ab.widths[: a.n_points], a.widths, atol=1e-6)
    assert np.all(ab.widths[a.n_points :] == np.float32(0.08))
    assert Strands.concatenate([a, b]).widths is None
    # Gaussians: two sets in one, in order
    g = GaussianSet(
        np.arange(12, dtype=np.float32).reshape(4, 3), np.zeros((4, 3)), [[1, 0, 0, 0]] * 4, np.zeros(4)
    )
    write_gaussians(g, tmp_path / "g.ply")
    write_gaussians(g.subset(np.arange(2)), tmp_path / "h.npz")
    r = run("merge", tmp_path / "g.ply", tmp_path / "h.npz", "--out", tmp_path / "gh.ply")
    assert r.returncode == 0, r.stderr
    np.testing.assert_allclose(
        read_gaussians(tmp_path / "gh.ply").means, np.concatenate([g.means, g.means[:2]])
    )
    # a mesh OBJ is told from a strand OBJ by its face records, wherever they start
    write_mesh(uv_sphere(n_lat=6, n_lon=8), tmp_path / "head.obj")
    write_strands(a, tmp_path / "a.obj")
    from strandcap.cli import _obj_has_faces

    assert _obj_has_faces(tmp_path / "head.obj", chunk=7)
    assert not _obj_has_faces(tmp_path / "a.obj", chunk=7)
    out = tmp_path / "x.usdc"
    for args, words in [
        ((tmp_path / "a.usdc",), "two or more"),
        ((tmp_path / "a.usdc", tmp_path / "g.ply"), "merge joins files of one kind"),
        ((tmp_path / "a.usdc", tmp_path / "missing.npz"), "missing.npz: file not found"),
        ((tmp_path / "a.usdc", tmp_path / "head.obj"), "head.obj: holds a mesh"),
        (
            (tmp_path / "a.usdc", tmp_path / "b.npz", "--out", tmp_path / "a.usdc", "--overwrite"),
            "is also an input",
        ),
        ((tmp_path / "a.usdc", tmp_path / "b.npz", "--out", tmp_path / "ab.npz"), "already exists"),
    ]:
        r = run("merge", *args, *(() if "--out" in args else ("--out", out)))
        assert r.returncode == 1 and words in r.stderr and "Traceback" not in r.stderr, r.stderr
        assert len(r.stderr.strip().splitlines()) == 1, r.stderr
        assert not out.exists()


def test_convert_drops_broken_gaussians_on_request_and_a_closed_pipe_is_quiet(tmp_path):
    from strandcap.core import GaussianSet
    from strandcap.io import read_gaussians, write_gaussians

    g = GaussianSet(np.zeros((5, 3)), np.zeros((5, 3)), [[1, 0, 0, 0]] * 5, np.zeros(5))
    g.means[3, 1] = np.inf
    write_gaussians(g, tmp_path / "g.ply")
    r = run("convert", tmp_path / "g.ply", tmp_path / "h.npz")
    assert r.returncode == 1 and "1 of 5 Gaussians" in r.stderr and "--drop-invalid" in r.stderr, r.stderr
    assert not (tmp_path / "h.npz").exists()
    r = run("convert", tmp_path / "g.ply", tmp_path / "h.npz", "--drop-invalid")
    assert r.returncode == 0 and "left out" in r.stderr, r.stderr
    assert len(read_gaussians(tmp_path / "h.npz")) == 4
    # `strandcap info F | head`: the reader of stdout has gone before anything is written
    read_end, write_end = os.pipe()
    os.close(read_end)
    try:
        p = subprocess.run(
            [sys.executable, "-m", "strandcap.cli", "info", str(tmp_path / "h.npz")],
            stdout=write_end,
            stderr=subprocess.PIPE,
            text=True,
            timeout=120,
        )
    finally:
        os.close(write_end)
    assert p.returncode == 141 and p.stderr == "", p.stderr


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


def test_demo_rejects_bad_options_in_one_sentence_before_writing(tmp_path):
    for args, words in (
        (("--spp", "0"), "--spp 0"),
        (("--region", "scalp"), "unknown demo region"),
        (("--res", "4"), "--res 4"),
        (("--patch", "1 2 3"), "--patch must be 'X Y Z R'"),
    ):
        r = run("demo", "--out", tmp_path / "d", *args)
        assert r.returncode == 1 and words in r.stderr and "Traceback" not in r.stderr
        assert len(r.stderr.strip().splitlines()) == 1
        assert not (tmp_path / "d").exists()


def test_synth_rejects_a_bad_patch_in_one_sentence_before_writing(tmp_path):
    for text in ("0 -95 28", "0 -95 28 -1", "a b c d"):
        r = run("synth", "--out", tmp_path / "c", "--region", "beard", "--patch", text)
        assert r.returncode == 1 and "--patch must be 'X Y Z R'" in r.stderr, r.stderr
        assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1
        assert not (tmp_path / "c").exists()


def test_patches_are_named_or_given_by_centre_and_radius():
    from strandcap.cli import _parse_patch
    from strandcap.synth.capture import BROW_PATCH, CHIN_PATCH, GLABELLA_PATCH, LID_PATCH

    assert _parse_patch("brow") == BROW_PATCH and _parse_patch(" Chin ") == CHIN_PATCH
    assert _parse_patch("glabella") == GLABELLA_PATCH and _parse_patch("lid") == LID_PATCH
    assert _parse_patch("none") is None
    assert _parse_patch("1, 2, 3 4") == (1.0, 2.0, 3.0, 4.0)


def test_demo_refuses_a_folder_made_with_other_options(tmp_path):
    folder = tmp_path / "d"
    folder.mkdir()
    made = {"region": "eyebrow", "views": 16, "res": 512, "seed": 0, "spp": 32, "patch": None}
    (folder / "demo_capture.json").write_text(json.dumps(made))
    r = run("demo", "--out", folder)
    assert r.returncode == 1 and "made with other options" in r.stderr and "Traceback" not in r.stderr
    assert sorted(p.name for p in folder.iterdir()) == ["demo_capture.json"]
    older = tmp_path / "older"  # a capture from before the record existed
    (older / "capture").mkdir(parents=True)
    (older / "capture" / "gt_strands.npz").write_bytes(b"")
    r = run("demo", "--out", older)
    assert r.returncode == 1 and "older strandcap" in r.stderr and "Traceback" not in r.stderr
    assert not (older / "run").exists() and not (older / "demo_capture.json").exists()
    broken = tmp_path / "broken"  # a record cut short (a full disk, an editor)
    broken.mkdir()
    (broken / "demo_capture.json").write_text('{"region": "eyeb')
    r = run("demo", "--out", broken)
    assert r.returncode == 1 and "demo_capture.json: is not a readable demo record" in r.stderr
    assert "Traceback" not in r.stderr and "unexpected" not in r.stderr
    assert sorted(p.name for p in broken.iterdir()) == ["demo_capture.json"]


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


def refused_in_one_sentence(args, option: str, cases, out: Path) -> None:
    """Each ``(value, words)`` of ``cases`` given to ``trace`` as ``option value`` (writing to
    ``out``) fails with exit 1 and one sentence holding ``words``, and writes nothing."""
    for value, words in cases:
        r = run(*args, out, option, value)
        assert r.returncode == 1 and words in r.stderr and "Traceback" not in r.stderr, r.stderr
        assert len(r.stderr.strip().splitlines()) == 1, r.stderr
        assert not out.exists() and not Path(f"{out}.json").exists()


@pytest.fixture(scope="module")
def eyebrow_gaussians(tmp_path_factory):
    """A small synthetic eyebrow as stage-I-like Gaussians, with its head mesh and ground truth."""
    from strandcap.io import write_gaussians
    from strandcap.synth.gaussians import gaussians_from_strands
    from strandcap.synth.grooms import make_groom
    from strandcap.synth.head import load_head

    d = tmp_path_factory.mktemp("trace")
    head = load_head()
    gt = make_groom("eyebrow", head, seed=1, count=150)
    write_gaussians(gaussians_from_strands(gt, head, seed=1), d / "gaussians.ply")
    write_mesh(head, d / "head.obj")
    write_strands(gt, d / "gt.npz")
    return d


def traced(d, region: str, name: str):
    """``strandcap trace`` of the fixture's Gaussians into ``d / name``: (strands, run record)."""
    import json

    out = d / name
    r = run("trace", d / "gaussians.ply", "--mesh", d / "head.obj", "--region", region, "--out", out)
    assert r.returncode == 0, r.stderr
    return read_strands(out), json.loads((d / f"{name}.json").read_text())


def test_trace_writes_grounded_strands_with_a_record_of_the_run(eyebrow_gaussians):
    import json

    d = eyebrow_gaussians
    out = d / "strands.usdc"
    s, rec = traced(d, "eyebrow", out.name)
    assert s.n_strands > 50 and s.grounded.mean() > 0.9
    assert set(s.region_names) == {"eyebrow"}
    # without orientation maps step II.0 is reported as skipped, so every run has the same steps
    from strandcap.stages.tracing import TRACE_STEPS

    assert set(rec["timings_s"]) == {*TRACE_STEPS, "ground", "smooth"}
    assert rec["trace_preset"]["radius_mm"] == 0.2  # the eyebrow preset
    r = run(
        "eval", out, d / "gt.npz", "--region", "eyebrow", "--explain", "--doubling",
        "--json", d / "eval.json",
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert "tip: best strand" in r.stdout and "by two or more" in r.stdout
    rec = json.loads((d / "eval.json").read_text())
    dbl = rec["doubling"]
    assert 0.5 < dbl["covered"] <= 1.0 and 0.0 <= dbl["doubled"] < dbl["covered"]
    for score, part in zip(rec["scores"], rec["sc_breakdown"], strict=True):
        assert part["sc"] == pytest.approx(score["sc"])  # the breakdown accounts for all of SC
        assert sum(part["loss"].values()) == pytest.approx(part["n_gt"] * (1 - part["sc"]))
    # the support bound: the GT cut to where the Gaussians are scores at least what stage II did
    r = run(
        "eval", out, d / "gt.npz", "--region", "eyebrow", "--json", d / "eval.json",
        "--gaussians", d / "gaussians.ply", "--mesh", d / "head.obj",
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert "support bound SC" in r.stdout
    rec = json.loads((d / "eval.json").read_text())
    sup = rec["support"]
    assert 0.85 < sup["supported_share"] < 1.0 and sup["gap_share"] > 0.0
    for bound, score in zip(sup["bound"]["scores"], rec["scores"], strict=True):
        assert bound["sc"] >= score["sc"] - 0.01
    bad = ("--gaussians", d / "gaussians.ply", "--support-mm", "0", "--json", d / "x.json")
    r = run("eval", out, d / "gt.npz", *bad)
    assert r.returncode == 1 and "--support-mm must be positive" in r.stderr and not (d / "x.json").exists()
    # the same run again refuses to overwrite; bad inputs are one sentence, no output
    r = run("trace", d / "gaussians.ply", "--mesh", d / "head.obj", "--out", out)
    assert r.returncode == 1 and "already exists" in r.stderr
    for args, words in [
        (("--region", "scalp"), "unknown region"),
        (("--gravity", "0,0"), "--gravity"),
        (("--unit", "furlong"), "unknown unit 'furlong'"),
        (("--unit", "-3"), "positive number of millimetres"),
    ]:
        r = run("trace", d / "gaussians.ply", "--mesh", d / "head.obj", "--out", d / "x.usdc", *args)
        assert r.returncode == 1 and words in r.stderr and "Traceback" not in r.stderr, r.stderr
    (d / "broken.ply").write_bytes(b"ply\nformat ascii 1.0\nelement vertex 3\n")
    r = run("trace", d / "broken.ply", "--mesh", d / "head.obj", "--out", d / "x.usdc")
    assert r.returncode == 1 and "broken.ply" in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert not (d / "x.usdc").exists() and not (d / "x.usdc.json").exists()


def test_trace_that_finds_no_strands_says_where_the_gaussians_lie(eyebrow_gaussians):
    from strandcap.core import GaussianSet
    from strandcap.io import read_gaussians, write_gaussians

    d = eyebrow_gaussians
    g = read_gaussians(d / "gaussians.ply")
    # the right needles in another frame: 500 mm beside the head, which the brow grounding drops
    moved = GaussianSet(g.means + np.float32([500, 0, 0]), g.log_scales, g.quats, g.opacity_logits, g.sh)
    write_gaussians(moved, d / "moved.ply")
    out = d / "moved.usdc"
    r = run("trace", d / "moved.ply", "--mesh", d / "head.obj", "--region", "eyebrow", "--out", out)
    assert r.returncode == 1 and "Traceback" not in r.stderr, r.stderr
    line = r.stderr.strip().splitlines()[-1]
    assert "moved.ply: no strands could be traced" in line and "mm from the mesh" in line, line
    dist = float(line.split("lie a median ")[1].split(" mm")[0])
    assert 300 < dist < 600, line  # the head is ~160 mm wide
    assert not out.exists() and not (d / "moved.usdc.json").exists()


def test_trace_whose_gaussians_all_fail_the_filter_names_the_tests(eyebrow_gaussians):
    from strandcap.core import GaussianSet
    from strandcap.io import read_gaussians, write_gaussians

    d = eyebrow_gaussians
    g = read_gaussians(d / "gaussians.ply")
    # scales in the wrong exponent: every needle ~1e13 mm long (and must not be split)
    huge = GaussianSet(g.means, g.log_scales + np.float32(30), g.quats, g.opacity_logits, g.sh)
    write_gaussians(huge, d / "huge.ply")
    out = d / "huge.usdc"
    r = run("trace", d / "huge.ply", "--mesh", d / "head.obj", "--region", "eyebrow", "--out", out)
    assert r.returncode == 1 and "Traceback" not in r.stderr, r.stderr
    line = r.stderr.strip().splitlines()[-1]
    assert "huge.ply: no strands could be traced; none of its" in line, line
    assert f"{len(g)} longer than 10 mm" in line, line
    assert not out.exists() and not (d / "huge.usdc.json").exists()


def test_trace_too_large_for_the_memory_left_is_refused_before_it_starts(eyebrow_gaussians):
    d = eyebrow_gaussians
    out = d / "capped.npz"
    args = ("trace", d / "gaussians.ply", "--mesh", d / "head.obj", "--region", "eyebrow", "--out", out)
    r = run(*args, env={"STRANDCAP_MEMORY_LIMIT_GB": "0.01"})
    assert r.returncode == 1 and "Traceback" not in r.stderr, r.stderr
    line = r.stderr.strip().splitlines()[-1]
    assert "gaussians.ply: stages II+III on" in line and "would need about" in line, line
    assert "leaves 0.01 GB" in line and "STRANDCAP_MEMORY_CHECK=off" in line, line
    assert not out.exists() and not (d / "capped.npz.json").exists()
    r = run(*args, env={"STRANDCAP_MEMORY_LIMIT_GB": "0.01", "STRANDCAP_MEMORY_CHECK": "off"})
    assert r.returncode == 0 and out.exists(), r.stderr


def test_trace_crops_the_gaussians_to_a_ball_or_the_regions_faces(eyebrow_gaussians):
    import json

    from strandcap.io import read_gaussians

    d = eyebrow_gaussians
    g = read_gaussians(d / "gaussians.ply")
    centre = g.means[np.argmax(g.means[:, 0])]  # the outer end of the brow
    ball = " ".join(f"{v:.3f}" for v in centre) + " 15"
    out = d / "crop.npz"
    args = ("trace", d / "gaussians.ply", "--mesh", d / "head.obj", "--region", "eyebrow", "--out", out)
    r = run(*args, "--crop", ball)
    assert r.returncode == 0, r.stderr
    rec = json.loads((d / "crop.npz.json").read_text())
    inside = int((np.linalg.norm(g.means - centre, axis=1) <= 15).sum())
    assert rec["gaussians"] == inside < rec["gaussians_read"] == len(g) and rec["crop"] == ball
    assert rec["drop_invalid"] is False
    s = read_strands(out)
    assert 0 < s.n_strands and np.all(np.linalg.norm(s.roots - centre, axis=1) < 25)
    r = run(*args[:-1], d / "near.npz", "--crop", "labels 3")
    assert r.returncode == 0, r.stderr
    assert json.loads((d / "near.npz.json").read_text())["gaussians"] > 0.8 * len(g)
    bad = [
        ("1 2 3", "--crop must be 'X Y Z R'"),
        ("labels -1", "--crop 'labels D' needs one distance"),
        ("900 0 0 5", "no Gaussian lies within 5 mm of (900, 0, 0)"),
    ]
    refused_in_one_sentence(args[:-1], "--crop", bad, d / "bad.npz")


def test_info_on_gaussians_says_what_stage_ii_makes_of_them(eyebrow_gaussians):
    from strandcap.io import read_gaussians
    from strandcap.stages.tracing import FilterConfig
    from strandcap.stages.tracing.filtering import filter_mask, split_counts

    d = eyebrow_gaussians
    g = read_gaussians(d / "gaussians.ply")
    r = run("info", d / "gaussians.ply")
    assert r.returncode == 0, r.stderr
    keep = filter_mask(g, FilterConfig())
    points = int(split_counts(g.subset(keep), FilterConfig()).sum())
    assert f"{int(keep.sum())} pass the filter, {points} split points" in r.stdout, r.stdout
    assert "extent (file units)" in r.stdout and "needles (effective rank < 1.6)" in r.stdout


def test_trace_on_a_mesh_without_uvs_warns_that_root_uv_is_empty(eyebrow_gaussians):
    from strandcap.core import HeadMesh
    from strandcap.io import read_mesh

    d = eyebrow_gaussians
    head = read_mesh(d / "head.obj")
    write_mesh(HeadMesh(head.vertices, head.faces), d / "bare.obj")
    out = d / "bare.npz"
    r = run("trace", d / "gaussians.ply", "--mesh", d / "bare.obj", "--region", "eyebrow", "--out", out)
    assert r.returncode == 0 and "no UV coordinates" in " ".join(r.stderr.split()), r.stderr
    s = read_strands(out)
    assert s.grounded.all() and np.isnan(s.root_uv).all() and (s.root_face >= 0).all()


def test_trace_draws_a_preview_of_the_groom_when_asked(eyebrow_gaussians):
    import json

    from strandcap.io import read_image

    d = eyebrow_gaussians
    out, pic = d / "pv.npz", d / "pv.png"
    args = ("trace", d / "gaussians.ply", "--mesh", d / "head.obj", "--region", "eyebrow", "--out", out)
    r = run(*args, "--preview", d / "pv.gif")
    assert r.returncode == 1 and "--preview must be a .png or .jpg" in r.stderr and not out.exists()
    r = run(*args, "--preview", pic)
    assert r.returncode == 0, r.stderr
    img = read_image(pic)
    assert img.shape == (640, 4 * 640, 3)
    assert json.loads((d / "pv.npz.json").read_text())["preview"] == str(pic)
    # the strands are drawn: saturated direction colours in the three views, root-status
    # green (every root is on the skin) in the fourth, over a grey mesh
    colourful = np.ptp(img, axis=2) > 0.3
    for panel in range(4):
        assert colourful[:, panel * 640 : (panel + 1) * 640].mean() > 0.01, panel
    last = img[:, 3 * 640 :][colourful[:, 3 * 640 :]]
    assert (last[:, 1] > last[:, 0]).mean() > 0.9  # green, not the flying roots' red
    r = run(*args, "--preview", pic, "--overwrite")
    assert r.returncode == 0, r.stderr
    r = run(*args[:-1], d / "pv2.npz", "--preview", pic)
    assert r.returncode == 1 and "already exists" in r.stderr and not (d / "pv2.npz").exists()


def test_eval_draws_where_sc_is_lost(eyebrow_gaussians):
    import json

    from strandcap.io import read_image

    d = eyebrow_gaussians
    pred = d / "half.npz"
    gt = read_strands(d / "gt.npz")
    write_strands(gt[np.arange(gt.n_strands) % 2 == 0], pred)  # every other hair missing
    pic = d / "loss.png"
    r = run("eval", pred, d / "gt.npz", "--region", "eyebrow", "--preview", pic)
    assert r.returncode == 1 and "--mesh" in r.stderr and not pic.exists()
    r = run(
        "eval",
        pred,
        d / "gt.npz",
        "--region",
        "eyebrow",
        "--mesh",
        d / "head.obj",
        "--preview",
        pic,
        "--json",
        d / "loss.json",
    )
    assert r.returncode == 0, r.stderr
    assert json.loads((d / "loss.json").read_text())["preview"] == str(pic)
    img = read_image(pic)
    assert img.shape == (640, 4 * 640, 3)
    front = img[:, :640].reshape(-1, 3)
    teal = (np.abs(front - [0.15, 0.5, 0.55]) < 0.08).all(1)
    lost = (front[:, 0] > 0.75) & (front[:, 2] < 0.25)  # orange or red: the missing hairs
    assert teal.mean() > 0.0005 and lost.mean() > 0.0005  # 150 thin hairs on both brows


def test_trace_region_auto_traces_and_grounds_each_region_with_its_own_rules(eyebrow_gaussians):
    s, rec = traced(eyebrow_gaussians, "auto", "auto.npz")
    assert s.region_names.count("eyebrow") > 0.9 * s.n_strands and s.grounded.mean() > 0.9
    preset = rec["trace_preset"]
    assert preset["eyelash"]["step_mm"] == 0.1 and preset["eyebrow"]["radius_mm"] == 0.2
    assert rec["tracing"]["region"] == "auto" and rec["tracing"]["trace"] is None  # each region's preset


def test_eval_region_auto_prints_a_table_per_region(tmp_path):
    import json

    from strandcap.core import Strands, region_code

    x = np.linspace(0.0, 8.0, 41)
    polys = [np.stack([x, np.full_like(x, y), np.zeros_like(x)], 1) for y in (0.0, 1.0, 20.0, 21.0)]
    codes = np.array([region_code("eyelash")] * 2 + [region_code("beard")] * 2, np.int8)
    write_strands(Strands.from_list(polys, region=codes), tmp_path / "face.npz")
    r = run(
        "eval",
        tmp_path / "face.npz",
        tmp_path / "face.npz",
        "--region",
        "auto",
        "--json",
        tmp_path / "e.json",
    )
    assert r.returncode == 0, r.stderr
    assert "face.npz: eyelash" in r.stdout and "face.npz: beard" in r.stdout
    rec = json.loads((tmp_path / "e.json").read_text())
    assert sorted(rec["regions"]) == ["beard", "eyelash"]
    assert all(s["sc"] == pytest.approx(1.0) for s in rec["regions"]["eyelash"]["scores"])
    r = run("eval", tmp_path / "face.npz", tmp_path / "face.npz", "--region", "auto", "--explain")
    assert r.returncode == 1 and "give it with --region" in r.stderr and "Traceback" not in r.stderr


def test_trace_takes_set_overrides_of_stage_ii_and_iii_fields(eyebrow_gaussians):
    import json

    d = eyebrow_gaussians
    out = d / "wide.npz"
    args = ("trace", d / "gaussians.ply", "--mesh", d / "head.obj", "--region", "eyebrow", "--out", out)
    r = run(*args, "--set", "tracing.trace.cylinder_mm=0.2", "--set", "grounding.eyebrow.method=proximity")
    assert r.returncode == 0, r.stderr
    rec = json.loads((d / "wide.npz.json").read_text())
    assert rec["tracing"]["trace"]["cylinder_mm"] == 0.2 and rec["trace_preset"]["cylinder_mm"] == 0.2
    assert rec["tracing"]["trace"]["radius_mm"] == 0.2  # the rest of the eyebrow preset stays
    assert rec["grounding"]["eyebrow"]["method"] == "proximity"
    r = run(*args[:-1], d / "thin.npz", "--set", "grounding.widths.eyebrow_mm=0.05")
    assert r.returncode == 0, r.stderr
    thin = read_strands(d / "thin.npz")
    np.testing.assert_allclose(thin.widths[thin.offsets[:-1]], 0.05, rtol=1e-6)  # at every root
    np.testing.assert_allclose(thin.widths[thin.offsets[1:] - 1], 0.015, rtol=1e-5)  # 30% at the tips
    r = run("info", d / "thin.npz")
    assert "widths mm: root median 0.05, tip median 0.015" in r.stdout, r.stdout
    bad = [
        ("tracing.trace.cylinder=0.2", "unknown field 'cylinder'"),
        ("tracing.trace.cylinder_mm=wide", "not a valid float"),
        ("tracing.trace.cylinder_mm=-1", "tracing.trace.cylinder_mm"),
        ("grounding.widths.tip_share=1.5", "grounding.widths.tip_share"),
        ("grounding.widths.eyebrow_mm=0", "grounding.widths.eyebrow_mm"),
    ]
    refused_in_one_sentence(args[:-1], "--set", bad, d / "bad.npz")
    # checked before any file is read: a bad --set or Gaussians path wins over a missing mesh
    for extra, words in [
        (("--set", "tracing.trace.cylinder=0.2"), "unknown field 'cylinder'"),
        ((), "missing.ply: file not found"),
    ]:
        g = d / ("missing.ply" if not extra else "gaussians.ply")
        r = run("trace", g, "--mesh", d / "no_mesh.obj", "--out", d / "x.npz", *extra)
        assert r.returncode == 1 and words in r.stderr and "Traceback" not in r.stderr, r.stderr


def test_orient_writes_maps_and_previews_per_view(tmp_path):
    from strandcap.stages.orientation import load_orientations

    write_native_capture(tmp_path / "cap", n_views=2)
    r = run("orient", tmp_path / "cap")
    assert r.returncode == 0, r.stderr
    maps = sorted((tmp_path / "cap" / "orientation").glob("*.npz"))
    assert len(maps) == 2 and len(list((tmp_path / "cap" / "orientation" / "preview").glob("*.png"))) == 2
    m = load_orientations(maps[0])
    assert m.angle.shape == (48, 64) and np.isfinite(m.angle).all()
    r = run("orient", tmp_path / "cap")
    assert r.returncode == 1 and "already exist" in r.stderr
    r = run("orient", tmp_path / "missing")
    assert r.returncode == 1 and "missing" in r.stderr and "Traceback" not in r.stderr


def test_gaussians_runs_stage_one_and_resumes_from_its_checkpoint(tmp_path):
    import json

    from strandcap.io import read_gaussians

    write_native_capture(tmp_path / "cap", n_views=4, size=(96, 72), hair=True)
    run_dir = tmp_path / "run"
    args = ("gaussians", tmp_path / "cap", "--region", "eyebrow", "--out", run_dir, "--iterations", "30")
    r = run(*args)
    assert r.returncode == 0, r.stderr
    g = read_gaussians(run_dir / "gaussians.ply")
    assert len(g) >= 100 and np.isfinite(g.means).all()
    rec = json.loads((run_dir / "stage1.json").read_text())
    assert rec["config"]["gate"] is True and rec["heldout"] and 0.0 <= rec["heldout_mean_iou"] <= 1.0
    assert (run_dir / "stage1.ckpt").exists() is False or rec["config"]["checkpoint_every"] <= 30
    r = run(*args)
    assert r.returncode == 1 and "already exists" in r.stderr
    r = run(
        "gaussians", tmp_path / "cap", "--region", "beard", "--out", tmp_path / "run2", "--iterations", "5"
    )
    assert r.returncode == 1 and "beard" in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert not (tmp_path / "run2" / "gaussians.ply").exists()


def test_reconstruct_runs_every_stage_and_a_rerun_skips_them(tmp_path):
    import json

    write_native_capture(tmp_path / "cap", n_views=4, size=(96, 72), hair=True)
    out = tmp_path / "run"
    args = ("reconstruct", tmp_path / "cap", "--region", "eyebrow", "--out", out, "--iterations", "30")
    r = run(*args)
    assert r.returncode == 0, r.stderr
    for name in (
        "strands.usdc",
        "strands.hair",
        "strands.npz",
        "gaussians.ply",
        "summary.json",
        "config.json",
        "run.log",
        "state.json",
    ):
        assert (out / name).exists(), name
    summary = json.loads((out / "summary.json").read_text())
    assert list(summary["stages"]) == ["orientation", "gaussians", "strands"]
    # the saved configuration lists the stage II values in force, presets included
    tracing = json.loads((out / "config.json").read_text())["tracing"]
    for group in ("mean_shift", "trace", "stitch", "smooth"):
        assert isinstance(tracing[group], dict), group
    assert all(rec["seconds"] >= 0 and rec["peak_rss_mb"] > 0 for rec in summary["stages"].values())
    before = (out / "strands.npz").stat().st_mtime_ns
    r = run(*args)
    assert r.returncode == 0, r.stderr
    assert (out / "strands.npz").stat().st_mtime_ns == before  # nothing redone
    r = run("reconstruct", tmp_path / "cap", "--region", "beard", "--out", tmp_path / "run2")
    assert r.returncode == 1 and "beard" in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "run2").exists()


def test_reconstruct_all_regions_delivers_one_groom_of_them(tmp_path):
    import json
    import shutil

    cap = tmp_path / "cap"
    write_native_capture(cap, n_views=4, size=(96, 72), hair=True)
    shutil.copytree(cap / "mattes" / "eyebrow", cap / "mattes" / "mustache")  # a second region
    meta = json.loads((cap / "capture.json").read_text())
    meta["regions"] = ["eyebrow", "mustache"]
    (cap / "capture.json").write_text(json.dumps(meta))
    out = tmp_path / "run"
    r = run("reconstruct", cap, "--region", "all", "--out", out, "--iterations", "20")
    assert r.returncode == 0, r.stderr
    assert "all regions:" in r.stdout
    record = json.loads((out / "regions.json").read_text())
    each = {reg: read_strands(out / reg / "strands.npz") for reg in ("eyebrow", "mustache")}
    assert (
        record["regions"] == {reg: s.n_strands for reg, s in each.items()}
        and min(record["regions"].values()) > 0
    )
    groom = read_strands(out / "strands.usdc")
    assert groom.n_strands == record["strands"] == sum(record["regions"].values())
    assert sorted(set(groom.region_names)) == ["eyebrow", "mustache"] and groom.grounded.mean() > 0.9
    index = (out / "report.html").read_text()
    assert 'href="eyebrow/report.html"' in index and 'href="mustache/report.html"' in index
    # the whole groom drawn by region, and its roots over the UV layout
    assert 'id="groom"' in index and index.count("by region") >= 1 and 'id="uv"' in index
    assert index.count("data:image/png;base64,") >= 2


@pytest.mark.parametrize(
    ("setting", "message"),
    [
        ("tracing.trace.step_mm=-0.3", "tracing.trace.step_mm must be a finite number of at least 0"),
        ("gaussians.densify.every=0", "gaussians.densify.every must be above 0"),
        ("grounding.beard.vote_fraction=1.5", "grounding.beard.vote_fraction must lie between 0 and 1"),
        ("tracing.region=auto", "region 'auto' needs a head mesh with region labels"),
    ],
)
def test_a_bad_configuration_value_fails_before_any_output(tmp_path, setting, message):
    write_native_capture(tmp_path / "cap", n_views=4, size=(96, 72), hair=True)
    out = tmp_path / "run"
    r = run("reconstruct", tmp_path / "cap", "--region", "eyebrow", "--out", out, "--set", setting)
    assert r.returncode == 1 and "Traceback" not in r.stderr, r.stderr
    assert message in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and not out.exists()


def test_a_run_killed_in_stage_one_resumes_and_leaves_nothing_partial(tmp_path):
    import json
    import os
    import signal
    import time

    from strandcap.io import read_gaussians

    write_native_capture(tmp_path / "cap", n_views=4, size=(96, 72), hair=True)
    out = tmp_path / "run"
    args = [
        sys.executable,
        "-m",
        "strandcap.cli",
        "reconstruct",
        str(tmp_path / "cap"),
        "--out",
        str(out),
        "--iterations",
        "300",
        "--checkpoint-every",
        "25",
    ]
    proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.time() + 120
        while not (out / "stage1.ckpt").exists() and time.time() < deadline and proc.poll() is None:
            time.sleep(0.2)
        assert (out / "stage1.ckpt").exists(), "no checkpoint appeared"
        time.sleep(1.0)
        os.kill(proc.pid, signal.SIGKILL)  # in the middle of stage I
        proc.wait()
    finally:
        if proc.poll() is None:
            proc.kill()
    assert not (out / "gaussians.ply").exists()
    done_before = torch_iteration(out / "stage1.ckpt")
    assert 0 < done_before < 300
    # the same command again finishes the run (a shorter schedule would be another config)
    r = subprocess.run(args, capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr
    assert not list(out.glob(".*.tmp*")) and not list((out / "orientation").glob(".*.tmp*"))
    for name in ("strands.npz", "strands.usdc", "strands.hair"):
        assert read_strands(out / name).n_strands > 0
    assert len(read_gaussians(out / "gaussians.ply")) > 0
    for name in ("summary.json", "state.json", "config.json"):
        json.loads((out / name).read_text())
    assert "resuming stage I from iteration" in (out / "run.log").read_text()


def torch_iteration(path):
    import torch

    return int(torch.load(path, map_location="cpu", weights_only=False)["iteration"])


def test_trace_from_a_capture_folder_adapts_to_its_pixel_footprint(tmp_path):
    """As reconstruct: the capture's cameras give the pixel footprint at the Gaussians, and the
    stage II parameters in force follow it (a beard's cylinder at least a pixel) unless a
    tracing field is set by hand or the adaptation is turned off."""
    import json

    from helpers import hair_cap_strands

    from strandcap.io import write_gaussians
    from strandcap.synth.gaussians import gaussians_from_strands

    cap = tmp_path / "cap"
    write_native_capture(cap, n_views=4, size=(96, 72), hair=True)
    g = tmp_path / "g.ply"
    write_gaussians(gaussians_from_strands(hair_cap_strands(60), None, seed=0), g)
    base = ("trace", g, "--mesh", cap, "--region", "beard")
    r = run(*base, "--out", tmp_path / "a.npz")
    assert r.returncode == 0, r.stderr
    rec = json.loads((tmp_path / "a.npz.json").read_text())
    f = rec["footprint_mm_per_px"]
    assert f > 0 and rec["adapt_tracing"] and rec["tracing"]["footprint_mm"] == pytest.approx(f, abs=1e-4)
    assert rec["trace_preset"]["cylinder_mm"] == pytest.approx(min(max(f, 0.06), 0.12), abs=1e-4)
    r = run(*base, "--out", tmp_path / "b.npz", "--set", "tracing.trace.radius_mm=0.3")
    assert r.returncode == 0, r.stderr
    rec = json.loads((tmp_path / "b.npz.json").read_text())
    assert not rec["adapt_tracing"] and rec["tracing"]["footprint_mm"] == 0
    assert rec["trace_preset"]["radius_mm"] == 0.3 and rec["trace_preset"]["cylinder_mm"] == 0.06
    # a mesh file has no cameras to measure the footprint with: it is given, or there is none
    r = run("trace", g, "--mesh", cap / "head.obj", "--adapt-tracing", "--out", tmp_path / "c.npz")
    assert r.returncode == 1 and "--adapt-tracing needs a capture folder" in r.stderr
    assert "Traceback" not in r.stderr and not (tmp_path / "c.npz").exists()
    r = run("trace", g, "--mesh", cap / "head.obj", "--footprint-mm", "-1", "--out", tmp_path / "c.npz")
    assert r.returncode == 1 and "--footprint-mm -1.0: must be a positive number" in r.stderr
    assert not (tmp_path / "c.npz").exists()
    r = run("trace", g, "--mesh", cap / "head.obj", "--footprint-mm", "0.1", "--out", tmp_path / "d.npz")
    assert r.returncode == 0, r.stderr
    rec = json.loads((tmp_path / "d.npz.json").read_text())
    assert rec["footprint_mm_per_px"] == 0.1 and rec["adapt_tracing"]
    assert rec["trace_preset"]["cylinder_mm"] == pytest.approx(0.1)
