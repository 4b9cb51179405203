"""Synthetic head, grooms, stage-I-like Gaussians, rendering and ground-truth maps (tiny)."""

import json
import subprocess
import sys

import numpy as np
import pytest

from strandcap.core import Cameras
from strandcap.core.cameras import look_at
from strandcap.core.conventions import region_code
from strandcap.geometry import MeshQuery
from strandcap.synth.grooms import STYLES, make_groom
from strandcap.synth.head import ASSET, HAIR_AREAS, area_faces, load_head


def test_head_asset_is_a_real_head_in_mm_with_regions(skin):
    assert (ASSET.parent / "LICENSE-CC0.md").is_file()
    lo, hi = skin.bounds()
    assert 150 < hi[1] - lo[1] < 300 and 140 < hi[0] - lo[0] < 200  # mm, head and neck
    assert skin.has_uvs and skin.n_faces > 8000
    for area in HAIR_AREAS:
        assert area_faces(skin, (area,)).size > 20, area
    # eyebrows sit above the eyes (origin between the eyes), the chin below the mouth
    c = skin.triangles().mean(1)
    assert np.all(c[area_faces(skin, ("eyebrow_l",)), 1] > 3)
    assert np.all(c[area_faces(skin, ("eyebrow_l",)), 0] > 0)
    assert np.all(c[area_faces(skin, ("chin",)), 1] < -60)
    full = load_head(skin_only=False)
    assert "eye_l" in full.region_names and full.n_faces > skin.n_faces


@pytest.mark.parametrize("name", sorted(STYLES))
def test_grooms_are_grounded_root_first_and_outside_the_skin(name, skin, query):
    s = make_groom(name, skin, seed=1, count=200)
    assert s.n_strands >= 100 and s.grounded.all()
    assert np.all(s.region == region_code(STYLES[name].hair_type))
    # the first point is the root, on the skin, and its UV is the mesh's UV there
    np.testing.assert_allclose(s.roots, skin.point_at(s.root_face, s.root_bary), atol=1e-4)
    np.testing.assert_allclose(s.root_uv, skin.uv_at(s.root_face, s.root_bary), atol=1e-5)
    assert query.closest(s.roots).distance.max() < 1e-3
    not_root = np.ones(s.n_points, bool)
    not_root[s.offsets[:-1]] = False
    sd = query.closest(s.points[not_root]).signed_distance
    assert np.mean(sd > -0.05) > 0.99
    lo, hi = STYLES[name].length_mm
    L = s.arc_lengths()
    assert np.median(L) > 0.3 * lo and L.max() < 1.6 * hi


def test_every_eyebrow_face_is_on_the_front_surface(skin, query):
    """No brow face hides behind the face (the asset's brow groups reached into the orbit)."""
    f = area_faces(skin, ("eyebrow_l", "eyebrow_r"))
    c = skin.triangles()[f].mean(1).astype(np.float64)
    origins = np.concatenate([c[:, :2], np.full((len(c), 1), 500.0)], 1)
    t, _, _ = query.cast(origins, np.tile([0.0, 0.0, -1.0], (len(c), 1)))
    assert np.all((500.0 - t) - c[:, 2] < 3.0)
    s = make_groom("eyebrow", skin, seed=0, count=600)
    hit = query.closest(s.roots)
    assert np.all(
        np.isin(
            skin.face_regions[hit.faces], [skin.region_names.index(n) for n in ("eyebrow_l", "eyebrow_r")]
        )
    )


def test_lashes_grow_from_the_lid_front_and_stay_out_of_the_eyeballs(skin):
    from strandcap.synth.head import submesh

    full = load_head(skin_only=False)
    names = list(full.region_names)
    eyes = MeshQuery(submesh(full, np.isin(full.face_regions, [names.index("eye_l"), names.index("eye_r")])))
    s = make_groom("eyelash", skin, seed=0)
    # before 2026-12-24 half the lashes were rooted on the lids' inner faces, which turn back
    # toward the eyeball, and grew through it: hidden in every photograph
    assert np.all(eyes.closest(s.points.astype(np.float64)).signed_distance > 0.0)
    assert np.all(skin.normal_at(s.root_face, s.root_bary)[:, 2] > 0.0)
    upper = np.isin(s.root_face, area_faces(skin, ("upper_lid_l", "upper_lid_r")))
    assert upper.mean() == pytest.approx(2 / 3)  # half as many lower lashes
    rise = (s.tips - s.roots)[:, 1]
    assert np.mean(rise[upper] > 0) > 0.9 and np.mean(rise[~upper] < 0) > 0.9  # up and down


