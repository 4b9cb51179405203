"""Tip continuation (stage III, beard rule): closed-form scenes and the reference."""

import numpy as np
import pytest

from strandcap.core import Strands
from strandcap.stages.grounding.tips import (
    TipConfig,
    continue_tips,
    continue_tips_reference,
    length_budget,
)


def line(a, b, step=0.1):
    a, b = np.asarray(a, float), np.asarray(b, float)
    n = int(np.ceil(np.linalg.norm(b - a) / step)) + 1
    return a + np.linspace(0, 1, n)[:, None] * (b - a)


def scene(tip_to, root=(0.0, 1.0, 0.0)):
    """Strand o: 20 mm along +x from the origin; strand b from ``root`` to ``tip_to``."""
    o = line((0, 0, 0), (20, 0, 0))
    b = line(root, tip_to)
    uv = np.array([[0.1, 0.2], [0.3, 0.4]], np.float32)
    return Strands.from_list([o, b], root_uv=uv, root_face=np.array([5, 7]), grounded=np.array([True, True]))


def test_tip_on_a_strand_continues_along_it_up_to_the_neighbours_length():
    s = scene((8.0, 0.05, 0.0))
    out, n = continue_tips(s, TipConfig())
    assert n == 1
    assert np.allclose(out.strand(0), s.strand(0))  # the followed strand is untouched
    b = out.strand(1).astype(float)
    assert np.allclose(b[: s.counts[1]], s.strand(1))
    new = b[s.counts[1] :]
    # copies of o beside it, on the tip's side: the tip is 0.05 mm off o, lengthened to side_mm
    assert np.allclose(new[:, 1], TipConfig().side_mm, atol=1e-6) and np.allclose(new[:, 2], 0.0, atol=1e-6)
    assert np.all(np.diff(new[:, 0]) > 0)
    farther = continue_tips(scene((8.0, 0.2, 0.0)), TipConfig())[0].strand(1)[s.counts[1] :]
    assert np.allclose(farther[:, 1], 0.2, atol=1e-6)  # a tip 0.2 mm off keeps its own offset
    on_it = continue_tips(scene((8.0, 0.0, 0.0)), TipConfig())[0].strand(1)[s.counts[1] :]
    assert np.allclose(np.hypot(on_it[:, 1], on_it[:, 2]), TipConfig().side_mm, atol=1e-6)
    # budget: median of the two lengths (20 and |b|) minus |b|
    lb = np.hypot(8.0, 0.95)
    budget = 0.5 * (20.0 + lb) - lb
    assert new[-1, 0] == pytest.approx(new[0, 0] - 0.1 + budget, abs=0.11)
    assert out.root_face.tolist() == [5, 7] and np.allclose(out.root_uv, s.root_uv)
    assert out.grounded.all()


def test_steep_meetings_free_tips_and_short_neighbourhoods_stay():
    steep = scene((8.0, 0.05, 0.0), root=(8.0 - 0.5, 0.05 + 0.866 * 8, 0.0))  # meets o at 60 deg
    assert continue_tips(steep, TipConfig())[1] == 0
    near_end = scene((19.5, 0.05, 0.0))  # o goes on for only 0.5 mm beyond the meeting
    assert continue_tips(near_end, TipConfig())[1] == 0
    lonely = scene((8.0, 0.05, 0.0), root=(0.0, 3.0, 0.0))  # no root within 2 mm but its own
    assert continue_tips(lonely, TipConfig())[1] == 0
    s = scene((8.0, 0.05, 0.0))
    out, n = continue_tips(s, TipConfig(max_mm=0.0))
    assert n == 0 and out is s


def test_max_mm_caps_the_continuation():
    s = scene((8.0, 0.05, 0.0))
    out, n = continue_tips(s, TipConfig(max_mm=2.0))
    assert n == 1
    added = out.arc_lengths()[1] - s.arc_lengths()[1]
    assert 2.0 <= added <= 2.0 + 0.3  # the cap, plus the short hop onto o


def test_length_budget_is_the_median_of_nearby_roots():
    tufts = [line((0, 0, 0), (0, 0, length)) for length in (2.0, 4.0, 9.0)]
    s = Strands.from_list(tufts + [line((9, 0, 0), (9, 0, 1))])
    assert length_budget(s, 1.0) == pytest.approx([4.0, 4.0, 4.0, 1.0])


def test_fast_and_reference_agree_on_a_random_flow():
    rng = np.random.default_rng(3)
    polys = []
    for _ in range(60):
        root = rng.uniform([-3, -3, 0], [3, 3, 0])
        d = np.array([1.0, 0.0, 0.0]) + rng.normal(0, 0.3, 3) * [0, 1, 0.2]
        length = rng.uniform(2, 12)
        bend = rng.normal(0, 0.03, 3)
        n = int(length / 0.1) + 1
        t = np.arange(n)[:, None] * 0.1
        polys.append(root + t * d / np.linalg.norm(d) + t**2 * bend)
    s = Strands.from_list(polys, widths=np.full(sum(len(p) for p in polys), 0.1))
    cfg = TipConfig(reach_mm=0.4, neighbour_root_mm=3.0)
    fast, n = continue_tips(s, cfg)
    ref = continue_tips_reference(s, cfg)
    assert n > 0
    assert np.array_equal(fast.offsets, ref.offsets)
    assert np.allclose(fast.points, ref.points)
    assert fast.widths is not None and len(fast.widths) == fast.n_points
