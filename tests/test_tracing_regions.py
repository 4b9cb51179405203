"""Stage II with region="auto": every region of a labelled mesh traced with its own preset."""

import numpy as np
import pytest

from strandcap.core import HeadMesh, Strands, region_code
from strandcap.geometry import MeshQuery
from strandcap.geometry.hair_regions import (
    face_hair_codes,
    hair_region_of_label,
    strand_region_codes,
    strand_region_codes_reference,
)
from strandcap.stages.grounding import GroundingConfig, ground
from strandcap.stages.tracing import TracingConfig, regions, smooth_after_grounding, trace_gaussians
from strandcap.stages.tracing.regions import gaussian_region_codes, gaussian_region_codes_reference
from strandcap.synth.gaussians import NOISE_FREE, gaussians_from_strands


def labelled_plane(labels=("eyebrow_l", "chin")) -> HeadMesh:
    """The plane z = 0 over x, y in [-10, 10] mm, normals +z: faces with x < 0 labelled
    ``labels[0]``, the others ``labels[1]``."""
    xs = np.linspace(-10.0, 10.0, 21)
    vx, vy = np.meshgrid(xs, xs, indexing="ij")
    verts = np.stack([vx.ravel(), vy.ravel(), np.zeros(vx.size)], 1)
    faces, regions = [], []
    for i in range(20):
        for j in range(20):
            a, b, c, d = i * 21 + j, (i + 1) * 21 + j, (i + 1) * 21 + j + 1, i * 21 + j + 1
            faces += [[a, b, c], [a, c, d]]
            regions += [0 if xs[i] < 0 else 1] * 2
    return HeadMesh(verts, np.array(faces), face_regions=np.array(regions), region_names=labels)


def hairs(x0: float, n: int = 3) -> Strands:
    """``n`` straight hairs 0.3 mm above the plane along y (y -4 .. 4 mm), 1 mm apart from x0."""
    y = np.linspace(-4.0, 4.0, 41)
    return Strands.from_list(
        [np.stack([np.full_like(y, x0 + k), y, np.full_like(y, 0.3)], 1) for k in range(n)]
    )


def test_labels_name_hair_regions_after_their_side():
    assert hair_region_of_label("lashstrip_upper_l") == "eyelash"
    assert hair_region_of_label("Eye_L") is None
    mesh = labelled_plane(("skin", "mustache"))
    codes = face_hair_codes(mesh)
    assert set(codes[:20].tolist()) == {0} and set(codes[-2:].tolist()) == {region_code("mustache")}