def test_the_lid_patch_holds_the_left_upper_lids_lashes(skin):
    from strandcap.synth.capture import LID_PATCH

    s = make_groom("eyelash", skin, seed=0)
    inside = np.linalg.norm(s.roots - np.asarray(LID_PATCH[:3]), axis=1) <= LID_PATCH[3]
    lid = np.isin(s.root_face, area_faces(skin, ("upper_lid_l",)))
    assert np.array_equal(inside, lid) and 120 <= inside.sum() <= 180


def test_eyebrow_inner_strands_rise_and_tail_points_down(skin):
    s = make_groom("eyebrow", skin, seed=0, count=1500)
    d = s.tips - s.roots
    ax = np.abs(s.roots[:, 0])
    inner, body, tail = ax < 14, (ax > 25) & (ax < 38), ax > 48
    assert np.mean(d[inner, 1]) > 0.5 * np.mean(np.abs(d[inner, 0]))  # rising
    lateral = np.sign(s.roots[:, 0]) * d[:, 0]
    assert np.mean(lateral[body]) > 2 * abs(np.mean(d[body, 1]))  # toward the temple
    assert np.mean(d[tail, 1]) < 0  # down at the tail


def test_counts_follow_the_paper_ranges():
    ranges = {
        "eyelash": (300, 2100),
        "eyebrow": (1000, 4900),
        "stubble": (4000, 6000),
        "beard": (10000, 45000),
        "long_beard": (23000, 60000),
    }
    for name, (lo, hi) in ranges.items():
        assert lo <= STYLES[name].count <= hi, name


def test_stage_one_like_gaussians(skin):
    from strandcap.synth.gaussians import gaussians_from_strands

    s = make_groom("eyebrow", skin, seed=0, count=300)
    g = gaussians_from_strands(s, skin, seed=0)
    counts = np.bincount(g.labels, minlength=4)
    assert counts[0] > 5 * counts[1:].sum() / 2 and all(counts[1:] > 0)
    true = g.labels == 0
    # needles: long axis along the strand, thin across
    sc = np.sort(g.scales[true], axis=1)
    assert np.median(sc[:, 2] / sc[:, 1]) > 3
    from scipy.spatial import cKDTree

    t = s.tangents()
    _, nn = cKDTree(s.points).query(g.means[true])
    cos = np.abs(np.sum(g.principal_axes()[true] * t[nn], 1))
    assert np.median(np.degrees(np.arccos(np.clip(cos, 0, 1)))) < 10
    # sub-surface outliers are under the skin
    sub = g.labels == 2
    assert np.all(MeshQuery(skin).closest(g.means[sub]).signed_distance < 0)


def test_stage_one_like_unreliable_gaussians(skin):
    """The opt-in faint, badly oriented population: its count, opacity range and axis error."""
    from scipy.spatial import cKDTree

    from strandcap.synth.gaussians import StageILikeConfig, gaussians_from_strands

    s = make_groom("eyebrow", skin, seed=0, count=300)
    assert not np.any(gaussians_from_strands(s, skin, seed=0).labels == 4)  # off by default
    cfg = StageILikeConfig(unreliable_fraction=0.5, unreliable_opacity=(0.05, 0.3))
    g = gaussians_from_strands(s, skin, cfg, seed=0)
    true, bad = g.labels == 0, g.labels == 4
    assert bad.sum() == int(0.5 * true.sum())
    assert g.opacities[bad].min() >= 0.05 - 1e-6 and g.opacities[bad].max() <= 0.3 + 1e-6
    t = s.tangents()
    dist, nn = cKDTree(s.points).query(g.means)
    err = np.degrees(np.arccos(np.clip(np.abs(np.sum(g.principal_axes() * t[nn], 1)), 0, 1)))
    assert np.median(dist[bad]) < 0.1  # on the hairs
    assert np.median(err[bad]) > 3 * np.median(err[true])


