"""Stage II.3 TipLink: a strand split in three is stitched back into one; crossings are not."""

from dataclasses import replace

import numpy as np
import pytest

from strandcap.core import Strands
from strandcap.stages.tracing.stitching import StitchConfig, stitch


def curve(n=90):
    t = np.linspace(0, 1, n)
    return np.stack([10 * t, 2 * np.sin(2 * t), 0 * t], 1)


def test_strand_split_in_three_is_stitched_back():
    c = curve()
    # three pieces with small gaps, one reversed, shuffled order
    parts = [c[60:], c[:28][::-1], c[31:57]]
    s = stitch(Strands.from_list(parts))
    assert s.n_strands == 1
    full = Strands.from_list([c]).arc_lengths()[0]
    assert s.arc_lengths()[0] == pytest.approx(full, rel=0.05)
    # the result runs monotonically along x (no zigzag back)
    x = s.strand(0)[:, 0]
    assert np.all(np.diff(x) > 0) or np.all(np.diff(x) < 0)


def test_crossing_strands_are_not_linked():
    a = np.c_[np.linspace(-3, -0.3, 20), np.zeros(20), np.zeros(20)]
    b = np.c_[np.zeros(20), np.linspace(0.3, 3, 20), np.zeros(20)]  # perpendicular, near a's end
    s = stitch(Strands.from_list([a, b]))
    assert s.n_strands == 2


def test_one_to_one_matching_links_the_best_continuation():
    a = np.c_[np.linspace(-3, 0, 20), np.zeros(20), np.zeros(20)]
    straight = np.c_[np.linspace(0.4, 3, 20), np.zeros(20), np.zeros(20)]
    bent = np.c_[np.linspace(0.4, 3, 20), np.linspace(0.1, 1.2, 20), np.zeros(20)]
    s = stitch(Strands.from_list([a, bent, straight]), StitchConfig(angle_deg=40))
    assert s.n_strands == 2
    longest = s[np.argmax(s.arc_lengths())].strand(0)
    assert np.abs(longest[:, 1]).max() < 1e-6  # a joined the straight continuation


def test_tip_link_prefers_the_collinear_end_over_a_nearer_neighbour_beside_it():
    """Across a hair's 1 mm gap, its own continuation lies on the tangent line; a parallel
    neighbour's end 0.15 mm aside but 0.9 mm away is nearer. Score without the lateral term:
    0.912 / 3 = 0.304 against 1 / 3 = 0.333, so the neighbour wins; with it (0.1 mm) the
    neighbour pays 0.15 / 0.1 = 1.5 more and the collinear end wins."""
    from strandcap.stages.tracing.stitching import tip_link_round

    hair = np.c_[np.linspace(-3, 0, 11), np.zeros(11), np.zeros(11)]
    own = np.c_[np.linspace(1.0, 4.0, 11), np.zeros(11), np.zeros(11)]
    beside = np.c_[np.linspace(0.9, 3.9, 11), np.full(11, 0.15), np.zeros(11)]
    s = Strands.from_list([hair, beside, own])
    for lateral_mm, partner_y in ((0.0, 0.15), (0.1, 0.0)):
        out, links = tip_link_round(s, StitchConfig(link_mm=3.0, link_lateral_mm=lateral_mm))
        assert links == 1 and out.n_strands == 2
        joined = out[np.argmax(out.arc_lengths())].strand(0)
        assert joined[:, 0].min() == pytest.approx(-3.0)  # the hair, joined to ...
        assert np.abs(joined[:, 1]).max() == pytest.approx(partner_y)  # ... the end the score picks