def test_strand_and_gaussian_regions_match_their_references(monkeypatch):
    mesh = labelled_plane()
    q = MeshQuery(mesh)
    rng = np.random.default_rng(3)
    walks = [np.cumsum(rng.normal(0, 0.6, (12, 3)), 0) + rng.uniform(-9, 9, 3) for _ in range(30)]
    s = Strands.from_list(walks)
    codes = strand_region_codes(s, mesh, q)
    assert np.array_equal(codes, strand_region_codes_reference(s, mesh, q))
    assert set(codes.tolist()) <= {region_code("eyebrow"), region_code("beard")}
    pts = rng.uniform(-10, 10, (400, 3))
    assert np.array_equal(
        gaussian_region_codes(pts, s, codes, 0.8), gaussian_region_codes_reference(pts, s, codes, 0.8)
    )
    axes = rng.normal(size=(400, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    fast = gaussian_region_codes(pts, s, codes, 0.8, axes)
    assert np.array_equal(fast, gaussian_region_codes_reference(pts, s, codes, 0.8, axes))
    monkeypatch.setattr(regions, "CHUNK", 64)  # batches of Gaussians give the same answer
    assert np.array_equal(gaussian_region_codes(pts, s, codes, 0.8, axes), fast)


def test_a_gaussian_takes_the_region_of_the_hair_running_its_way():
    # a lash's tip (along y) ends beside a brow hair running across it (along x)
    y = np.linspace(-3.0, 0.0, 31)
    lash = np.stack([np.zeros_like(y), y, np.full_like(y, 0.5)], 1)
    x = np.linspace(-3.0, 3.0, 61)
    brow = np.stack([x, np.full_like(x, 0.25), np.full_like(x, 0.5)], 1)
    s = Strands.from_list([lash, brow])
    codes = np.array([region_code("eyelash"), region_code("eyebrow")], np.int8)
    # a brow needle 0.1 mm from the lash's tip and 0.15 mm from the brow hair
    point, axis = np.array([[0.0, 0.1, 0.5]]), np.array([[1.0, 0.0, 0.0]])
    assert gaussian_region_codes(point, s, codes).tolist() == [region_code("eyelash")]  # nearest
    assert gaussian_region_codes(point, s, codes, axes=axis).tolist() == [region_code("eyebrow")]
    assert gaussian_region_codes_reference(point, s, codes, axes=axis).tolist() == [region_code("eyebrow")]
    # a needle along the lash keeps it, and one aligned with neither takes the nearest
    assert gaussian_region_codes(point, s, codes, axes=np.array([[0.0, 1.0, 0.0]])).tolist() == [codes[0]]
    assert gaussian_region_codes(point, s, codes, axes=np.array([[0.0, 0.0, 1.0]])).tolist() == [codes[0]]


def test_a_strand_with_an_end_on_the_lid_is_a_lash_whatever_its_tip_lies_over():
    mesh = labelled_plane(("eyebrow_l", "upper_lid_l"))
    q = MeshQuery(mesh)
    # from 1 mm over the lid (x > 0) across to the brow's faces, where it runs on at 0.1 mm
    x = np.linspace(1.0, -9.0, 51)
    lash = np.stack([x, np.zeros_like(x), np.where(x > 0, 1.0, 0.1)], 1)
    brow = np.stack([x - 1.0, np.full_like(x, 3.0), np.full_like(x, 0.1)], 1)[x - 1.0 < -2.0]
    off = lash + [0.0, 6.0, 1.0]  # its end 2 mm over the lid: too far to say
    s = Strands.from_list([lash, lash[::-1], brow, off])
    codes = strand_region_codes(s, mesh, q)
    assert codes.tolist() == [region_code("eyelash")] * 2 + [region_code("eyebrow")] * 2
    assert np.array_equal(codes, strand_region_codes_reference(s, mesh, q))


def test_a_floating_piece_takes_the_region_of_the_hair_around_it():
    mesh = labelled_plane(("eyebrow_l", "upper_lid_l"))
    q = MeshQuery(mesh)
    t = np.linspace(0.0, 5.0, 26)[:, None]
    # lashes from the lid (x > 0) rising back over the brow's faces, 0.3 mm apart
    lashes = [np.array([1.0, 0.3 * k, 0.1]) + t * [-0.6, 0.0, 0.8] for k in range(8)]
    # a lash's upper half traced apart from its root: 2.5-4 mm over the brow's faces
    piece = lashes[3][t[:, 0] >= 3.0] + [0.0, 0.15, 0.0]
    # brow hairs on the skin, and a piece 1.5 mm over them, far from any lash
    brows = [np.stack([np.linspace(-9, -5, 21), np.full(21, y), np.full(21, 0.2)], 1) for y in (2.0, 2.4)]
    over = brows[0][5:15] + [0.0, 0.2, 1.3]
    s = Strands.from_list([*lashes, piece, *brows, over])
    codes = strand_region_codes(s, mesh, q)
    lash, brow = region_code("eyelash"), region_code("eyebrow")
    assert codes.tolist() == [lash] * 8 + [lash] + [brow] * 3
    assert np.array_equal(codes, strand_region_codes_reference(s, mesh, q))
    # the faces under it alone would have made the piece a brow hair
    assert strand_region_codes(Strands.from_list([piece]), mesh, q).tolist() == [brow]


def test_auto_traces_each_region_with_its_preset():
    mesh = labelled_plane()
    q = MeshQuery(mesh)
    brow, beard = hairs(-7.0), hairs(4.0)
    g = gaussians_from_strands(Strands.concatenate([brow, beard]), None, NOISE_FREE, seed=0)
    seen, within = [], []
    s = trace_gaussians(
        g,
        mesh,
        TracingConfig(region="auto"),
        q,
        lambda n, sec, what: seen.append((n, what)),
        on_progress=lambda n, text: within.append((n, text)),
    )
    assert seen[-1][0] == "regions" and "eyebrow" in seen[-1][1]
    # the brow's retrace tells its steps and their rounds under "regions"
    retrace = [text for n, text in within if n == "regions"]
    assert any(t.startswith("eyebrow: stitch: round 1: ") for t in retrace), retrace
    assert any(t.startswith("eyebrow: split: ") for t in retrace), retrace
    on_left = s.roots[:, 0] < 0
    assert s.n_strands == 6 and on_left.sum() == 3
    assert np.all(s.region[on_left] == region_code("eyebrow"))
    assert np.all(s.region[~on_left] == region_code("beard"))
    # the brow's strands are what its own preset traces from its Gaussians
    left = g.subset(g.means[:, 0] < 0)
    alone = trace_gaussians(left, mesh, TracingConfig(region="eyebrow"), q)
    mine = s[on_left]
    key = np.lexsort((alone.roots[:, 1], alone.roots[:, 0]))
    key_mine = np.lexsort((mine.roots[:, 1], mine.roots[:, 0]))
    assert alone[key].allclose(mine[key_mine].replace(region=np.zeros(3, np.int8)))
    # stage III grounds each with its region's rule, and smoothing keeps each region's setting
    out = ground(s, mesh, (0.0, -1.0, 0.0), GroundingConfig(region="auto"), q)
    assert sorted(out.region_names) == ["beard"] * 3 + ["eyebrow"] * 3
    smoothed = smooth_after_grounding(out, TracingConfig(region="auto"))
    assert smoothed.n_strands == out.n_strands and np.array_equal(smoothed.region, out.region)


def test_auto_on_one_region_traces_once_and_needs_labels():
    mesh = labelled_plane()
    g = gaussians_from_strands(hairs(4.0), None, NOISE_FREE, seed=0)
    seen = []
    s = trace_gaussians(g, mesh, TracingConfig(region="auto"), None, lambda n, sec, what: seen.append(what))
    assert seen[-1].endswith("none traced again") and np.all(s.region == region_code("beard"))
    assert s.allclose(trace_gaussians(g, mesh, TracingConfig(region="beard")).replace(region=s.region))
    bare = HeadMesh(mesh.vertices, mesh.faces)
    with pytest.raises(ValueError, match="region labels"):
        trace_gaussians(g, bare, TracingConfig(region="auto"))


def test_auto_config_checks_and_records_every_region():
    cfg = TracingConfig(region="auto")
    assert cfg.with_presets() is cfg and cfg.problems() == []
    by_region = cfg.presets_by_region()
    assert by_region["eyelash"].trace.step_mm == 0.1 and by_region["beard"].trace.step_mm == 0.3
    assert cfg.trace_config() == by_region["beard"].trace  # the fallback region's
    # a field set for a full face (as --set does it: the fallback's preset, changed) goes onto
    # each region's own preset, which keeps its other values
    from dataclasses import replace

    wide = replace(cfg, trace=replace(cfg.trace_config(), cylinder_mm=0.1))
    lash = wide.for_region("eyelash").trace_config()
    assert (
        lash.cylinder_mm == 0.1
        and lash.step_mm == 0.1
        and lash.radius_mm == by_region["eyelash"].trace.radius_mm
    )
    assert wide.for_region("beard").trace_config() == replace(by_region["beard"].trace, cylinder_mm=0.1)


def test_crops_keep_a_ball_or_the_gaussians_near_a_regions_faces(monkeypatch):
    from strandcap.stages.tracing import crop

    pts = np.array([[-5.0, 0, 1.0], [-5.0, 0, 3.0], [5.0, 0, 1.0], [-0.5, 0, 1.0], [0.5, 3, 0.2]])
    np.testing.assert_array_equal(crop.ball_mask(pts, (-5, 0, 0), 2.0), [True, False, False, False, False])
    mesh = labelled_plane()  # x < 0 brow, x > 0 chin (beard)
    near = crop.near_region_mask(pts, mesh, ("eyebrow",), 1.5)
    # over the brow's half, 1 mm up: kept; 3 mm up: not; over the chin 1 mm up: not; 0.5 mm
    # beside the brow's edge, 1 mm up: kept (1.12 mm away); 0.5 mm inside the chin, 0.2 mm up: kept
    np.testing.assert_array_equal(near, [True, False, False, True, True])
    np.testing.assert_array_equal(near, crop.near_region_mask_reference(pts, mesh, ("eyebrow",), 1.5))
    both = crop.near_region_mask(pts, mesh, ("eyebrow", "beard"), 1.5)
    np.testing.assert_array_equal(both, [True, False, True, True, True])
    assert not crop.near_region_mask(pts, mesh, ("eyelash",), 1.5).any()
    rng = np.random.default_rng(0)
    many = rng.uniform(-12, 12, (300, 3))
    monkeypatch.setattr(crop, "CHUNK", 64)  # batches give the same answer
    np.testing.assert_array_equal(
        crop.near_region_mask(many, mesh, ("eyebrow",), 2.0),
        crop.near_region_mask_reference(many, mesh, ("eyebrow",), 2.0),
    )
