"""The groom generator's physics (twentieth session): hair-hair contact, sliding along the skin,
and push-outs that cannot teleport a hair."""

from __future__ import annotations

import numpy as np

from strandcap.core import HeadMesh
from strandcap.core.polyline import bend_angles, segment_lengths, unit
from strandcap.geometry import MeshQuery
from strandcap.synth.collide import LaidSegments, _closest_params, settle_step, settle_step_reference
from strandcap.synth.grooms import _push_out, make_groom


def _segment_distance(p0, p1, q0, q1) -> float:
    s, t = _closest_params(p0, p1, q0, q1)
    return float(np.linalg.norm(p0 + s * (p1 - p0) - q0 - t * (q1 - q0)))


def _grow_flat(n, steps, settle, seed=0, step=0.3, radius=0.05):
    """``n`` straight hairs in random directions, growing over a flat skin (z = 0, normal +z)
    and pressed onto it at z = 0.15 each step (as the skin push-out does), settled by
    ``settle(prev, new, normals, radius, active)``; returns their points ``(n, steps + 1, 3)``."""
    rng = np.random.default_rng(seed)
    pts = np.zeros((n, steps + 1, 3))
    pts[:, 0, :2] = rng.uniform(0, 2.5, (n, 2))
    pts[:, 0, 2] = 0.15
    ang = rng.uniform(0, 2 * np.pi, n)
    d = np.stack([np.cos(ang), np.sin(ang), np.zeros(n)], 1)
    normals = np.tile([0.0, 0.0, 1.0], (n, 1))
    for k in range(1, steps + 1):
        new = pts[:, k - 1] + step * d
        new[:, 2] = np.maximum(new[:, 2] - 0.05, 0.15)  # curl onto the skin, pushed out
        settle(pts[:, k - 1].copy(), new, normals, np.full(n, radius), np.ones(n, bool))
        pts[:, k] = new
    return pts


def test_bend_angles_closed_form():
    pts = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [1, 2, 0], [0, 0, 0], [1, 0, 0]], float)
    ang = bend_angles(pts, np.array([0, 4, 6]))
    assert np.isnan(ang[[0, 3, 4, 5]]).all()  # strand ends
    assert np.allclose(ang[[1, 2]], [90.0, 0.0])


def test_settling_kernel_matches_the_plain_loop():
    laid = LaidSegments(40 * 10, cell=2 * 0.3 + 4 * 0.05)
    lists = ([], [], [], [])
    fast = _grow_flat(40, 10, lambda *a: settle_step(laid, *a))
    plain = _grow_flat(40, 10, lambda *a: settle_step_reference(*lists, *a))
    assert np.abs(fast - plain).max() < 1e-9
    assert (fast[:, :, 2] > 0.16).any()  # some hairs were lifted onto others


def test_settled_hairs_keep_their_radii_apart_and_the_later_one_lies_on_top():
    # two straight hairs crossing at 90 deg on the same sheet, the first past the crossing
    # before the second gets there: without contact they meet at zero distance; with it, the
    # second passes over the first by the radius sum
    def grow(settle):
        prev = np.array([[0.0, -1.5, 0.15], [-2.6, 0.05, 0.15]])
        d = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])
        out = [prev.copy()]
        for _ in range(10):
            new = prev + 0.3 * d
            new[:, 2] = np.maximum(new[:, 2] - 0.05, 0.15)
            settle(prev.copy(), new, np.tile([0.0, 0.0, 1.0], (2, 1)), np.full(2, 0.05), np.ones(2, bool))
            out.append(new.copy())
            prev = new
        return np.stack(out, 1)

    free = grow(lambda *a: None)
    laid = LaidSegments(20, cell=1.0)
    settled = grow(lambda *a: settle_step(laid, *a))

    def gap(p):
        return min(
            _segment_distance(p[0, i], p[0, i + 1], p[1, j], p[1, j + 1])
            for i in range(10)
            for j in range(10)
        )

    assert gap(free) < 1e-9
    assert gap(settled) >= 0.1 - 1e-6
    assert np.allclose(settled[0], free[0])  # the first hair laid is never moved
    assert settled[1, :, 2].max() >= 0.15 + 0.1 - 1e-6  # the second rose over it


