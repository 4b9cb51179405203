"""Stage II.2 tracing: crossings survive, duplicates collapse, the ablation loses crossings."""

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
    # a suppression cylinder wider than the neighbour reach makes the difference visible
    aware = trace(oriented(a, b), TraceConfig(cylinder_mm=0.4))
    plain = trace(oriented(a, b), TraceConfig(cylinder_mm=0.4, crossing_aware=False))
    assert np.sum(aware.arc_lengths() > 7.0) == 2
    # the weaker strand loses its points inside the first strand's cylinder and breaks
    assert np.sum(plain.arc_lengths() > 7.0) == 1 and plain.n_strands >= 3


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
