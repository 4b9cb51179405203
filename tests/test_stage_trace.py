"""Stage II.2 tracing: crossings survive, duplicates collapse, the ablation loses crossings."""

import dataclasses

import numpy as np
import pytest

from strandcap.stages.tracing.euler import TRACE_PRESETS, TraceConfig, trace
from strandcap.stages.tracing.filtering import OrientedPoints


def line_points(start, direction, length, spacing=0.1, noise=0.0, opacity=0.9, rng=None):
    d = np.asarray(direction, np.float64)
    d /= np.linalg.norm(d)
    t = np.arange(0, length + 1e-9, spacing)[:, None]
    p = np.asarray(start, np.float64) + t * d
    if noise:
        p = p + rng.normal(0, noise, p.shape)
    return p, np.tile(d, (len(p), 1)), np.full(len(p), opacity)


def oriented(*lines):
    p, d, a = (np.concatenate(x) for x in zip(*lines, strict=True))
    return OrientedPoints(p, d, a, np.arange(len(p)))


def test_a_straight_line_traces_into_one_strand_of_its_length():
    op = oriented(line_points([0, 0, 0], [0, 0, 1], 8.0))
    s = trace(op)
    assert s.n_strands == 1
    assert s.arc_lengths()[0] == pytest.approx(8.0, abs=0.35)
    # vertices lie on the line
    np.testing.assert_allclose(s.points[:, :2], 0, atol=1e-6)


def test_two_crossing_strands_both_survive():
    rng = np.random.default_rng(0)
    a = line_points([-4, 0, 0], [1, 0, 0], 8.0, noise=0.01, rng=rng)
    b = line_points([0, -4, 0], [0, 1, 0], 8.0, noise=0.01, rng=rng, opacity=0.8)
    s = trace(oriented(a, b))
    long = s[s.arc_lengths() > 3.0]
    assert long.n_strands == 2
    dirs = np.abs(long.tips - long.roots)
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    assert sorted(np.argmax(dirs, 1).tolist()) == [0, 1]
    # both cross the middle completely
    assert np.all(long.arc_lengths() > 7.0)


def test_without_crossing_awareness_the_crossing_strand_is_cut():
    rng = np.random.default_rng(0)
    a = line_points([-4, 0, 0], [1, 0, 0], 8.0, noise=0.01, rng=rng)
    b = line_points([0, -4, 0], [0, 1, 0], 8.0, noise=0.01, rng=rng, opacity=0.8)
    # a suppression cylinder wider than the neighbour reach makes the difference visible;
    # without bridging, which would carry the cut strand over the hole (next assertion)
    aware = trace(oriented(a, b), TraceConfig(cylinder_mm=0.4, bridge_mm=0.0))
    plain = trace(oriented(a, b), TraceConfig(cylinder_mm=0.4, crossing_aware=False, bridge_mm=0.0))
    assert np.sum(aware.arc_lengths() > 7.0) == 2
    # the weaker strand loses its points inside the first strand's cylinder and breaks
    assert np.sum(plain.arc_lengths() > 7.0) == 1 and plain.n_strands >= 3
    bridged = trace(oriented(a, b), TraceConfig(cylinder_mm=0.4, crossing_aware=False, bridge_mm=1.0))
    assert np.sum(bridged.arc_lengths() > 7.0) == 2


def test_parallel_duplicates_collapse_to_one_strand():
    rng = np.random.default_rng(1)
    main = line_points([0, 0, 0], [0, 0, 1], 6.0, noise=0.01, rng=rng, opacity=0.9)
    dup = line_points([0.06, 0, 0], [0, 0, 1], 6.0, noise=0.01, rng=rng, opacity=0.3)
    s = trace(oriented(main, dup))
    assert s.n_strands == 1
    # the opacity-weighted path sits near the opaque strand
    assert np.abs(s.points[:, 0]).mean() < 0.03


def test_curved_strand_is_followed():
    t = np.linspace(0, np.pi / 2, 400)
    p = np.stack([5 * np.cos(t), 5 * np.sin(t), 0 * t], 1)
    d = np.stack([-np.sin(t), np.cos(t), 0 * t], 1)
    s = trace(OrientedPoints(p, d, np.full(len(p), 0.9), np.arange(len(p))))
    assert s.n_strands == 1
    r = np.linalg.norm(s.points[:, :2], axis=1)
    np.testing.assert_allclose(r, 5.0, atol=0.05)
    assert s.arc_lengths()[0] == pytest.approx(5 * np.pi / 2, abs=0.5)


def test_presets_exist_for_every_region():
    assert {"eyebrow", "eyelash", "beard", "mustache", "stubble"} <= set(TRACE_PRESETS)
    assert TRACE_PRESETS["eyelash"].step_mm == pytest.approx(0.1)
    assert TRACE_PRESETS["beard"].step_mm == pytest.approx(0.3)


