"""Stage III beard grounding: roots at the skin end, voting for strands off the skin."""

import numpy as np
import pytest

from strandcap.core import HeadMesh, Strands
from strandcap.geometry import MeshQuery
from strandcap.geometry.primitives import uv_sphere
from strandcap.stages.grounding import (
    BeardGroundingConfig,
    CompletionConfig,
    EyebrowGroundingConfig,
    GroundingConfig,
    complete_flying,
    complete_flying_reference,
    eyebrow_root_ends,
    ground,
    ground_beard,
    ground_eyelash,
    hair_region_of_label,
    snap_roots,
)

G = np.array([0.0, -1.0, 0.0])


def chin_strand(theta_deg, length=10.0, lift=0.2):
    """A strand leaving the sphere's lower front at the gravity-blended direction."""
    t = np.radians(theta_deg)
    p = 100.0 * np.array([0.0, -np.sin(t), np.cos(t)])
    n = p / 100.0
    r = 0.3 * n + 0.7 * G
    r /= np.linalg.norm(r)
    return p + lift * n + np.linspace(0, length, 21)[:, None] * r, p


def test_a_beard_strand_pointing_down_from_the_chin_gets_its_root_at_the_skin_end():
    mesh = uv_sphere(100.0, 48, 96)
    poly, skin = chin_strand(40)
    s = Strands.from_list([poly[::-1]])  # given tip first
    out = ground_beard(s, mesh, G)
    assert out.grounded.all()
    np.testing.assert_allclose(out.roots[0], skin, atol=0.5)
    assert MeshQuery(mesh).closest(out.roots).distance[0] < 1e-3
    np.testing.assert_allclose(out.root_uv, mesh.uv_at(out.root_face, out.root_bary), atol=1e-6)
    assert np.linalg.norm(out.tips[0] - poly[-1]) < 1e-4


def test_voting_decides_a_strand_with_no_consistent_end():
    mesh = uv_sphere(100.0, 48, 96)
    polys = [chin_strand(a)[0] for a in (30, 32, 34, 36, 38)]
    # a floating strand 3 mm off the skin, given tip first: neither end is near the mesh
    floating = chin_strand(34, lift=3.0)[0][::-1]
    out = ground_beard(Strands.from_list([*polys, floating]), mesh, G)
    # turned root-first like its neighbours (root = the end higher up), then completed down
    # to the skin along its neighbour (step III.3)
    cfg = BeardGroundingConfig(completion=CompletionConfig(enabled=False))
    kept = ground_beard(Strands.from_list([*polys, floating]), mesh, G, cfg)
    assert kept.strand(5)[0, 1] > kept.strand(5)[-1, 1]
    assert kept.grounded[:5].all() and not kept.grounded[5]
    assert out.n_strands == 6 and out.grounded.all()
    assert MeshQuery(mesh).closest(out.roots[5:]).distance[0] < 1e-3
    # the grown part continues the strand: the old root is kept, the new root sits ~3 mm away
    grown = out.strand(5)
    assert np.min(np.linalg.norm(grown - floating[-1], axis=1)) < 1e-4
    assert 2.5 < np.linalg.norm(grown[0] - floating[-1]) < 5.0


def two_strips_over_a_floor() -> HeadMesh:
    """Skin strips z = 0 at y in [5, 25] and y in [-25, -5] (x in [-5, 5]), and between them,
    5 mm down, a floor z = -5 (an open eye: the lids and the eyeball behind the gap)."""
    quads = [((-5, 5, 0), (5, 25, 0)), ((-5, -25, 0), (5, -5, 0)), ((-5, -5, -5), (5, 5, -5))]
    verts, faces = [], []
    for (x0, y0, z), (x1, y1, _) in quads:
        k = len(verts)
        verts += [(x0, y0, z), (x1, y0, z), (x1, y1, z), (x0, y1, z)]
        faces += [(k, k + 1, k + 2), (k, k + 2, k + 3)]
    return HeadMesh(np.array(verts, np.float64), np.array(faces))