def test_the_hand_over_test_leaves_two_hairs_end_to_end_unjoined_and_still_bridges_gaps():
    """Hair A ends at x = 0; hair B starts 1 mm on and 0.3 mm aside: nothing runs on along
    either end's line, so with the hand-over test (0.2 mm) they stay two strands (without it
    TipLink joins them). A third strand running on along A's line past its end (A's own hair
    goes on, traced by someone else) makes the same link a change of hairs mid-way, which the
    test leaves to TipLink; so is a collinear gap (0 mm aside) of one hair."""
    from strandcap.stages.tracing.stitching import tip_link_round

    a = np.c_[np.linspace(-3, 0, 11), np.zeros(11), np.zeros(11)]
    b = np.c_[np.linspace(1.0, 4.0, 11), np.full(11, 0.3), np.zeros(11)]
    on = StitchConfig(link_mm=3.0, handover_lateral_mm=0.2)
    off = StitchConfig(link_mm=3.0)
    assert tip_link_round(Strands.from_list([a, b]), off)[1] == 1
    assert tip_link_round(Strands.from_list([a, b]), on)[1] == 0
    # A's line goes on past its end: a strand 0.05 mm beside it from x = -1 to 2 mm (its ends
    # face away from A's and B's, so it links to neither)
    third = np.c_[np.linspace(-1.0, 2.0, 11), np.full(11, 0.05), np.full(11, 0.05)]
    out, links = tip_link_round(Strands.from_list([a, b, third]), on)
    assert links == 1 and out.n_strands == 2
    joined = out[np.argmax(out.arc_lengths())].strand(0)
    assert joined[:, 0].min() == pytest.approx(-3.0) and joined[:, 0].max() == pytest.approx(4.0)
    # a collinear gap is no hand-over, whatever runs beside it
    gap = np.c_[np.linspace(1.0, 4.0, 11), np.zeros(11), np.zeros(11)]
    assert tip_link_round(Strands.from_list([a, gap]), on)[1] == 1


def test_tip_link_joins_a_sharp_corner_only_across_a_short_gap():
    """A hair turns by 50 deg: its first piece ends at the origin along +x, the second starts
    0.5 mm on, half-way round the turn (the gap's chord at 25 deg to each tangent), and runs
    along the turned direction. 50 deg is past ``angle_deg`` (30): only the corner allowance
    (60 deg across at most 1 mm) joins them, and not when the same bend spans a 2 mm gap."""
    from strandcap.stages.tracing.stitching import tip_link_round

    turn = np.radians(50.0)
    first = np.c_[np.linspace(-3, 0, 11), np.zeros(11), np.zeros(11)]
    chord = np.array([np.cos(turn / 2), np.sin(turn / 2), 0.0])
    heading = np.array([np.cos(turn), np.sin(turn), 0.0])
    corner = StitchConfig(link_mm=3.0, corner_deg=60.0, corner_mm=1.0)
    for gap_mm, links_made in ((0.5, 1), (2.0, 0)):
        second = gap_mm * chord + np.linspace(0, 3, 11)[:, None] * heading
        s = Strands.from_list([first, second])
        assert tip_link_round(s, StitchConfig(link_mm=3.0))[1] == 0  # 50 deg > 30 deg
        out, links = tip_link_round(s, corner)
        assert links == links_made and out.n_strands == 2 - links_made
        if links_made:
            assert out.arc_lengths()[0] == pytest.approx(3.0 + gap_mm + 3.0, rel=0.02)


def test_enclosed_prune_drops_a_strand_lying_on_a_longer_one():
    from strandcap.stages.tracing.stitching import enclosed_prune

    long = np.c_[np.linspace(0, 10, 34), np.zeros(34), np.zeros(34)]
    inside = np.c_[np.linspace(3, 6, 11), np.full(11, 0.05), np.zeros(11)]
    crossing = np.c_[np.full(11, 5.0), np.linspace(-1.5, 1.5, 11), np.zeros(11)]
    apart = np.c_[np.linspace(3, 6, 11), np.full(11, 0.5), np.zeros(11)]
    s, dropped = enclosed_prune(Strands.from_list([long, inside, crossing, apart]), StitchConfig())
    assert dropped == 1 and s.n_strands == 3
    kept_y = sorted(float(np.abs(p[:, 1]).max()) for p in s)
    assert kept_y == pytest.approx([0.0, 0.5, 1.5])