def test_mitsuba_camera_matches_opencv_projection():
    pytest.importorskip("mitsuba")
    import mitsuba as mi

    from strandcap.synth.render import mitsuba_sensor

    mi.set_variant("scalar_rgb")
    p = np.array([20.0, 10.0, 5.0])
    vm = look_at([150, 60, 300], [0, 0, 0])
    cams = Cameras(vm[None], np.array([[[300.0, 0, 70], [0, 300.0, 50], [0, 0, 1]]]), [128], [96])
    scene = {
        "type": "scene",
        "integrator": {"type": "direct"},
        "sensor": mitsuba_sensor(cams, 0, 8),
        "ball": {
            "type": "sphere",
            "center": p.tolist(),
            "radius": 2.0,
            "emitter": {"type": "area", "radiance": {"type": "rgb", "value": 1.0}},
        },
    }
    img = np.asarray(mi.render(mi.load_dict(scene)))[..., 0]
    jj, ii = np.mgrid[0:96, 0:128]
    w = img / img.sum()
    centroid = [(w * (ii + 0.5)).sum(), (w * (jj + 0.5)).sum()]
    np.testing.assert_allclose(centroid, cams.project(p[None], 0)[0][0], atol=0.1)


def test_segment_rasterizer_matches_reference():
    from strandcap.render.segments import _raster, raster_reference

    rng = np.random.default_rng(0)
    h, w, m = 24, 32, 40
    p0 = rng.uniform(0, [w, h], (m, 2))
    p1 = p0 + rng.normal(0, 4, (m, 2))
    z0, z1 = rng.uniform(10, 20, m), rng.uniform(10, 20, m)
    half_w = rng.uniform(0.05, 1.5, m)
    mesh_depth = np.where(rng.random((h, w)) < 0.2, 12.0, np.inf)
    log_t = np.zeros((h, w))
    ang = np.full((h, w), np.nan)
    dep = np.full((h, w), np.inf)
    _raster(p0, p1, z0, z1, half_w, mesh_depth, 0.2, 0.5, log_t, ang, dep)
    ra, rang, rdep = raster_reference(p0, p1, z0, z1, half_w, mesh_depth)
    np.testing.assert_allclose(1 - np.exp(log_t), ra, atol=1e-9)
    np.testing.assert_allclose(dep, rdep, atol=1e-9)
    np.testing.assert_allclose(ang, rang, atol=1e-9)


def test_tiny_synthetic_capture_round_trips_through_the_loader(tmp_path):
    pytest.importorskip("mitsuba")
    from strandcap.io import load_capture, read_strands, validate_capture
    from strandcap.synth.capture import SynthConfig, synthesize, write_synth_capture
    from strandcap.synth.render import RenderConfig

    cfg = SynthConfig(groom="eyebrow", views=2, resolution=48, count=150, render=RenderConfig(spp=2))
    sc = synthesize(cfg)
    out = write_synth_capture(sc, tmp_path / "cap")
    problems, _ = validate_capture(out)
    assert problems == []
    cap = load_capture(out)
    assert len(cap) == 2 and cap.regions == ("eyebrow",)
    m = cap.views[0].mattes["eyebrow"]
    assert m.max() > 0.2 and m.mean() < 0.5
    gt = read_strands(out / "gt_strands.usdc")
    assert gt.allclose(sc.strands, atol=1e-4)
    maps = np.load(out / "gt" / "cam00.npz")
    has = np.isfinite(maps["orientation"])
    assert has.any() and np.all(sc.capture.views[0].mattes["eyebrow"][has] > 0)
    assert np.all((maps["orientation"][has] >= 0) & (maps["orientation"][has] < np.pi))
    # hair is in front of the mesh where both exist
    both = has & np.isfinite(maps["mesh_depth"])
    assert np.all(maps["hair_depth"][both] <= maps["mesh_depth"][both] + 0.2)
    # the photograph changes where the matte says there is hair, not elsewhere
    from strandcap.synth.head import submesh
    from strandcap.synth.render import render_photographs

    full = load_head(skin_only=False)
    eyes = submesh(full, np.isin(full.face_regions, [full.region_names.index(e) for e in ("eye_l", "eye_r")]))
    bare = render_photographs(sc.capture.cameras.subset([0]), sc.capture.mesh, None, eyes, cfg.render)[0]
    with_hair = sc.capture.views[0].image
    diff = np.abs(with_hair - bare).mean(2)
    m0 = sc.capture.views[0].mattes["eyebrow"]
    assert diff[m0 > 0.3].mean() > 3 * diff[m0 == 0].mean()