def test_a_root_is_not_continued_across_a_gap_in_the_skin():
    mesh = two_strips_over_a_floor()
    q = MeshQuery(mesh)
    # leaves the strips' gap edge 1.4 mm away at a shallow angle: continued backwards, it would
    # meet the far strip 10 mm on, passing up to 5 mm over the floor on the way
    d = np.array([0.0, 1.0, 0.1]) / np.linalg.norm([0.0, 1.0, 0.1])
    across = np.array([0.0, 4.0, 1.0]) + np.linspace(0, 4, 9)[:, None] * d
    # over flat skin, 1 mm up at a shallow angle: continued to where it meets the strip
    d_flat = np.array([0.0, 1.0, 0.15]) / np.linalg.norm([0.0, 1.0, 0.15])
    flat = np.array([0.0, 18.0, 1.0]) + np.linspace(0, 4, 9)[:, None] * d_flat
    out = snap_roots(Strands.from_list([across, flat]), mesh, q, 2.0)
    assert out.grounded.all()
    np.testing.assert_allclose(out.roots[0], [0.0, 5.0, 0.0], atol=1e-5)  # the closest skin
    np.testing.assert_allclose(out.roots[1], [0.0, 18.0 - 1.0 / 0.15, 0.0], atol=1e-4)  # on its way


def test_a_flying_strand_with_no_trusted_neighbour_is_dropped():
    mesh = uv_sphere(100.0, 48, 96)
    polys = [chin_strand(a)[0] for a in (30, 32)]
    far = chin_strand(60, lift=3.0)[0]  # 3 mm off the skin, nobody trusted near it
    out = ground_beard(Strands.from_list([*polys, far]), mesh, G)
    assert out.n_strands == 2 and out.grounded.all()


def _fan_on_sphere(rng, n_trusted=60, n_flying=40):
    """Grounded strands on a sphere's lower front plus flying copies lifted off the skin."""
    mesh = uv_sphere(100.0, 48, 96)
    q = MeshQuery(mesh)
    polys = []
    for a in rng.uniform(25, 45, n_trusted):
        polys.append(chin_strand(a, length=8.0, lift=0.0)[0])
    trusted = Strands.from_list(polys)
    trusted = snap_roots(trusted, mesh, q, 1.0)
    fly = []
    for a, lift in zip(rng.uniform(27, 43, n_flying), rng.uniform(1.5, 6.0, n_flying), strict=True):
        p = chin_strand(a, length=6.0, lift=lift)[0]
        fly.append(p + rng.normal(0, 0.05, 3))
    return mesh, q, Strands.concatenate([trusted, Strands.from_list(fly)])


def test_completion_matches_the_per_step_reference():
    rng = np.random.default_rng(3)
    mesh, q, s = _fan_on_sphere(rng)
    cfg = CompletionConfig(max_grow_mm=5.0)
    fast, dropped = complete_flying(s, mesh, q, cfg)
    ref, dropped_ref = complete_flying_reference(s, mesh, q, cfg)
    assert dropped == dropped_ref and 0 < dropped < 40  # lifts above ~5 mm cannot be reached
    assert fast.n_strands == ref.n_strands
    assert fast.allclose(ref, atol=1e-3)
    assert fast.grounded.all()
    np.testing.assert_allclose(q.closest(fast.roots).distance, 0.0, atol=1e-3)


