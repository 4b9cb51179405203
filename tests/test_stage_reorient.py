"""Stage II.0: strand directions triangulated from the orientation maps of several views."""

import numpy as np
import pytest

from strandcap.core import Cameras
from strandcap.core.cameras import look_at
from strandcap.stages.tracing.reorient import (
    ReorientConfig,
    reorient,
    reorient_reference,
    view_planes,
)

RES = 64


def ring_cameras(n=6, radius=300.0):
    """``n`` cameras on a ring in front of the origin (+z), all looking at it."""
    eyes = [(radius * np.sin(a), 40.0 * np.cos(3 * a), radius * np.cos(a)) for a in np.linspace(-1.0, 1.0, n)]
    vm = np.stack([look_at(e, (0, 0, 0)) for e in eyes])
    f = 4.0 * RES
    K = np.tile(np.array([[f, 0, RES / 2], [0, f, RES / 2], [0, 0, 1.0]]), (n, 1, 1))
    return Cameras(vm, K, [RES] * n, [RES] * n)


def maps_of_lines(cameras, points, dirs):
    """Angle maps where each point's pixel holds the image angle of its true 3D line."""
    angles, weights = [], []
    for v in range(len(cameras)):
        ang = np.full((RES, RES), np.nan)
        uv0, _ = cameras.project(points, v)
        uv1, _ = cameras.project(points + 1e-3 * dirs, v)
        d = uv1 - uv0
        ij = np.floor(uv0).astype(int)
        ang[ij[:, 1], ij[:, 0]] = np.mod(np.arctan2(d[:, 1], d[:, 0]), np.pi)
        angles.append(ang)
        weights.append(np.where(np.isfinite(ang), 1.0, 0.0))
    return angles, weights


def random_directions(rng, n):
    d = rng.normal(size=(n, 3))
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def test_exact_maps_give_back_the_true_directions():
    rng = np.random.default_rng(0)
    cams = ring_cameras()
    pts = np.array([[-4.0, -4.0, 0.0], [4.0, -4.0, 1.0], [-4.0, 4.0, -1.0], [4.0, 4.0, 0.5]])
    true = random_directions(rng, 4)
    wrong = random_directions(rng, 4)  # the Gaussians' own axes: a weak prior only
    angles, weights = maps_of_lines(cams, pts, true)
    dirs, used = reorient(pts, wrong, cams, angles, weights, None, ReorientConfig(prior=0.0))
    assert used.all()
    np.testing.assert_allclose(np.abs(np.sum(dirs * true, 1)), 1.0, atol=1e-9)
    # a prior pulls toward the own axis, a little
    dirs, _ = reorient(pts, wrong, cams, angles, weights, None, ReorientConfig(prior=0.05))
    off = np.degrees(np.arccos(np.clip(np.abs(np.sum(dirs * true, 1)), 0, 1)))
    assert off.max() < 10.0 and off.max() > 0.01


def test_a_view_plane_contains_the_line_it_saw():
    rng = np.random.default_rng(1)
    cams = ring_cameras(3)
    for _ in range(10):  # one point at a time: each owns its pixel
        p, true = rng.uniform(-5, 5, (1, 3)), random_directions(rng, 1)
        angles, _ = maps_of_lines(cams, p, true)
        for v in range(3):
            n, w = view_planes(p, cams, v, angles[v], np.ones((RES, RES)))
            assert w[0] == 1.0 and abs(np.sum(n * true)) < 1e-9
            ray = p - cams.centers[v]  # the plane also holds the viewing ray
            assert abs(np.sum(n * ray)) / np.linalg.norm(ray) < 1e-9


def test_hidden_or_too_few_views_keep_the_own_axis():
    rng = np.random.default_rng(2)
    cams = ring_cameras()
    pts = np.array([[0.0, 0.0, 0.0]])
    true, own = random_directions(rng, 1), random_directions(rng, 1)
    angles, weights = maps_of_lines(cams, pts, true)
    skin_in_front = [np.full((RES, RES), 200.0) for _ in range(len(cams))]  # 100 mm before the point
    dirs, used = reorient(pts, own, cams, angles, weights, skin_in_front, ReorientConfig())
    assert not used[0]
    np.testing.assert_allclose(dirs, own)
    only_two = [w if v < 2 else np.zeros_like(w) for v, w in enumerate(weights)]
    dirs, used = reorient(pts, own, cams, angles, only_two, None, ReorientConfig(min_views=3))
    assert not used[0]


@pytest.mark.parametrize("with_depth", [False, True])
def test_vectorised_matches_the_per_point_reference(with_depth):
    rng = np.random.default_rng(3)
    cams = ring_cameras(5)
    pts = rng.uniform(-6, 6, (300, 3))
    angles = [rng.uniform(0, np.pi, (RES, RES)) for _ in range(5)]
    weights = [rng.uniform(0, 2, (RES, RES)) * (rng.random((RES, RES)) > 0.3) for _ in range(5)]
    depths = [rng.uniform(290, 310, (RES, RES)) for _ in range(5)] if with_depth else None
    own = random_directions(rng, 300)
    cfg = ReorientConfig(depth_eps_mm=1.0)
    fast, used = reorient(pts, own, cams, angles, weights, depths, cfg, chunk=64)
    ref, used_ref = reorient_reference(pts, own, cams, angles, weights, depths, cfg)
    assert np.array_equal(used, used_ref) and 0 < used.sum() < len(pts) + 1
    np.testing.assert_allclose(np.abs(np.sum(fast * ref, 1)), 1.0, atol=1e-9)
