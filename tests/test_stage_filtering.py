"""Stage II.1: effective rank, filtering, needle splitting, opacity-weighted mean-shift."""

import numpy as np
import pytest

from strandcap.core import GaussianSet
from strandcap.core.gaussians import matrix_to_quat
from strandcap.geometry import MeshQuery
from strandcap.geometry.primitives import uv_sphere
from strandcap.stages.tracing import (
    FilterConfig,
    MeanShiftConfig,
    OrientedPoints,
    effective_rank,
    filter_mask,
    mean_shift,
    reaim_single_points,
    reaim_single_points_reference,
    split_needles,
)
from strandcap.stages.tracing.filtering import angular_kernel_table, mean_shift_reference


def needles(means, axes, sigma_major=0.2, sigma_minor=0.02, opacity=0.9):
    axes = np.asarray(axes, np.float64)
    axes = axes / np.linalg.norm(axes, axis=1, keepdims=True)
    r = np.zeros((len(axes), 3, 3))
    for i, a in enumerate(axes):
        h = np.array([0, 0, 1.0]) if abs(a[2]) < 0.9 else np.array([1.0, 0, 0])
        y = np.cross(a, h)
        y /= np.linalg.norm(y)
        r[i] = np.stack([a, y, np.cross(a, y)], 1)
    n = len(axes)
    scales = np.tile([sigma_major, sigma_minor, sigma_minor], (n, 1))
    return GaussianSet.from_activated(means, scales, matrix_to_quat(r), np.full(n, opacity))


def test_effective_rank_closed_form():
    # equal scales: rank 3; one dominant axis: ~1; two equal axes and a zero: 2
    er = effective_rank(np.log([[1.0, 1.0, 1.0], [1.0, 1e-4, 1e-4], [1.0, 1.0, 1e-6]]))
    np.testing.assert_allclose(er, [3.0, 1.0, 2.0], atol=1e-3)


def test_filter_keeps_needles_outside_the_mesh_only():
    mesh = uv_sphere(radius=10.0, n_lat=16, n_lon=32)
    q = MeshQuery(mesh)
    g = needles([[0, 12, 0], [0, 8, 0], [0, 13, 0], [0, 14, 0]], [[1, 0, 0]] * 4)
    g.log_scales[2] = np.log([0.2, 0.2, 0.2])  # a ball, not a needle
    g.opacity_logits[3] = -5.0  # faint
    keep = filter_mask(g, FilterConfig(), q)
    np.testing.assert_array_equal(keep, [True, False, False, False])  # [1] is inside the mesh
    keep = filter_mask(g, FilterConfig(remove_inside_mesh=False), q)
    np.testing.assert_array_equal(keep, [True, True, False, False])


def test_filter_drops_needles_longer_than_max_needle_mm():
    # span = 2 sigma: 9.6 mm kept, 10.4 mm dropped; a floater of e^30 mm would split into
    # ~1e13 points, so it must go before splitting
    g = needles([[0, 0, 0], [0, 1, 0], [0, 2, 0]], [[1, 0, 0]] * 3, sigma_major=4.8)
    g.log_scales[1, 0] = np.log(5.2)
    g.log_scales[2, 0] = 30.0
    np.testing.assert_array_equal(filter_mask(g, FilterConfig()), [True, False, False])
    np.testing.assert_array_equal(filter_mask(g, FilterConfig(max_needle_mm=11.0)), [True, True, False])
    op = split_needles(g.subset(filter_mask(g, FilterConfig())), FilterConfig())
    assert len(op) == 97  # floor(9.6 / 0.1) + 1


def test_split_needles_every_0_1_mm_along_the_axis():
    g = needles([[0, 0, 0]], [[0, 1, 0]], sigma_major=0.25)
    op = split_needles(g, FilterConfig())
    assert len(op) == 6  # floor(2 * 0.25 / 0.1) + 1 points spanning +-1 sigma
    np.testing.assert_allclose(op.points[:, 1], np.linspace(-0.25, 0.25, 6), atol=1e-9)
    np.testing.assert_allclose(np.abs(op.dirs[:, 1]), 1.0, atol=1e-9)
    np.testing.assert_allclose(op.opacity, 0.9, atol=1e-6)
    assert np.all(op.parent == 0)


def _lines(offset_x, opacities, n=40, angle_deg=0.0):
    pts, dirs, alpha = [], [], []
    for x0, a, ang in zip(
        offset_x, opacities, np.atleast_1d(angle_deg) * np.ones(len(offset_x)), strict=True
    ):
        d = np.array([np.sin(np.radians(ang)), 0, np.cos(np.radians(ang))])
        t = np.linspace(-2, 2, n)[:, None]
        pts.append(np.array([x0, 0, 0]) + t * d)
        dirs.append(np.tile(d, (n, 1)))
        alpha.append(np.full(n, a))
    return OrientedPoints(
        np.concatenate(pts),
        np.concatenate(dirs),
        np.concatenate(alpha),
        np.zeros(len(offset_x) * n, np.int64),
    )