def test_completion_snaps_paths_that_end_beside_the_skin_and_matches_the_reference():
    """With snap_mm, a grown path that runs out of d_max within snap_mm of the skin is rooted
    at the closest mesh point instead of being dropped; the fast and per-step versions agree."""
    rng = np.random.default_rng(3)
    mesh, q, s = _fan_on_sphere(rng)
    dropped_plain = complete_flying(s, mesh, q, CompletionConfig(max_grow_mm=5.0))[1]
    cfg = CompletionConfig(max_grow_mm=5.0, snap_mm=1.0)
    fast, dropped = complete_flying(s, mesh, q, cfg)
    ref, dropped_ref = complete_flying_reference(s, mesh, q, cfg)
    assert dropped == dropped_ref and dropped < dropped_plain
    assert fast.n_strands == ref.n_strands and fast.allclose(ref, atol=1e-3)
    assert fast.grounded.all()
    np.testing.assert_allclose(q.closest(fast.roots).distance, 0.0, atol=1e-3)


def _trusted_and(flying):
    """Five grounded chin strands and the given flying ones (not grounded) on a sphere."""
    mesh = uv_sphere(100.0, 48, 96)
    q = MeshQuery(mesh)
    trusted = snap_roots(Strands.from_list([chin_strand(a)[0] for a in (30, 32, 34, 36, 38)]), mesh, q, 1.0)
    return mesh, q, Strands.concatenate([trusted, Strands.from_list(flying)])


def test_a_flying_strand_given_its_root_at_the_wrong_end_is_completed_from_the_other():
    """Step III.2 may pick the tip as the root; every trusted neighbour then runs against the
    strand there, and completion grows it from its other end instead of dropping it."""
    piece = chin_strand(34, lift=2.0)[0][::-1]  # 2 mm off the skin, root-first the wrong way
    mesh, q, s = _trusted_and([piece])
    out, dropped = complete_flying(s, mesh, q, CompletionConfig())
    assert dropped == 0 and out.n_strands == 6 and out.grounded.all()
    assert q.closest(out.roots[5:]).distance[0] < 1e-3
    np.testing.assert_allclose(out.tips[5], piece[0], atol=1e-4)  # the old root is the tip now
    assert 1.5 < np.linalg.norm(out.roots[5] - piece[-1]) < 4.0  # grown from the lower end
    out, dropped = complete_flying(s, mesh, q, CompletionConfig(retry_reversed=False))
    assert dropped == 1 and out.n_strands == 5


def test_a_flying_strand_no_neighbour_completes_is_rooted_along_its_own_direction():
    """With own_direction_mm, a strand that points at the skin from 1 mm above it, with no
    trusted neighbour in reach, gets its root where its direction meets the skin."""
    poly, skin = chin_strand(60, lift=1.0)  # far from the trusted strands at 30-38 deg
    mesh, q, s = _trusted_and([poly])
    assert complete_flying(s, mesh, q, CompletionConfig())[1] == 1
    out, dropped = complete_flying(s, mesh, q, CompletionConfig(own_direction_mm=2.0))
    ref, dropped_ref = complete_flying_reference(s, mesh, q, CompletionConfig(own_direction_mm=2.0))
    assert dropped == dropped_ref == 0 and out.allclose(ref, atol=1e-6)
    root = out.roots[5]
    assert q.closest(root[None]).distance[0] < 1e-3
    lead = poly[1] - poly[0]
    back = (root - poly[0]) / np.linalg.norm(root - poly[0])
    assert back @ -lead / np.linalg.norm(lead) > 0.999  # on the strand's own line
    np.testing.assert_allclose(out.strand(5)[1:], poly, atol=1e-4)
    assert complete_flying(s, mesh, q, CompletionConfig(own_direction_mm=0.5))[1] == 1  # beyond reach