def test_overlap_merge_fuses_strands_that_trace_the_same_hair():
    from strandcap.stages.tracing.stitching import overlap_merge

    c = curve(100)
    a = c[:60]  # 0 .. 59
    b = c[45:] + [0, 0.03, 0]  # overlaps a over 15 points, slightly offset
    s, merges = overlap_merge(Strands.from_list([b[::-1], a]), StitchConfig())
    assert merges == 1 and s.n_strands == 1
    full = Strands.from_list([c]).arc_lengths()[0]
    assert s.arc_lengths()[0] == pytest.approx(full, rel=0.05)
    x = s.strand(0)[:, 0]
    assert np.all(np.diff(x) > 0) or np.all(np.diff(x) < 0)


def test_cone_candidates_match_all_pairs_then_tests():
    from strandcap.stages.tracing.stitching import link_candidates, link_candidates_reference

    rng = np.random.default_rng(3)
    pos = rng.uniform(0, 6, (3000, 3))
    out = rng.normal(size=(3000, 3))
    out /= np.linalg.norm(out, axis=1, keepdims=True)
    pos[:50] = pos[50:100]  # coincident ends pass every test
    for angle in (30.0, 40.0, 75.0):  # narrow cones (shifted ball) and wide ones (plain ball)
        ref = set(zip(*(x.tolist() for x in link_candidates_reference(pos, out, 1.5, angle)), strict=True))
        got = link_candidates(pos, out, 1.5, angle, chunk=256)
        assert np.all(got[0] < got[1])
        assert set(zip(got[0].tolist(), got[1].tolist(), strict=True)) == ref
        assert len(ref) > 50


@pytest.mark.parametrize("crowded", [False, True])
def test_compiled_overlap_runs_match_the_numpy_reference(crowded, monkeypatch):
    from strandcap.stages.tracing import stitching
    from strandcap.stages.tracing.stitching import _overlap_runs, _overlap_runs_reference

    # both grids: reach-sized cells (sparse sets) and half-reach cells searched in shells
    monkeypatch.setattr(stitching, "_crowded", lambda grid, n: crowded)

    rng = np.random.default_rng(3)
    polys = []
    for _ in range(40):  # overlapping wavy pieces of a few parallel hairs, some reversed
        lane, t0 = rng.integers(0, 4), rng.uniform(0, 6)
        t = np.arange(t0, t0 + rng.uniform(0.5, 5), 0.3)
        p = np.stack([t, 0.1 * lane + 0.05 * np.sin(t + lane), 0.02 * rng.normal(size=len(t))], 1)
        polys.append(p[::-1] if rng.random() < 0.5 else p)
    s = Strands.from_list(polys)
    for k in (12, 4, s.n_points):  # the default, a tight cap, every point within reach
        cfg = StitchConfig(overlap_neighbours=k)
        fast, ref = _overlap_runs(s, cfg), _overlap_runs_reference(s, cfg)
        assert len(ref["short"]) > 20
        for key in ref:
            np.testing.assert_array_equal(fast[key], ref[key], err_msg=f"{key}, k={k}")


def test_smoothing_step_straightens_a_jittered_strand_and_keeps_its_attributes():
    from strandcap.stages.tracing import SmoothConfig, smooth_strands

    rng = np.random.default_rng(0)
    c = curve(35)  # points 0.3 mm apart, as traced
    noisy = c + np.c_[0 * c[:, 0], rng.normal(0, 0.08, (len(c), 2))]
    s = Strands.from_list([noisy], widths=np.linspace(0.1, 0.03, len(c)).astype(np.float32))
    assert smooth_strands(s, SmoothConfig(), 0.3) is s  # off by default
    out = smooth_strands(s, SmoothConfig(sigma_mm=0.5), 0.3)
    assert out.n_strands == 1 and out.widths is not None and len(out.widths) == out.n_points
    assert out.widths[0] == pytest.approx(0.1) and out.widths[-1] == pytest.approx(0.03)
    np.testing.assert_allclose(out.points[[0, -1]], noisy[[0, -1]], atol=1e-5)  # ends stay
    # the jitter is mostly gone: the smoothed strand lies nearer the clean curve
    ref = Strands.from_list([c]).resample(spacing=0.02).points

    def off_curve(p):
        return np.median(np.linalg.norm(p[:, None] - ref[None], axis=2).min(1))

    assert off_curve(out.points) < 0.6 * off_curve(noisy)
    with pytest.raises(ValueError, match="sigma_mm"):
        smooth_strands(s, SmoothConfig(sigma_mm=-1.0), 0.3)