def polyline_points(corners, spacing=0.1, opacity=0.9):
    """Oriented points every ``spacing`` mm along the polyline through ``corners``."""
    ps, ds = [], []
    for a, b in zip(corners[:-1], corners[1:], strict=True):
        a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
        d = (b - a) / np.linalg.norm(b - a)
        t = np.arange(0, np.linalg.norm(b - a), spacing)[:, None]
        ps.append(a + t * d)
        ds.append(np.tile(d, (len(t), 1)))
    p = np.concatenate(ps)
    return p, np.concatenate(ds), np.full(len(p), opacity)


def test_a_bridge_over_a_stretch_an_earlier_strand_emptied_does_not_run_along_that_strand():
    # A (traced first) suppresses B's points where B runs 0.08 mm beside it (x in 3..6), inside
    # A's 0.12 mm cylinder. Bridging through the consumed points, B's path is drawn onto A's
    # (their mean, past B's bend): without the retrace test B came out whole but stacked on A
    # over the emptied stretch; with it B ends where it meets A's path, in two clean pieces.
    # Lateral weighting as in the presets.
    a = line_points([0, 0, 0], [1, 0, 0], 10.0, opacity=0.95)
    b = polyline_points([(0, 0.5, 0), (3, 0.08, 0), (6, 0.08, 0), (9, 0.5, 0)], opacity=0.6)
    op = oriented(a, b)
    cfg = TraceConfig(bridge_mm=5.0, lateral_sigma_mm=0.05)
    broken = trace(op, dataclasses.replace(cfg, bridge_mm=0.0))
    assert broken[broken.arc_lengths() > 1.0].n_strands == 3  # B in two pieces
    stacked = trace(op, dataclasses.replace(cfg, retrace_mm=0.0))
    assert stacked.n_strands == 2
    b_strand = stacked.strand(int(np.argmin(stacked.arc_lengths())))
    middle = b_strand[(b_strand[:, 0] > 3.5) & (b_strand[:, 0] < 5.5)]
    assert len(middle) and np.abs(middle[:, 1]).max() < 0.03  # on A's path, not B's hair
    fixed = trace(op, cfg)
    pieces = [fixed.strand(k) for k in range(fixed.n_strands) if fixed.arc_lengths()[k] < 9.0]
    assert len(pieces) == 2
    for p in pieces:
        assert np.abs(p[:, 1]).min() > 0.03  # nowhere on A's path


def test_a_path_does_not_bridge_along_a_hair_another_strand_traced():
    # one hair, plus a needle every 1 mm 0.08 mm to alternate sides of it (stage I's scatter
    # across a hair), outside the 0.06 mm cylinder: the strand traced first leaves those alive.
    # A path seeded on one finds no alive point ahead, bridges through the consumed centreline
    # and meets the next stray needle: before the retrace test that made a second strand along
    # the whole hair.
    a = line_points([0, 0, 0], [1, 0, 0], 10.0, opacity=0.95)
    x = np.arange(0.5, 10.0, 1.0)
    stray = np.stack([x, 0.08 * (-1.0) ** np.arange(len(x)), 0 * x], 1)
    op = oriented(a, (stray, np.tile([1.0, 0.0, 0.0], (len(x), 1)), np.full(len(x), 0.3)))
    cfg = TraceConfig(cylinder_mm=0.06, lateral_sigma_mm=0.05, bridge_mm=10.0)
    old = trace(op, dataclasses.replace(cfg, retrace_mm=0.0))
    assert old.n_strands == 2 and old.arc_lengths().min() > 8.0  # the hair twice
    new = trace(op, cfg)
    assert new.n_strands == 1
    assert new.arc_lengths()[0] == pytest.approx(10.0, abs=0.4)


def test_a_bridge_that_finds_no_alive_support_is_dropped():
    # B ends inside A's emptied stretch: bridging must not append A's remaining length to B
    a = line_points([0, 0, 0], [1, 0, 0], 10.0, opacity=0.95)
    b = polyline_points([(0, 0.5, 0), (3, 0.04, 0), (6, 0.04, 0)], opacity=0.6)
    s = trace(oriented(a, b), TraceConfig(bridge_mm=20.0))
    short = s[np.argsort(s.arc_lengths())[:1]]
    assert short.points[:, 0].max() < 3.6
    assert s.arc_lengths().max() == pytest.approx(10.0, abs=0.4)


def test_lateral_weighting_keeps_a_path_on_its_own_hair():
    # two hairs 0.15 mm apart, both inside the 0.2 mm neighbour radius
    a = line_points([0, 0, 0], [1, 0, 0], 8.0, opacity=0.9)
    b = line_points([0, 0.15, 0], [1, 0, 0], 8.0, opacity=0.85)
    op = oriented(a, b)
    base = TraceConfig(radius_mm=0.2, cylinder_mm=0.06)
    plain = trace(op, base)
    lateral = trace(op, TraceConfig(radius_mm=0.2, cylinder_mm=0.06, lateral_sigma_mm=0.05))
    first = lateral[[0]]  # the most opaque seed's strand, on hair a
    assert np.abs(first.points[:, 1]).max() < 0.02
    assert np.abs(plain[[0]].points[:, 1]).max() > 0.04  # eq. 8's plain mean drifts between them
    assert lateral[lateral.arc_lengths() > 6.0].n_strands == 2