def test_completion_retries_match_the_per_step_reference():
    """The fan's flying strands given both ways round and far from the skin: the reversed
    retry and the own-direction roots agree between the fast and per-step versions."""
    rng = np.random.default_rng(5)
    mesh, q, s = _fan_on_sphere(rng)
    flip = np.zeros(s.n_strands, bool)
    flip[s.n_strands - 20 :] = True  # half the flying strands tip first
    s = s.reverse(flip)
    for cfg in (CompletionConfig(max_grow_mm=5.0), CompletionConfig(max_grow_mm=5.0, own_direction_mm=7.0)):
        fast, dropped = complete_flying(s, mesh, q, cfg)
        ref, dropped_ref = complete_flying_reference(s, mesh, q, cfg)
        assert dropped == dropped_ref
        assert fast.n_strands == ref.n_strands and fast.allclose(ref, atol=1e-3)
        assert fast.grounded.all()
        np.testing.assert_allclose(q.closest(fast.roots).distance, 0.0, atol=1e-3)
    plain = complete_flying(s, mesh, q, CompletionConfig(max_grow_mm=5.0, retry_reversed=False))[1]
    assert dropped < complete_flying(s, mesh, q, CompletionConfig(max_grow_mm=5.0))[1] < plain


def _on_sphere(xy, lift=0.2):
    """Points over the front of a radius-100 sphere at frontal coordinates ``xy (n, 2)``."""
    xy = np.asarray(xy, np.float64)
    z = np.sqrt(100.0**2 - (xy**2).sum(1)) + lift
    return np.column_stack([xy, z])


def _brow(x0, x1, y, sign):
    """Body strands of one brow: inner end first, running toward the temple."""
    out = []
    for x in np.linspace(x0, x1, 12):
        t = np.linspace(0, 1, 9)[:, None]
        out.append(_on_sphere(np.column_stack([sign * (x + 5 * t[:, 0]), y + 0.5 * t[:, 0]])))
    return out


def test_an_eyebrow_strand_near_the_glabella_follows_the_quadrant_rule():
    mesh = uv_sphere(100.0, 48, 96)
    q = MeshQuery(mesh)
    t = np.linspace(0, 1, 9)
    body = _brow(10, 50, 30, -1) + _brow(10, 50, 30, +1)
    cases = {
        # name: (a, v) path from the first to the last point (a = distance from the midline)
        "rises to the glabella from below-outside": (np.column_stack([12 - 2 * t, 27 + 5 * t]), True),
        "gently descending outward": (np.column_stack([11 + 6 * t, 30 - 1 * t]), False),
        "rising outward": (np.column_stack([11 + 4 * t, 29 + 3 * t]), False),
    }
    for sign in (-1, 1):  # both brows: the rule is mirrored
        for reverse in (False, True):
            polys = list(body)
            for av, _ in cases.values():
                p = _on_sphere(np.column_stack([sign * av[:, 0], av[:, 1]]))
                polys.append(p[::-1] if reverse else p)
            s = Strands.from_list(polys)
            tail = eyebrow_root_ends(s, mesh, q, G, EyebrowGroundingConfig(midline=(0.0, 0.0, 0.0)))
            assert not tail[: len(body)].any()  # body strands: the inner end is the root
            for (name, (_, outer_root)), got in zip(cases.items(), tail[len(body) :], strict=True):
                # each case is given root first; for the strand rising from below that root is
                # its outer end, which only the quadrant rule picks
                assert bool(got) == reverse, (name, sign, reverse)
                if outer_root:
                    naive = EyebrowGroundingConfig(midline=(0.0, 0.0, 0.0), quadrant_strips=())
                    assert bool(eyebrow_root_ends(s, mesh, q, G, naive)[len(body)]) != reverse


def test_eyelash_roots_at_the_end_nearer_the_lid():
    mesh = uv_sphere(100.0, 48, 96)
    skin = _on_sphere([[20.0, 5.0]], lift=0.0)[0]
    n = skin / 100.0
    lash = skin + 0.3 * n + np.linspace(0, 8, 17)[:, None] * (n + np.array([0, 0.3, 0]))
    out = ground_eyelash(Strands.from_list([lash[::-1]]), mesh)
    assert out.grounded.all()
    assert MeshQuery(mesh).closest(out.roots).distance[0] < 1e-3
    assert np.linalg.norm(out.tips[0] - lash[-1]) < 1e-4