def _line(start, end, spacing=0.1):
    start, end = np.asarray(start, float), np.asarray(end, float)
    n = int(round(np.linalg.norm(end - start) / spacing)) + 1
    return start + np.linspace(0, 1, n)[:, None] * (end - start)


def test_junction_cleanup_gives_a_hair_back_the_piece_a_crossing_path_took():
    """Hair H runs straight along x from 0 to 10; hair K meets it at x = 5 from 35 deg below.
    The tracer made strand A = K's stretch, then (turning 35 deg) H's second half, and strand
    B = H's first half ending at the junction. Clean-up hands H's second half to B."""
    from strandcap.stages.tracing.stitching import junction_cleanup

    k_start = np.array([5.0, 0.0, 0.0]) - 5.0 * np.array([np.cos(np.radians(35)), np.sin(np.radians(35)), 0])
    a = np.concatenate([_line(k_start, [5, 0, 0]), _line([5, 0, 0], [10, 0, 0])[1:]])
    b = _line([0, 0.02, 0], [4.9, 0.02, 0])
    s, n = junction_cleanup(Strands.from_list([a, b]), StitchConfig())
    assert n == 1 and s.n_strands == 2
    lengths = s.arc_lengths()
    h = s[int(np.argmax(np.abs([p[-1, 0] - p[0, 0] for p in s])))].strand(0)
    assert np.abs(h[:, 1]).max() < 0.03  # one straight strand along H, 0 to 10
    assert abs(h[:, 0].max() - 10) < 1e-6 and abs(h[:, 0].min()) < 1e-6
    assert sorted(lengths) == pytest.approx([5.0, 10.0], abs=0.05)  # K's stretch ends at the junction


def test_junction_cleanup_leaves_a_straight_strand_and_a_crossing_end_alone():
    """B ends on the middle of a straight strand A at 35 deg: A does not kink there, and B turning
    into A would bend more than junction_angle_deg, so nothing is re-paired."""
    from strandcap.stages.tracing.stitching import junction_cleanup

    a = _line([0, 0, 0], [10, 0, 0])
    b_start = np.array([5.0, 0.0, 0.0]) - 4.0 * np.array([np.cos(np.radians(35)), np.sin(np.radians(35)), 0])
    b = _line(b_start, [4.95, -0.02, 0])
    s, n = junction_cleanup(Strands.from_list([a, b]), StitchConfig())
    assert n == 0 and s.n_strands == 2
    s, n = junction_cleanup(Strands.from_list([a, b]), StitchConfig(junction_mm=0.0))
    assert n == 0


def test_junction_cleanup_reaches_a_kink_ahead_of_an_end_that_stops_short():
    """As above, but B (H's first half) stops 1.5 mm short of the junction, pointing at it:
    outside the 0.3 mm ball, so only the look ahead along B's line re-pairs; not when the
    junction lies 0.4 mm beside that line."""
    from strandcap.stages.tracing.stitching import junction_cleanup

    k_start = np.array([5.0, 0.0, 0.0]) - 5.0 * np.array([np.cos(np.radians(20)), np.sin(np.radians(20)), 0])
    a = np.concatenate([_line(k_start, [5, 0, 0]), _line([5, 0, 0], [10, 0, 0])[1:]])
    b = _line([0, 0.05, 0], [3.5, 0.05, 0])
    s, n = junction_cleanup(Strands.from_list([a, b]), StitchConfig())
    assert n == 0
    s, n = junction_cleanup(Strands.from_list([a, b]), StitchConfig(junction_ahead_mm=2.5))
    assert n == 1 and s.n_strands == 2
    h = s[int(np.argmax([p[:, 0].max() - p[:, 0].min() for p in s]))].strand(0)
    assert abs(h[:, 0].min()) < 1e-6 and abs(h[:, 0].max() - 10) < 1e-6  # B runs on to H's tip
    assert np.abs(h[:, 1]).max() < 0.06
    assert sorted(s.arc_lengths()) == pytest.approx([5.0, 10.0], abs=0.06)
    beside = _line([0, 0.4, 0], [3.5, 0.4, 0])
    _, n = junction_cleanup(Strands.from_list([a, beside]), StitchConfig(junction_ahead_mm=2.5))
    assert n == 0
    _, n = junction_cleanup(Strands.from_list([a, b]), StitchConfig(junction_ahead_mm=1.0))
    assert n == 0  # the junction is 1.5 mm ahead