def test_angular_weighting_keeps_a_path_on_its_hair_through_a_shallow_crossing():
    # two hairs crossing at 16 deg, inside the 25 deg neighbour cone, equally opaque
    a = line_points([-4, 0, 0], [1, 0, 0], 8.0, opacity=0.9)
    b = line_points(
        [-4 * np.cos(np.radians(16)), -4 * np.sin(np.radians(16)), 0],
        [np.cos(np.radians(16)), np.sin(np.radians(16)), 0],
        8.0,
        opacity=0.9,
    )
    op = oriented(a, b)

    def off_their_hair(s):
        """Per strand, the largest distance of a vertex from the hair its root lies on."""
        worst = []
        for p in s:
            d_a = np.abs(p[:, 1])
            n = np.array([-np.sin(np.radians(16)), np.cos(np.radians(16)), 0.0])
            d_b = np.abs(p @ n)
            worst.append((d_a if d_a[0] < d_b[0] else d_b).max())
        return np.array(worst)

    # (suppression treats candidates within parallel_deg as the same hair: keep it below 16)
    cfg = TraceConfig(radius_mm=0.3, bridge_mm=0.0, parallel_deg=10.0)
    plain = trace(op, cfg)
    angular = trace(op, dataclasses.replace(cfg, angular_sigma_deg=6.0))
    long = angular[angular.arc_lengths() > 6.0]
    assert long.n_strands == 2  # both hairs traced through the crossing
    assert off_their_hair(long).max() < 0.03
    # eq. 8's plain mean bends toward the other hair where they meet
    assert off_their_hair(plain[plain.arc_lengths() > 3.0]).max() > 0.03


def test_a_path_stops_at_its_hairs_gap_instead_of_stepping_onto_the_neighbour():
    # hair A (x 0..10) has a 1 mm gap at x 4.5..5.5; hair B runs 0.15 mm beside it from x 4 on,
    # inside the 0.2 mm neighbour radius. Across the gap the only support is B's.
    a = line_points([0, 0, 0], [1, 0, 0], 10.0, opacity=0.95)
    keep = (a[0][:, 0] < 4.5) | (a[0][:, 0] > 5.5)
    a = tuple(x[keep] for x in a)
    b = line_points([4.0, 0.15, 0], [1, 0, 0], 6.0, opacity=0.6)
    op = oriented(a, b)
    base = TraceConfig(radius_mm=0.2, cylinder_mm=0.06, lateral_sigma_mm=0.05, bridge_mm=0.0)

    def hair_changes(s):
        """Strands that hold points of A before its gap and points on B's line."""
        out = 0
        for p in s:
            on_a_before = np.any((np.abs(p[:, 1]) < 0.03) & (p[:, 0] < 4.4))
            on_b = np.any((np.abs(p[:, 1] - 0.15) < 0.03) & (p[:, 0] > 4.6))
            out += bool(on_a_before and on_b)
        return out

    jumped = trace(op, base)
    stopped = trace(op, dataclasses.replace(base, max_shift_mm=0.1))
    assert hair_changes(jumped) == 1  # A's path steps across onto B at the gap
    assert hair_changes(stopped) == 0
    # A's first piece ends at its gap: a clean end for TipLink
    first = stopped[[0]]
    assert first.points[:, 0].max() == pytest.approx(4.5, abs=0.35)
    assert np.abs(first.points[:, 1]).max() < 0.03
    assert TRACE_PRESETS["eyebrow"].max_shift_mm == 0.1


def test_direction_inertia_smooths_a_path_through_scattered_axes():
    # one straight hair whose needle axes scatter by 8 deg (stage I's are 4-7 deg)
    rng = np.random.default_rng(0)
    p, d, a = line_points([0, 0, 0], [1, 0, 0], 10.0, noise=0.02, rng=rng)
    d = d + np.c_[np.zeros(len(d)), rng.normal(0, np.radians(8), (len(d), 2))]
    op = OrientedPoints(p, d / np.linalg.norm(d, axis=1, keepdims=True), a, np.arange(len(p)))

    def mean_turn_deg(cfg):
        s = trace(op, cfg)
        assert s.n_strands == 1 and s.arc_lengths()[0] == pytest.approx(10.0, abs=0.35)
        seg = np.diff(s.points.astype(np.float64), axis=0)
        seg /= np.linalg.norm(seg, axis=1, keepdims=True)
        return np.degrees(np.arccos(np.clip(np.sum(seg[1:] * seg[:-1], 1), -1, 1))).mean()

    plain = mean_turn_deg(TraceConfig())
    smooth = mean_turn_deg(TraceConfig(direction_inertia=0.5))
    assert smooth < 0.95 * plain
    assert TRACE_PRESETS["eyebrow"].direction_inertia == 0.5