def test_flat_sheet_contact_removes_interpenetration():
    n, steps = 60, 12
    free = _grow_flat(n, steps, lambda *a: None, seed=3)
    laid = LaidSegments(n * steps, cell=2 * 0.3 + 4 * 0.05)
    settled = _grow_flat(n, steps, lambda *a: settle_step(laid, *a), seed=3)

    def touching(p, limit):
        a, b = p[:, :-1].reshape(-1, 3), p[:, 1:].reshape(-1, 3)
        sid = np.repeat(np.arange(n), steps)
        count = 0
        for i in range(len(a)):
            for j in range(i):
                if sid[i] != sid[j] and _segment_distance(a[i], b[i], a[j], b[j]) < limit:
                    count += 1
        return count

    assert touching(free, 0.05) > 20
    # the lift moves one segment end, so a contact near the laid end can stay partly unresolved
    assert touching(settled, 0.05) <= touching(free, 0.05) // 4


def test_push_out_leaves_deep_points_and_slides_instead_of_jumping():
    # a flat open patch (z = 0, normal +z): below its open edge a point reads as "inside"
    skin = HeadMesh([[0, 0, 0], [10, 0, 0], [10, 10, 0], [0, 10, 0]], [[0, 1, 2], [0, 2, 3]])
    q = MeshQuery(skin)
    prev = np.array([[5.0, 5.0, 0.2], [5.0, 5.0, 40.0], [9.9, 5.0, 0.2]])
    p = np.array([[5.3, 5.0, -0.1], [5.0, 5.0, -30.0], [10.4, 5.0, -0.5]])
    up = np.tile([0.0, 0.0, 1.0], (3, 1))
    _push_out(p, q, 0.15, prev, up, max_move=np.full(3, 1.0))
    assert np.allclose(p[0], [5.3, 5.0, 0.15], atol=1e-5)  # pushed out along the normal
    assert np.allclose(p[1], [5.0, 5.0, -30.0])  # 30 mm deep: an artefact, left alone
    # past the edge, the closest skin point is the edge: within max_move, it is pushed there
    assert np.linalg.norm(p[2] - prev[2]) <= 1.0


def test_sliding_hairs_do_not_fold_back_on_the_skin(skin, query):
    def bends_on_skin(g):
        ang = bend_angles(g.points, g.offsets)
        ok = np.isfinite(ang)
        return ang[ok][query.closest(g.points[ok]).signed_distance < 0.2]

    old = bends_on_skin(make_groom("long_beard", skin, seed=0, count=300))
    new = bends_on_skin(make_groom("long_beard", skin, seed=0, count=300, slide=True))
    # pressed into the skin step after step, the old hairs fold back on it (bends near 180 deg)
    assert np.quantile(old, 0.99) > 90.0
    assert np.quantile(new, 0.99) < 45.0 and np.quantile(new, 0.9) < 10.0


def test_long_beard_hairs_have_no_straight_jumps(skin):
    g = make_groom("long_beard", skin, seed=0, count=300)
    seg = segment_lengths(g.points, g.offsets)
    assert seg.max() < 1.0  # 0.5 mm steps; the old push-out made jumps of up to 46 mm


def test_root_clearance_leaves_the_root_at_its_slope_and_eases_onto_the_height():
    from strandcap.synth.grooms import SKIN_CLEARANCE_MM, root_clearance

    rise = np.array([0.2, 1.0])
    assert np.allclose(root_clearance(0.0, rise), 0.0)
    s = 1e-4  # the slope at the root is the rise (tan of the elevation)
    assert np.allclose(root_clearance(s, rise) / s, rise, rtol=1e-3)
    assert np.allclose(root_clearance(50.0, rise), SKIN_CLEARANCE_MM)


def test_brow_hairs_leave_their_roots_at_their_elevation_without_a_kink(skin, query):
    g = make_groom("eyebrow", skin, seed=0, count=300)  # elevation 8-18 deg
    first = g.points[g.offsets[:-1] + 1] - g.points[g.offsets[:-1]]
    second = g.points[g.offsets[:-1] + 3] - g.points[g.offsets[:-1] + 1]
    normals = query.closest(g.points[g.offsets[:-1]]).normals
    elevation = np.degrees(np.arcsin(np.sum(unit(first) * normals, 1)))
    kink = np.degrees(np.arccos(np.clip(np.sum(unit(first) * unit(second), 1), -1, 1)))
    # growth noise and curl move the first step by a few degrees; the old constant clearance
    # lifted the first point 0.15 mm: elevations of 30-40 deg and a median kink of 28 deg
    assert np.percentile(elevation, 5) > 4 and np.percentile(elevation, 95) < 22
    assert np.median(kink) < 8