def _corner_with_hook(stub_len=1.0, hook=0.2, bend_deg=50.0):
    """A hair goes down -z for ``stub_len`` mm to a corner at the origin, then on for 3 mm
    along a direction ``bend_deg`` away: the stub B ends at the corner; strand A traced the
    rest from its far end and overshot the corner by ``hook`` mm."""
    u = np.array([0.0, -np.sin(np.radians(bend_deg)), -np.cos(np.radians(bend_deg))])
    b = _line([0, 0, stub_len], [0, 0, 0])
    a = np.concatenate([_line(-hook * u, [0, 0, 0]), _line([0, 0, 0], 3.0 * u)[1:]])
    return a, b, u


def test_hook_join_gives_a_stub_the_strand_that_overshot_its_corner():
    """B's end lies on A 0.2 mm from A's end, where B turns 50 deg into A's long piece and 130
    deg into the hook: one strand from B's far end to A's far end, without the hook. TipLink
    alone cannot join them (the ends lie side by side), nor can junction clean-up (the corner
    is within its margin of A's end)."""
    from strandcap.stages.tracing.stitching import hook_join

    a, b, u = _corner_with_hook()
    cfg = StitchConfig(junction_mm=0.2, corner_deg=60.0, corner_mm=0.5, hook_mm=0.3, hook_stub_mm=1.5)
    s = Strands.from_list([a, b])
    assert stitch(s, replace(cfg, hook_mm=0.0)).n_strands == 2
    joined, n = hook_join(s, cfg)
    assert n == 1 and joined.n_strands == 1
    p = joined.strand(0)
    ends = sorted([p[0], p[-1]], key=lambda x: x[2])
    assert np.allclose(ends[1], [0, 0, 1.0], atol=1e-6) and np.allclose(ends[0], 3.0 * u, atol=1e-6)
    assert np.min(np.linalg.norm(p - (-0.2 * u), axis=1)) > 0.05  # the hook is gone
    assert joined.arc_lengths()[0] == pytest.approx(4.0, abs=0.02)
    assert stitch(s, cfg).n_strands == 1


def test_hook_join_leaves_long_strands_straight_runs_and_far_corners_alone():
    from strandcap.stages.tracing.stitching import hook_join

    cfg = StitchConfig(junction_mm=0.2, hook_mm=0.3, hook_stub_mm=1.5)
    a, b, _ = _corner_with_hook(stub_len=2.0)  # B is no stub
    assert hook_join(Strands.from_list([a, b]), cfg)[1] == 0
    assert hook_join(Strands.from_list([a, b]), replace(cfg, hook_stub_mm=0.0))[1] == 1  # any length
    a, b, _ = _corner_with_hook(hook=0.6)  # the corner lies 0.6 mm in from A's end
    assert hook_join(Strands.from_list([a, b]), cfg)[1] == 0
    a, b, _ = _corner_with_hook(bend_deg=75.0)  # sharper than hook_angle_deg
    assert hook_join(Strands.from_list([a, b]), cfg)[1] == 0
    a, b, _ = _corner_with_hook()
    assert hook_join(Strands.from_list([a, b]), replace(cfg, hook_mm=0.0))[1] == 0
    beside = b + [0.1, 0.0, 0.0]  # B's end 0.1 mm beside the corner: within 0.2 mm, not 0.05
    assert hook_join(Strands.from_list([a, beside]), cfg)[1] == 1
    assert hook_join(Strands.from_list([a, beside]), replace(cfg, hook_ball_mm=0.05))[1] == 0