def test_a_lash_whose_tip_lands_under_the_brow_keeps_its_root_on_the_lid():
    sphere = uv_sphere(100.0, 96, 192)
    above = sphere.triangles().mean(1)[:, 1] > 10.0
    labelled = HeadMesh(
        sphere.vertices,
        sphere.faces,
        face_regions=above.astype(np.int16),
        region_names=("upper_lid_l", "eyebrow_l"),
    )
    # a trace that stops 0.5 mm off the lid at y = 5 and curls back onto the skin at y = 15,
    # 0.1 mm over it: its tip end is the nearer to the mesh
    y = np.linspace(5.0, 15.0, 41)
    lift = 0.5 + 2.0 * np.sin(np.pi * (y - 5.0) / 10.0) - 0.4 * (y - 5.0) / 10.0
    lash = _on_sphere(np.column_stack([np.full_like(y, 20.0), y]), lift=0.0)
    lash += lift[:, None] * lash / 100.0
    s = Strands.from_list([lash])
    plain = ground_eyelash(s, HeadMesh(sphere.vertices, sphere.faces))
    assert plain.roots[0, 1] > 14.0  # proximity alone roots it on the brow skin
    out = ground_eyelash(s, labelled)
    assert out.roots[0, 1] < 6.0 and np.linalg.norm(out.tips[0] - lash[-1]) < 1e-3
    assert MeshQuery(labelled).closest(out.roots).distance[0] < 1e-3


def test_ground_dispatches_by_region_and_labels():
    assert hair_region_of_label("eyebrow_l") == "eyebrow"
    assert hair_region_of_label("upper_lid_r") == "eyelash"
    assert hair_region_of_label("Chin") == "beard"
    assert hair_region_of_label("skin") is None
    mesh = uv_sphere(100.0, 48, 96)
    poly, _ = chin_strand(40)
    out = ground(Strands.from_list([poly[::-1]]), mesh, G, GroundingConfig(region="mustache"))
    assert out.region_names == ["mustache"] and out.grounded.all()
    with pytest.raises(ValueError, match="region labels"):
        ground(Strands.from_list([poly]), mesh, G, GroundingConfig(region="auto"))
    labelled = HeadMesh(
        mesh.vertices,
        mesh.faces,
        uvs=mesh.uvs,
        face_uvs=mesh.face_uvs,
        face_regions=np.zeros(mesh.n_faces, np.int16),
        region_names=("chin",),
    )
    out = ground(Strands.from_list([poly[::-1]]), labelled, G)
    assert out.region_names == ["beard"] and out.grounded.all()


def test_widths_taper_from_each_regions_root_diameter_to_the_tip():
    from strandcap.core import region_code
    from strandcap.stages.grounding import WidthConfig, taper_widths, taper_widths_reference

    line = np.c_[np.zeros(11), np.linspace(0.0, 5.0, 11), np.zeros(11)]
    bent = np.r_[line[:6], line[5] + np.c_[np.linspace(0.5, 2.5, 5), np.zeros(5), np.zeros(5)]]
    s = Strands.from_list([line, bent, line])
    s.region[:] = [region_code("eyebrow"), region_code("eyelash"), region_code("unknown")]
    s.grounded[:] = [True, True, False]
    w = taper_widths(s).widths
    np.testing.assert_allclose(w[:11], 0.075 * np.linspace(1.0, 0.3, 11), rtol=1e-6)  # linear in arc
    assert w[11] == pytest.approx(0.1) and w[s.offsets[2] - 1] == pytest.approx(0.03)
    np.testing.assert_allclose(w[s.offsets[2] :], 0.09, rtol=1e-6)  # no root known: no taper
    np.testing.assert_allclose(w, taper_widths_reference(s), rtol=1e-6)
    assert taper_widths(s, WidthConfig(enabled=False)).widths is None
    cfg = WidthConfig(eyebrow_mm=0.05, tip_share=1.0)
    np.testing.assert_allclose(taper_widths(s, cfg).widths[:11], 0.05, rtol=1e-6)