def test_parallel_duplicates_collapse_toward_the_opaque_one():
    op = _lines([0.0, 0.08], [0.95, 0.15])
    out = mean_shift(op, MeanShiftConfig(iterations=5))
    x = out.points[:, 0]
    strong, weak = x[:40], x[40:]
    # the faint duplicate is pulled onto the opaque strand, which barely moves
    assert np.abs(strong).max() < 0.01
    assert np.abs(weak - 0.0).mean() < 0.03
    # without opacity weighting both meet in the middle
    plain = mean_shift(op, MeanShiftConfig(iterations=5, opacity_weighting=False)).points[:, 0]
    assert np.abs(plain[:40].mean() - 0.04) < 0.02


def test_crossing_strands_stay_apart():
    op = _lines([0.0, 0.0], [0.9, 0.9], angle_deg=[0.0, 90.0])
    out = mean_shift(op, MeanShiftConfig())
    # directions keep their own strand's orientation (the angular kernel separates them)
    np.testing.assert_allclose(np.abs(out.dirs[:40, 2]), 1.0, atol=1e-3)
    np.testing.assert_allclose(np.abs(out.dirs[40:, 0]), 1.0, atol=1e-3)


@pytest.mark.parametrize("weighting", [True, False])
def test_mean_shift_matches_reference(weighting):
    rng = np.random.default_rng(0)
    n = 300
    pts = rng.normal(0, 0.3, (n, 3))
    d = rng.normal(size=(n, 3)) * [0.2, 0.2, 1.0]
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    op = OrientedPoints(pts, d, rng.uniform(0.05, 1.0, n), np.arange(n))
    cfg = MeanShiftConfig(iterations=2, opacity_weighting=weighting)
    fast, ref = mean_shift(op, cfg), mean_shift_reference(op, cfg)
    # the fast path reads the angular term from a table within 3e-8 of the exact kernel
    np.testing.assert_allclose(fast.points, ref.points, atol=1e-7)
    np.testing.assert_allclose(fast.dirs, ref.dirs, atol=1e-7)


def test_mean_shift_does_not_depend_on_how_threads_share_the_cells():
    """The compiled step gives each thread whole cells (``balanced_cell_runs``); one run or
    hundreds, the result is bit for bit the same: each point sums its neighbours in one order."""
    from strandcap.geometry.point_grid import PointGrid, put_rows, take_rows
    from strandcap.stages.tracing.filtering import _mean_shift_step

    rng = np.random.default_rng(4)
    n = 5000
    pts = rng.normal(0, 0.5, (n, 3))
    d = rng.normal(size=(n, 3)) * [0.3, 0.3, 1.0]
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    alpha = rng.uniform(0.05, 1.0, n) ** 2
    cfg = MeanShiftConfig()
    grid = PointGrid(pts, cfg.radius_mm)
    table = angular_kernel_table(np.radians(cfg.sigma_d_deg))
    outs = []
    for runs in (np.array([0, len(grid.keys)]), np.arange(len(grid.keys) + 1)):
        out_p, out_d = np.empty_like(pts), np.empty_like(d)
        _mean_shift_step(
            take_rows(pts, grid.order),
            take_rows(d, grid.order),
            alpha[grid.order],
            grid.keys,
            grid.cell_start,
            grid.col_start,
            grid.dims,
            runs,
            cfg.radius_mm,
            cfg.sigma_p_mm,
            table,
            out_p,
            out_d,
        )
        outs.append((put_rows(out_p, grid.order), put_rows(out_d, grid.order)))
    np.testing.assert_array_equal(outs[0][0], outs[1][0])
    np.testing.assert_array_equal(outs[0][1], outs[1][1])
    full = mean_shift(OrientedPoints(pts, d, np.sqrt(alpha), np.arange(n)), MeanShiftConfig(iterations=1))
    np.testing.assert_array_equal(full.points, outs[0][0])


def test_mean_shift_of_no_points_is_empty():
    empty = OrientedPoints(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0), np.zeros(0, np.int64))
    assert len(mean_shift(empty, MeanShiftConfig())) == 0


@pytest.mark.parametrize("sigma_deg", [5.0, 30.0, 60.0])
def test_angular_table_interpolates_the_kernel_within_3e8(sigma_deg):
    sigma = np.radians(sigma_deg)
    table = angular_kernel_table(sigma)
    n = len(table) - 1
    # uniform cosines plus ones crowding c = 1, where theta = arccos(c) has an infinite slope
    c = np.concatenate([np.linspace(0.0, 1.0, 200_001), 1.0 - np.geomspace(1e-14, 1e-3, 2000)])
    u = c * n
    j = np.minimum(u.astype(np.int64), n - 1)
    approx = table[j] + (u - j) * (table[j + 1] - table[j])
    exact = np.exp(-(np.arccos(c) ** 2) / (2 * sigma**2))
    assert np.abs(approx - exact).max() < 3e-8
    assert table[-1] == 1.0 and table[0] == pytest.approx(np.exp(-((np.pi / 2) ** 2) / (2 * sigma**2)))