def test_junction_candidates_match_all_pairs():
    from strandcap.stages.tracing.stitching import junction_candidates, junction_candidates_reference

    rng = np.random.default_rng(5)
    pos = rng.uniform(0, 4, (400, 3))
    points = rng.uniform(0, 4, (3000, 3))
    points[:20] = pos[:20]  # coincident points count
    got = junction_candidates(pos, points, 0.3)
    ref = junction_candidates_reference(pos, points, 0.3)
    assert len(ref[0]) > 100
    pairs = [set(zip(*(x.tolist() for x in found), strict=True)) for found in (got, ref)]
    assert pairs[0] == pairs[1]


def test_junction_candidates_ahead_match_all_pairs():
    from strandcap.stages.tracing.stitching import (
        junction_candidates_ahead,
        junction_candidates_ahead_reference,
    )

    rng = np.random.default_rng(6)
    pos = rng.uniform(0, 4, (300, 3))
    out = rng.normal(size=(300, 3))
    out /= np.linalg.norm(out, axis=1, keepdims=True)
    points = rng.uniform(0, 4, (20000, 3))
    points[:10] = pos[:10] + 1.7 * out[:10]  # on the line, inside the reach
    points[10:20] = pos[10:20] + 2.6 * out[10:20]  # on the line, past it
    for lateral in (0.1, 0.25):
        got = junction_candidates_ahead(pos, out, points, 0.3, 2.5, lateral)
        ref = junction_candidates_ahead_reference(pos, out, points, 0.3, 2.5, lateral)
        assert len(ref[0]) > 1000
        assert np.array_equal(got[0], ref[0]) and np.array_equal(got[1], ref[1])  # sorted alike
        found = set(zip(*(x.tolist() for x in got), strict=True))
        assert {(i, i) for i in range(10)} <= found and not {(i, i) for i in range(10, 20)} & found


def _straightness(p):
    """Largest distance of a polyline's points from the chord through its ends (mm)."""
    d = (p[-1] - p[0]) / np.linalg.norm(p[-1] - p[0])
    r = p - p[0]
    return float(np.linalg.norm(r - np.outer(r @ d, d), axis=1).max())


def test_crossing_swap_undoes_paths_that_changed_hairs_at_a_shallow_crossing():
    """Hairs H (along x) and K (20 deg to it) cross at x = 5. The tracer made A = H's first half
    then K's second half, and B = K's first half then H's second half: both kink by 20 deg
    where they touch, neither ends there. The swap gives back the two straight hairs."""
    from strandcap.stages.tracing.stitching import crossing_swap

    c = np.array([5.0, 0.0, 0.0])
    k = np.array([np.cos(np.radians(20)), np.sin(np.radians(20)), 0.0])
    h_in, h_out = _line([0, 0, 0], c), _line(c, [10, 0, 0])[1:]
    k_in, k_out = _line(c - 5 * k, c), _line(c, c + 5 * k)[1:]
    a, b = np.concatenate([h_in, k_out]), np.concatenate([k_in, h_out])
    s, n, _ = crossing_swap(Strands.from_list([a, b]), StitchConfig())
    assert n == 1 and s.n_strands == 2
    assert max(_straightness(p) for p in s) < 1e-6
    assert sorted(s.arc_lengths()) == pytest.approx([10.0, 10.0], abs=1e-6)
    # the two hairs traced right are left alone, and 0 turns the swap off
    right = Strands.from_list([np.concatenate([h_in, h_out]), np.concatenate([k_in, k_out])])
    assert crossing_swap(right, StitchConfig())[1] == 0
    assert crossing_swap(Strands.from_list([a, b]), StitchConfig(swap_mm=0.0))[1] == 0


