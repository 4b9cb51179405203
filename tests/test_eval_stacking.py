"""The stacked share: closed-form cases, and the compiled pass against the reference."""

import numpy as np
import pytest

from strandcap.core import Strands
from strandcap.eval.stacking import stacked_share, stacked_share_reference


def line(start, direction, length, n=41):
    d = np.asarray(direction, np.float64)
    d /= np.linalg.norm(d)
    return np.asarray(start, np.float64) + np.linspace(0, length, n)[:, None] * d


@pytest.mark.parametrize("share", [stacked_share, stacked_share_reference])
def test_parallel_strands_stack_only_where_they_lie_within_the_radius(share):
    a = line([0, 0, 0], [1, 0, 0], 10.0)
    beside = line([0, 0.1, 0], [1, 0, 0], 10.0)  # a neighbouring hair 0.1 mm aside
    assert share(Strands.from_list([a, beside])) == 0.0
    # a second copy of the middle 4 mm of a, 0.02 mm off: 4 of its 4 mm and 4 of a's 10 mm
    copy = line([3, 0.02, 0], [1, 0, 0], 4.0)
    got = share(Strands.from_list([a, copy]))
    assert got == pytest.approx(8.0 / 14.0, abs=0.02)


@pytest.mark.parametrize("share", [stacked_share, stacked_share_reference])
def test_a_crossing_is_not_stacking(share):
    a = line([-5, 0, 0], [1, 0, 0], 10.0)
    b = line([0, -5, 0], [0, 1, 0], 10.0)
    assert share(Strands.from_list([a, b])) == 0.0
    # at 10 deg the two share the stretch where they lie within 0.03 mm: about 0.34 mm each
    c = line([-5, 0, 0], [np.cos(np.radians(10)), np.sin(np.radians(10)), 0], 10.0)
    c -= c[20] - a[20]
    got = share(Strands.from_list([a, c]))
    assert got == pytest.approx(2 * 0.03 / np.tan(np.radians(10)) / 10.0, abs=0.015)


def test_compiled_pass_matches_the_reference_on_a_random_groom():
    rng = np.random.default_rng(3)
    polys = []
    for _ in range(60):
        start = rng.uniform(0, 2, 3)
        d = rng.normal(size=3) * [1, 1, 0.2] + [2, 0, 0]
        bend = rng.normal(0, 0.05, (25, 3)).cumsum(0)
        polys.append(line(start, d, 5.0, 25) + bend)
    polys += [p + rng.normal(0, 0.005, p.shape) for p in polys[:20]]  # 20 stacked copies
    s = Strands.from_list(polys)
    fast, ref = stacked_share(s), stacked_share_reference(s)
    assert fast == pytest.approx(ref, abs=1e-9)
    assert fast > 0.3
