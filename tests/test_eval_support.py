"""The support bound (strandcap.eval.support): closed-form cases on one straight hair."""

import numpy as np
import pytest

from strandcap.core import GaussianSet, Strands
from strandcap.core.gaussians import matrix_to_quat
from strandcap.eval.support import (
    needle_samples,
    support_bound,
    supported_samples,
    supported_samples_reference,
)

TH = [(0.5, 20.0)]
GT = Strands.from_list([np.column_stack([np.linspace(0, 10, 101), np.zeros(101), np.zeros(101)])])


def needles_along_x(x_centres, sigma=0.15, axis=(1.0, 0.0, 0.0), y=0.0):
    """Needles of 2 sigma length along ``axis``, centred at (x, y, 0)."""
    r = _frame(np.asarray(axis, np.float64) / np.linalg.norm(axis))
    n = len(x_centres)
    means = np.column_stack([x_centres, np.full(n, y), np.zeros(n)])
    scales = np.tile([sigma, 0.02, 0.02], (n, 1))
    quats = np.repeat(matrix_to_quat(r[None]), n, 0)
    return GaussianSet.from_activated(means, scales, quats, np.full(n, 0.8))


def test_needle_samples_span_plus_minus_one_sigma():
    pts, axes = needle_samples(needles_along_x([1.0], sigma=0.2), spacing=0.05)
    assert pts[:, 0].min() == pytest.approx(0.8, abs=1e-6)
    assert pts[:, 0].max() == pytest.approx(1.2, abs=1e-6)
    assert np.max(np.diff(np.sort(pts[:, 0]))) <= 0.05 + 1e-6
    assert np.allclose(np.abs(axes[:, 0]), 1.0)


def test_interior_gap_is_bridged_by_the_bound():
    # needles cover x in [0, 4] and [6, 10]: a 2 mm interior gap
    x = np.r_[np.arange(0.15, 4.0, 0.3), np.arange(6.15, 10.0, 0.3)]
    b = support_bound(needles_along_x(x), GT, thresholds=TH, spacing=0.05)
    assert b.gap_share == pytest.approx(0.2, abs=0.02)
    assert b.end_share == pytest.approx(0.0, abs=0.02)
    assert b.bound.scores[0].sc == pytest.approx(1.0, abs=1e-3)
    assert b.n_unsupported == 0


def test_unsupported_tip_is_lost_beyond_the_threshold():
    # needles end at x = 6: the bound's strand ends there and covers 0.5 mm more of the hair
    x = np.arange(0.15, 6.0, 0.3)
    b = support_bound(needles_along_x(x), GT, thresholds=TH, spacing=0.05)
    assert b.end_share == pytest.approx(0.4, abs=0.02)
    assert b.bound.scores[0].sc == pytest.approx(0.65, abs=0.02)


def test_needles_across_the_hair_or_beside_it_do_not_support_it():
    x = np.arange(0.15, 10.0, 0.3)
    across = support_bound(needles_along_x(x, axis=(0, 1, 0)), GT, thresholds=TH)
    beside = support_bound(needles_along_x(x, y=0.3), GT, thresholds=TH)
    for b in (across, beside):
        assert b.supported_share == 0.0
        assert b.n_unsupported == 1
        assert b.bound.scores[0].sc == 0.0
    assert support_bound(GaussianSet.empty(), GT, thresholds=TH).supported_share == 0.0


def test_fast_support_test_agrees_with_the_all_pairs_reference():
    rng = np.random.default_rng(3)
    t = np.linspace(0, 1, 60)[:, None]
    gt = Strands.from_list([a + t * rng.normal(0, 3, 3) for a in rng.uniform(-1, 1, (6, 3))])
    n = 300
    axes = rng.normal(size=(n, 3))
    # random centres near the hairs, random axes; half of them along the first hair
    means = gt.points[rng.integers(0, gt.n_points, n)] + rng.normal(0, 0.06, (n, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    axes[: n // 2] = np.tile(gt.tangents()[:1], (n // 2, 1))
    g = GaussianSet.from_activated(
        means,
        np.tile([0.15, 0.02, 0.02], (n, 1)),
        np.stack([matrix_to_quat(_frame(a)[None])[0] for a in axes]),
        np.full(n, 0.8),
    )
    r, h = 0.08, 0.05
    _, fast = supported_samples(g, gt, radius_mm=r, spacing=h)
    _, ref = supported_samples_reference(g, gt, radius_mm=r, spacing=h)
    _, ref_inner = supported_samples_reference(g, gt, radius_mm=r - h / 2, spacing=h)
    assert ref.sum() > 10 and (~ref).sum() > 10  # both outcomes occur
    assert not np.any(fast & ~ref)  # never support where no segment is within r
    assert not np.any(ref_inner & ~fast)  # always where one is within r - h / 2


def _frame(a):
    h = np.array([0, 0, 1.0]) if abs(a[2]) < 0.9 else np.array([1.0, 0, 0])
    b = np.cross(a, h)
    b /= np.linalg.norm(b)
    return np.stack([a, b, np.cross(a, b)], 1)