def test_crossing_swap_keeps_curved_hairs_that_touch_tangentially_on_their_own_curves():
    """Two arcs of radius 8 mm, one bending up and one down, touch tangentially at the origin
    (eyelashes do). Paths that swapped hairs there make two S-shapes with no kink at the
    contact: only the turning tells them apart. The swap gives back the two arcs; B runs the
    other way, as undirected strands may."""
    from strandcap.stages.tracing.stitching import crossing_swap

    radius = 8.0
    t = np.linspace(-0.6, 0.6, 97)  # 4.8 mm either side of the contact, 0.1 mm apart
    up = np.c_[radius * np.sin(t), radius * (1 - np.cos(t)), 0 * t]
    down = up * np.array([1.0, -1.0, 1.0])
    mid = len(t) // 2
    a = np.concatenate([up[: mid + 1], down[mid + 1 :]])
    b = np.concatenate([down[:mid], up[mid:]])[::-1]
    s, n, _ = crossing_swap(Strands.from_list([a, b]), StitchConfig())
    assert n == 1
    for p in s:  # each strand is one arc: y keeps one sign
        assert np.all(p[:, 1] >= -1e-9) or np.all(p[:, 1] <= 1e-9)
    assert sorted(s.arc_lengths()) == pytest.approx(sorted(Strands.from_list([up, down]).arc_lengths()))
    assert crossing_swap(Strands.from_list([up, down]), StitchConfig())[1] == 0


def test_swap_candidates_match_all_pairs():
    from strandcap.stages.tracing.stitching import swap_candidates, swap_candidates_reference

    rng = np.random.default_rng(7)
    points = rng.uniform(0, 3, (2500, 3))
    strand_id = np.sort(rng.integers(0, 60, len(points)))
    got = swap_candidates(points, strand_id, 0.15)
    ref = swap_candidates_reference(points, strand_id, 0.15)
    assert len(ref[0]) > 100
    pairs = [set(zip(*(x.tolist() for x in found), strict=True)) for found in (got, ref)]
    assert pairs[0] == pairs[1]


def test_drop_isolated_removes_a_stray_short_trace_and_keeps_hair_fragments():
    from strandcap.stages.tracing.stitching import drop_isolated

    hair = _line([0, 0, 0], [10, 0, 0])
    fragment = _line([3, 0.5, 0], [3.6, 0.5, 0])  # short, beside the hair
    stray = _line([20, 5, 0], [20.6, 5, 0])  # short, far from every strand
    long_far = _line([40, 0, 0], [45, 0, 0])  # far but long: a hair of its own
    cfg = StitchConfig(isolated_length_mm=1.0, isolated_mm=1.0)
    s, n = drop_isolated(Strands.from_list([hair, fragment, stray, long_far]), cfg)
    assert n == 1 and s.n_strands == 3
    assert all(np.linalg.norm(p - stray[0], axis=1).min() > 5 for p in s)
    assert drop_isolated(Strands.from_list([hair, stray]), StitchConfig())[1] == 0  # off by default


def test_swap_candidates_of_some_rows_are_the_pairs_that_touch_them():
    from strandcap.stages.tracing.stitching import swap_candidates, swap_candidates_reference

    rng = np.random.default_rng(8)
    points = rng.uniform(0, 3, (2000, 3))
    strand_id = np.sort(rng.integers(0, 50, len(points)))
    rows = np.flatnonzero(np.isin(strand_id, [3, 17, 40]))
    got = set(zip(*(x.tolist() for x in swap_candidates(points, strand_id, 0.15, rows)), strict=True))
    near = set(rows.tolist())
    every = swap_candidates_reference(points, strand_id, 0.15)
    ref = {(a, b) for a, b in zip(*(x.tolist() for x in every), strict=True) if a in near or b in near}
    assert len(ref) > 10 and got == ref


def test_enclosed_means_within_enclosed_mm_of_the_longer_strands_segments():
    """A strand is enclosed by its distance to the longer strand's polyline, in closed form:
    0.1 mm beside it (under enclosed_mm = 0.15) it is pruned, 0.2 mm beside it it is kept, though
    each of its points lies within 0.23 mm of a vertex, inside the search reach of 0.3 mm."""
    from strandcap.stages.tracing.stitching import enclosed_prune

    x = np.arange(0, 10.01, 0.3)
    hair = np.c_[x, np.zeros_like(x), np.zeros_like(x)]
    xn = np.arange(3.1, 6.2, 0.3)  # 0.1 mm along from the hair's vertices
    for offset, dropped in ((0.1, 1), (0.2, 0)):
        beside = np.c_[xn, np.full_like(xn, offset), np.zeros_like(xn)]
        s, n = enclosed_prune(Strands.from_list([hair, beside]), StitchConfig(enclosed_mm=0.15))
        assert n == dropped and s.n_strands == 2 - dropped
