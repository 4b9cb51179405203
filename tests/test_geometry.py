"""Mesh queries with closed-form answers, and agreement with a plain reference."""

import numpy as np
import pytest
from helpers import look_at, uv_sphere  # noqa: F401

from strandcap.core import Cameras, HeadMesh
from strandcap.geometry import MeshQuery, root_frames
from strandcap.geometry.mesh_query import closest_points_reference


def plane(n=10, size=10.0):
    """A grid in z = 0 over [0, size]^2 with UV = (x, y) / size, normals +z."""
    xs = np.linspace(0, size, n + 1)
    xx, yy = np.meshgrid(xs, xs)
    v = np.stack([xx.ravel(), yy.ravel(), np.zeros(xx.size)], 1)
    idx = np.arange(v.shape[0]).reshape(n + 1, n + 1)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    faces = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    return HeadMesh(v, faces, v[:, :2] / size, faces)


def test_closest_point_on_plane_gives_uv_face_bary():
    mesh = plane()
    q = MeshQuery(mesh)
    rng = np.random.default_rng(0)
    pts = np.concatenate([rng.uniform(0.5, 9.5, (500, 2)), rng.uniform(-3, 3, (500, 1))], 1)
    r = q.closest(pts)
    # the engine works in float32: ~1e-3 mm is its accuracy at head scale
    np.testing.assert_allclose(r.points, np.c_[pts[:, :2], np.zeros(500)], atol=1e-3)
    np.testing.assert_allclose(r.uv, pts[:, :2] / 10.0, atol=1e-4)
    np.testing.assert_allclose(r.distance, np.abs(pts[:, 2]), atol=1e-5)
    np.testing.assert_allclose(r.signed_distance, pts[:, 2], atol=1e-4)
    np.testing.assert_allclose(mesh.point_at(r.faces, r.bary), r.points, atol=1e-3)
    np.testing.assert_allclose(r.bary.sum(1), 1.0, atol=1e-6)
    assert np.all(r.bary >= 0)
    np.testing.assert_array_equal(q.contains(pts), pts[:, 2] < 0)