def test_cli_synth_and_eval(tmp_path):
    pytest.importorskip("mitsuba")
    out = tmp_path / "syn"
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "strandcap.cli",
            "synth",
            "--region",
            "mustache",
            "--views",
            "2",
            "--res",
            "32",
            "--spp",
            "1",
            "--count",
            "80",
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    assert (out / "gaussians.ply").is_file() and (out / "gt_strands.npz").is_file()
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "strandcap.cli",
            "eval",
            str(out / "gt_strands.usdc"),
            str(out / "gt_strands.npz"),
            "--region",
            "mustache",
            "--json",
            str(tmp_path / "e.json"),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    ev = json.loads((tmp_path / "e.json").read_text())
    assert all(s["f1"] == pytest.approx(1.0) for s in ev["scores"])
    r = subprocess.run(
        [sys.executable, "-m", "strandcap.cli", "synth", "--region", "scalp", "--out", str(tmp_path / "x")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 1 and "unknown groom" in r.stderr and not (tmp_path / "x").exists()


def test_stage_one_like_axes_carry_no_root_direction(skin):
    from scipy.spatial import cKDTree

    from strandcap.synth.gaussians import gaussians_from_strands

    s = make_groom("eyebrow", skin, seed=0, count=300)
    g = gaussians_from_strands(s, skin, seed=0)
    true = g.labels == 0
    _, nn = cKDTree(s.points).query(g.means[true])
    signed = np.sum(g.principal_axes()[true] * s.tangents()[nn], 1)
    assert 0.4 < np.mean(signed > 0) < 0.6


def test_a_patch_keeps_the_strands_rooted_near_its_centre_and_frames_them(tmp_path):
    pytest.importorskip("mitsuba")
    from strandcap.synth.capture import SynthConfig, synthesize
    from strandcap.synth.render import RenderConfig

    centre, radius = np.array([0.0, -95.0, 28.0]), 15.0
    base = dict(groom="beard", views=2, resolution=48, count=3000, render=RenderConfig(spp=1))
    whole = synthesize(SynthConfig(**base))
    patch = synthesize(SynthConfig(**base, patch=(*centre, radius)))
    near = np.linalg.norm(whole.strands.roots - centre, axis=1) <= radius
    assert 0 < patch.strands.n_strands == near.sum() < whole.strands.n_strands
    np.testing.assert_allclose(patch.strands.points, whole.strands[near].points)
    # the cameras look at the patch and frame 3 x radius: a pixel covers less than before
    f_whole, f_patch = whole.capture.cameras.Ks[0, 0, 0], patch.capture.cameras.Ks[0, 0, 0]
    assert f_patch > 3 * f_whole
    uv, _ = patch.capture.cameras.project(centre[None], 0)
    np.testing.assert_allclose(uv[0], [24, 24], atol=1.0)
    with pytest.raises(ValueError, match="no beard strand is rooted within"):
        synthesize(SynthConfig(**base, patch=(0.0, 500.0, 0.0, 1.0)))


def test_opacity_reliability_makes_faint_needles_err_more_at_the_same_rms(skin):
    """gamma = 0 is the default stream exactly; gamma = 2 keeps the RMS centre offset and puts
    more of it on the faint needles."""
    from scipy.spatial import cKDTree

    from strandcap.synth.gaussians import StageILikeConfig, gaussians_from_strands

    s = make_groom("eyebrow", skin, seed=0, count=300)
    base = gaussians_from_strands(s, skin, seed=0)
    same = gaussians_from_strands(s, skin, StageILikeConfig(opacity_reliability=0.0), seed=0)
    assert np.array_equal(base.means, same.means) and np.array_equal(base.quats, same.quats)
    clean = StageILikeConfig(position_noise_mm=0.0, direction_noise_deg=0.0)
    tree = cKDTree(s.resample(spacing=0.005).points)

    def offsets(cfg):
        g = gaussians_from_strands(s, skin, cfg, seed=0)
        true = g.labels == 0
        return tree.query(g.means[true])[0], g.opacities[true]

    off0, _ = offsets(StageILikeConfig(position_noise_mm=0.03, direction_noise_deg=0.0))
    off2, alpha = offsets(
        StageILikeConfig(position_noise_mm=0.03, direction_noise_deg=0.0, opacity_reliability=2.0)
    )
    floor, _ = offsets(clean)  # the centre of a chord lies off a curved hair by a little
    assert np.sqrt(np.mean(off2**2)) == pytest.approx(np.sqrt(np.mean(off0**2)), rel=0.1)
    faint, bright = alpha < np.quantile(alpha, 0.25), alpha > np.quantile(alpha, 0.75)
    assert np.median(off2[faint]) > 3 * np.median(off2[bright]) > 3 * np.median(floor)
    assert np.median(off0[faint]) < 1.3 * np.median(off0[bright])