def test_trace_gaussians_reports_the_same_seven_steps_with_or_without_step_zero():
    from strandcap.stages.tracing import TracingConfig, trace_gaussians

    xs = np.linspace(0, 6, 31)
    g = needles(np.stack([xs, np.zeros_like(xs), np.zeros_like(xs)], 1), [[1, 0, 0]] * len(xs))
    for enabled in (True, False):
        cfg = TracingConfig(region="eyebrow")
        cfg.reorient.enabled = enabled
        seen = []
        s = trace_gaussians(g, cfg=cfg, on_step=lambda name, sec, what, seen=seen: seen.append((name, what)))
        assert [n for n, _ in seen] == [
            "filter",
            "reorient",
            "split",
            "mean-shift",
            "trace",
            "stitch",
            "regions",
        ]
        assert seen[1][1].startswith("skipped") and seen[-1][1] == "skipped: one region (eyebrow)"
        assert s.n_strands >= 1
    # within the long steps: mean-shift's later iterations and each stitching round
    within = []
    trace_gaussians(g, cfg=TracingConfig(region="eyebrow"), on_progress=lambda n, t: within.append((n, t)))
    iterations = TracingConfig(region="eyebrow").mean_shift_config().iterations
    assert [t for n, t in within if n == "mean-shift"] == [
        f"iteration {k} of {iterations}" for k in range(2, iterations + 1)
    ]
    rounds = [t for n, t in within if n == "stitch"]
    assert rounds and rounds[0].startswith("round 1: ") and rounds[-1].endswith(" strands")


def test_a_single_point_needle_takes_the_direction_of_the_long_needles_around_it():
    # points of long needles along x, and one point of a stubby needle aimed 60 deg off
    xs = np.linspace(-0.5, 0.5, 11)
    pts = np.vstack([np.stack([xs, np.zeros(11), np.zeros(11)], 1), [[0.02, 0.03, 0.0]]])
    tilt = np.radians(60.0)
    dirs = np.vstack([np.tile([1.0, 0, 0], (11, 1)), [[-np.cos(tilt), -np.sin(tilt), 0.0]]])
    op = OrientedPoints(pts, dirs, np.full(12, 0.5), np.arange(12))
    single = np.zeros(12, bool)
    single[-1] = True
    out, n = reaim_single_points(op, single, np.full(12, 0.4), radius_mm=0.15, neighbours=16)
    assert n == 1
    # along x, with the sign of its own direction (undirected axes keep their orientation)
    np.testing.assert_allclose(out.dirs[-1], [-1.0, 0.0, 0.0], atol=1e-9)
    np.testing.assert_array_equal(out.dirs[:11], dirs[:11])
    # no voter within the radius: it keeps its own direction
    far, n = reaim_single_points(op, single, np.full(12, 0.4), radius_mm=0.01, neighbours=16)
    assert n == 0
    np.testing.assert_array_equal(far.dirs, dirs)


def test_reaim_matches_reference():
    rng = np.random.default_rng(1)
    m = 400
    pts = rng.uniform(0, 1.0, (m, 3))
    d = rng.normal(size=(m, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    op = OrientedPoints(pts, d, np.full(m, 0.3), np.arange(m))
    single = rng.uniform(size=m) < 0.2
    weight = rng.uniform(0.1, 1.0, m)
    fast, n = reaim_single_points(op, single, weight, radius_mm=0.2, neighbours=8)
    ref = reaim_single_points_reference(op, single, weight, radius_mm=0.2, neighbours=8)
    assert 0 < n <= single.sum()
    np.testing.assert_allclose(fast.dirs, ref, atol=1e-9)


def test_the_beard_preset_reaims_single_point_needles_and_the_brow_preset_does_not():
    from strandcap.stages.tracing import TracingConfig, trace_gaussians

    xs = np.linspace(0, 6, 61)
    hair = needles(np.stack([xs, np.zeros_like(xs), np.zeros_like(xs)], 1), [[1, 0, 0]] * len(xs))
    # two stubby needles on the hair (0.06 mm long: one split point each), aimed 45 deg off
    stubs = needles([[3.0, 0.02, 0.0], [1.5, -0.02, 0.0]], [[1, 1, 0], [1, -1, 0]], 0.03, 0.005)
    g = GaussianSet.concatenate([hair, stubs])
    for region, reaimed in (("beard", True), ("eyebrow", False)):
        seen = {}
        trace_gaussians(
            g,
            cfg=TracingConfig(region=region),
            on_step=lambda n, sec, what, seen=seen: seen.setdefault(n, what),
        )
        assert seen["split"].endswith("; 2 single-point needles re-aimed") == reaimed