def test_closest_point_on_sphere_and_agreement_with_reference():
    mesh = uv_sphere(radius=100.0, n_lat=32, n_lon=64)
    q = MeshQuery(mesh)
    rng = np.random.default_rng(1)
    d = rng.normal(size=(300, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    pts = d * rng.uniform(90, 110, (300, 1))
    r = q.closest(pts)
    ref_pts, ref_face, ref_bary = closest_points_reference(mesh, pts)
    np.testing.assert_allclose(r.points, ref_pts, atol=1e-3)
    np.testing.assert_allclose(r.distance, np.linalg.norm(ref_pts - pts, axis=1), atol=1e-3)
    # near an edge two faces tie in float32; the point, not the face id, is what must agree
    np.testing.assert_allclose(mesh.point_at(r.faces, r.bary), r.points, atol=1e-3)
    assert np.mean(r.faces == ref_face) > 0.9
    # a polyhedral sphere's surface lies within (1 - cos(half angle)) R of the true sphere
    np.testing.assert_allclose(np.linalg.norm(r.points, axis=1), 100.0, atol=0.5)
    inside = np.linalg.norm(pts, axis=1) < np.linalg.norm(r.points, axis=1)
    np.testing.assert_array_equal(q.contains(pts), inside)
    np.testing.assert_array_equal(q.contains(pts, method="parity"), inside)
    # UV is the equirectangular longitude/latitude of the point
    lat = np.arccos(np.clip(r.points[:, 1] / np.linalg.norm(r.points, axis=1), -1, 1))
    np.testing.assert_allclose(r.uv[:, 1], 1 - lat / np.pi, atol=0.02)
    with pytest.raises(ValueError):
        q.contains(pts, method="magic")


def test_depth_map_of_a_plane_and_a_sphere():
    mesh = plane(4, 200.0).scaled(1.0)
    shifted = HeadMesh(mesh.vertices - [100, 100, 0], mesh.faces, mesh.uvs, mesh.face_uvs)
    vm = look_at([0, 0, -50], [0, 0, 0])  # plane 50 mm ahead, fronto-parallel
    K = np.array([[[20.0, 0, 8], [0, 20.0, 6], [0, 0, 1]]])
    cams = Cameras(vm[None], K, [16], [12])
    depth = MeshQuery(shifted).depth_map(cams, 0)
    assert depth.shape == (12, 16)
    np.testing.assert_allclose(depth, 50.0, rtol=1e-5)  # z-depth is constant on a parallel plane
    sphere = uv_sphere(radius=10.0, n_lat=48, n_lon=96)
    vm = look_at([0, 0, -100], [0, 0, 0])
    cams = Cameras(vm[None], np.array([[[400.0, 0, 32], [0, 400.0, 32], [0, 0, 1]]]), [64], [64])
    d = MeshQuery(sphere).depth_map(cams, 0)
    assert np.isinf(d[0, 0]) and d[32, 32] == pytest.approx(90.0, abs=0.1)
    hit = np.isfinite(d)
    # silhouette radius: tan(asin(10/100)) * 400 px ~= 40.2 px -> everything within 32 px is hit
    jj, ii = np.mgrid[0:64, 0:64]
    assert hit[(ii + 0.5 - 32) ** 2 + (jj + 0.5 - 32) ** 2 < 30**2].all()


def test_root_frames_are_orthonormal_and_follow_uv():
    mesh = plane()
    faces = np.arange(20)
    bary = np.full((20, 3), 1 / 3)
    f = root_frames(mesh, faces, bary)
    np.testing.assert_allclose(np.einsum("nji,njk->nik", f, f), np.tile(np.eye(3), (20, 1, 1)), atol=1e-9)
    np.testing.assert_allclose(np.linalg.det(f), 1.0, atol=1e-9)
    np.testing.assert_allclose(f[:, :, 0], np.tile([1, 0, 0], (20, 1)), atol=1e-9)  # +u = +x
    np.testing.assert_allclose(f[:, :, 2], np.tile([0, 0, 1], (20, 1)), atol=1e-9)  # normal
    nouv = HeadMesh(mesh.vertices, mesh.faces)
    g = root_frames(nouv, faces, bary)
    np.testing.assert_allclose(np.linalg.det(g), 1.0, atol=1e-9)


def test_compiled_resampling_matches_the_numpy_reference():
    from helpers import random_strands

    from strandcap.core import polyline
    from strandcap.geometry.curves import resample_spacing

    s = random_strands(40, seed=4, attributes=False)
    one = np.zeros((1, 3))
    pts = np.concatenate([s.points, one])
    offsets = np.concatenate([s.offsets, [s.offsets[-1] + 1]])
    for h in (0.05, 0.3, 2.0):
        fast_p, fast_o = resample_spacing(pts, offsets, h)
        ref_p, ref_o = polyline.resample_spacing(pts.astype(np.float64), offsets, h)
        np.testing.assert_array_equal(fast_o, ref_o)
        np.testing.assert_allclose(fast_p, ref_p, atol=1e-9)


@pytest.mark.parametrize("cell", [0.2, 0.35])
def test_sparse_point_grid_finds_exactly_the_points_within_reach(cell):
    """Points on a thin curved shell (mostly empty box) plus far outliers: the 3^3-cell runs of
    ``cell_span`` hold every point within ``cell`` of a query, and each point exactly once."""
    from strandcap.geometry.point_grid import PointGrid, cell_span

    rng = np.random.default_rng(5)
    u = rng.uniform(-1, 1, (3000, 2))
    shell = np.c_[20 * u, 0.3 * rng.normal(size=3000) + 2 * np.sin(u[:, 0] * 3)]
    pts = np.vstack([shell, [[-60.0, 40.0, 9.0], [70.0, -50.0, -8.0]]])
    grid = PointGrid(pts, cell)
    assert grid.cell == cell  # no growth: only occupied cells are stored
    assert len(grid.keys) < np.prod(grid.dims) / 100
    queries = np.vstack([pts[::37], [[-60.0, 40.1, 9.0], [500.0, 0.0, 0.0]]])
    for q in queries:
        ci, cj, ck = ((q - grid.origin) // grid.cell).astype(int)
        seen = []
        for a in range(max(ci - 1, 0), min(ci + 2, grid.dims[0])):
            for b in range(max(cj - 1, 0), min(cj + 2, grid.dims[1])):
                k0, k1 = max(ck - 1, 0), min(ck + 1, grid.dims[2] - 1)
                q0, q1 = cell_span(grid.keys, grid.cell_start, grid.col_start, grid.dims, a, b, k0, k1)
                seen.extend(grid.order[q0:q1].tolist())
        assert len(seen) == len(set(seen))
        near = set(np.flatnonzero(np.linalg.norm(pts - q, axis=1) <= cell).tolist())
        assert near <= set(seen)


def test_point_grid_helpers_bounds_gather_scatter_and_balanced_runs():
    """``point_bounds`` is numpy's min / max; ``take_rows`` / ``put_rows`` are ``a[order]`` and
    its inverse; ``balanced_cell_runs`` covers every cell once, in order, with runs of about
    equal point counts (whole cells: a crowded cell may make one run longer)."""
    from strandcap.geometry.point_grid import PointGrid, balanced_cell_runs, point_bounds, put_rows, take_rows

    rng = np.random.default_rng(3)
    pts = np.vstack([rng.normal(0, 0.2, (4000, 3)), rng.uniform(-9, 9, (500, 3))])
    lo, hi = point_bounds(pts)
    np.testing.assert_array_equal(lo, pts.min(0))
    np.testing.assert_array_equal(hi, pts.max(0))
    np.testing.assert_array_equal(point_bounds(pts[:1])[0], pts[0])
    order = rng.permutation(len(pts))
    np.testing.assert_array_equal(take_rows(pts, order), pts[order])
    np.testing.assert_array_equal(put_rows(take_rows(pts, order), order), pts)
    grid = PointGrid(pts, 0.1)
    n_cells = len(grid.keys)
    for n_runs in (1, 7, 64, 10 * n_cells):
        runs = balanced_cell_runs(grid.cell_start, n_runs)
        assert runs[0] == 0 and runs[-1] == n_cells and np.all(np.diff(runs) > 0)
        assert len(runs) - 1 <= n_runs
        sizes = np.diff(grid.cell_start[runs])
        assert sizes.sum() == len(pts)
        biggest_cell = np.diff(grid.cell_start).max()
        assert sizes.max() <= len(pts) / min(n_runs, n_cells) + biggest_cell + 1
    assert np.array_equal(balanced_cell_runs(np.array([0]), 4), [0])


@pytest.mark.parametrize("cell_fraction", [1.0, 0.5, 0.2])
@pytest.mark.parametrize("k", [1, 12, 5000])
def test_nearest_within_matches_a_kd_tree(cell_fraction, k):
    """The shell search of ``nearest_within`` on grids as fine as a fifth of the radius gives
    the KD-tree's nearest k within the radius, in the same order (crowded and sparse points,
    a radius reaching past the whole set, and a query outside the points' box)."""
    from scipy.spatial import cKDTree

    from strandcap.geometry.point_grid import PointGrid, nearest_within

    rng = np.random.default_rng(11)
    crowd = rng.normal(0, 0.15, (2000, 3))
    sparse = rng.uniform(-4, 4, (300, 3))
    pts = np.vstack([crowd, sparse])
    tree = cKDTree(pts)
    for radius in (0.3, 1.0, 50.0):
        grid = PointGrid(pts, radius * cell_fraction)
        near_k, near_d = np.empty(k, np.int64), np.empty(k, np.float64)
        for q in np.vstack([pts[::97], [[3.9, -3.9, 4.5], [9.0, 9.0, 9.0]]]):
            n = nearest_within(
                *q,
                pts,
                grid.order,
                grid.keys,
                grid.cell_start,
                grid.col_start,
                grid.origin,
                grid.cell,
                grid.dims,
                radius * radius,
                near_k,
                near_d,
            )
            d, i = tree.query(q, k=min(k, len(pts)), distance_upper_bound=radius)
            d, i = np.atleast_1d(d), np.atleast_1d(i)
            ok = np.isfinite(d)
            assert n == ok.sum()
            np.testing.assert_array_equal(near_k[:n], i[ok])
            np.testing.assert_allclose(np.sqrt(near_d[:n]), d[ok], rtol=1e-12)


def test_smoothing_matches_the_reference_keeps_ends_and_lines_and_damps_a_zigzag():
    from strandcap.core.polyline import smooth_reference
    from strandcap.geometry.curves import resample_spacing, smooth_uniform

    rng = np.random.default_rng(3)
    t = np.linspace(0, 1, 40)[:, None]
    line = np.hstack([10 * t, 2 * t, -t])  # straight: point reflection keeps it exactly
    zig = np.hstack([10 * t, 0.2 * (-1.0) ** np.arange(40)[:, None], 0 * t])  # 0.26 mm steps
    short = np.array([[0, 0, 0], [0.2, 0.1, 0.0], [0.3, 0.3, 0.1]])  # shorter than the kernel
    single = np.array([[5.0, 5.0, 5.0]])
    curve = np.c_[np.cos(np.linspace(0, 2, 60)), np.sin(np.linspace(0, 2, 60)), 0 * np.ones(60)] * 8
    curve += rng.normal(0, 0.05, curve.shape)
    parts = [line, zig, short, single, curve]
    pts = np.vstack(parts)
    offsets = np.r_[0, np.cumsum([len(p) for p in parts])]
    uniform, f_off = resample_spacing(pts, offsets, 0.1)
    fast = smooth_uniform(uniform, f_off, 1.0, 0.1)
    ref, r_off = smooth_reference(pts, offsets, 1.0, 0.1)
    np.testing.assert_array_equal(f_off, r_off)
    np.testing.assert_allclose(fast, ref, atol=1e-9)
    for k, p in enumerate(parts):
        out = fast[f_off[k] : f_off[k + 1]]
        np.testing.assert_allclose(out[[0, -1]], p[[0, -1]], atol=1e-9)  # the ends stay
    a, b = f_off[0], f_off[1]  # the straight strand stays on its line
    d = line[-1] - line[0]
    off_line = np.cross(fast[a:b] - line[0], d / np.linalg.norm(d))
    assert np.abs(off_line).max() < 1e-9
    a, b = f_off[1], f_off[2]  # the zigzag's +-0.2 mm is damped away from the ends
    assert np.abs(fast[a + 30 : b - 30, 1]).max() < 0.02
