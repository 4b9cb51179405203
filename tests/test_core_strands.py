import numpy as np
import pytest
from helpers import random_strands

from strandcap.core import Strands


def line(n, length=3.0, axis=0, start=(0, 0, 0)):
    p = np.zeros((n, 3))
    p[:, axis] = np.linspace(0, length, n)
    return p + np.asarray(start)


def test_construction_defaults_and_sizes():
    s = Strands.from_list([line(4), line(2, 1.0)])
    assert (s.n_strands, s.n_points, len(s)) == (2, 6, 2)
    assert s.points.dtype == np.float32 and s.offsets.dtype == np.int64
    assert np.all(np.isnan(s.root_uv)) and np.all(s.root_face == -1) and not s.grounded.any()
    np.testing.assert_array_equal(s.counts, [4, 2])
    np.testing.assert_allclose(s.roots, [[0, 0, 0], [0, 0, 0]])
    np.testing.assert_allclose(s.tips, [[3, 0, 0], [1, 0, 0]])


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(points=np.zeros((3, 2)), offsets=[0, 3]), "shape"),
        (dict(points=np.zeros((3, 3)), offsets=[0, 2]), "ends at 2"),
        (dict(points=np.zeros((3, 3)), offsets=[1, 3]), "start with 0"),
        (dict(points=np.zeros((3, 3)), offsets=[0, 3, 3]), "no points"),
        (dict(points=[[0, 0, np.nan]], offsets=[0, 1]), "non-finite"),
        (dict(points=np.zeros((3, 3)), offsets=[0, 3], region=[9]), "HAIR_REGIONS"),
        (dict(points=np.zeros((3, 3)), offsets=[0, 3], root_uv=np.zeros((2, 2))), "2 rows"),
        (dict(points=np.zeros((3, 3)), offsets=[0, 3], widths=[1, 2]), "widths"),
        (dict(points=np.zeros((3, 3)), offsets=[0.5, 3]), "integers"),
    ],
)
def test_construction_rejects_bad_input(kwargs, message):
    with pytest.raises(ValueError, match=message):
        Strands(**kwargs)


def test_slicing_masks_and_concatenation():
    s = random_strands(10)
    sub = s[[7, 2]]
    np.testing.assert_array_equal(sub.strand(0), s.strand(7))
    np.testing.assert_array_equal(sub.strand(1), s.strand(2))
    np.testing.assert_array_equal(sub.root_uv, s.root_uv[[7, 2]])
    np.testing.assert_array_equal(
        sub.widths,
        np.concatenate([s.widths[s.offsets[7] : s.offsets[8]], s.widths[s.offsets[2] : s.offsets[3]]]),
    )
    mask = np.zeros(10, bool)
    mask[3:6] = True
    assert s[mask].allclose(s[3:6])
    assert s[-1].allclose(s[9:10])
    back = Strands.concatenate([s[:4], s[4:]])
    assert back.allclose(s)
    # optional attributes survive only if every part has them
    mixed = Strands.concatenate([s[:2], random_strands(3, attributes=False)])
    assert mixed.widths is None and mixed.n_strands == 5
    with pytest.raises(IndexError):
        s[10]


def test_arc_length_closed_form():
    # a quarter circle of radius 5 sampled finely, and a straight line
    t = np.linspace(0, np.pi / 2, 2001)
    arc = np.stack([5 * np.cos(t), 5 * np.sin(t), 0 * t], 1)
    s = Strands.from_list([arc, line(7, 4.0)])
    np.testing.assert_allclose(s.arc_lengths(), [5 * np.pi / 2, 4.0], rtol=1e-6)


def test_resample_to_count_is_uniform_and_keeps_ends():
    s = Strands.from_list([line(3, 2.0), np.array([[0, 0, 0], [1, 0, 0], [1, 3, 0]])])
    r = s.resample(n_points=5)
    np.testing.assert_array_equal(r.counts, [5, 5])
    np.testing.assert_allclose(r.strand(0)[:, 0], [0, 0.5, 1.0, 1.5, 2.0], atol=1e-6)
    # L-shaped strand of length 4: samples at arc 0, 1, 2, 3, 4
    np.testing.assert_allclose(
        r.strand(1), [[0, 0, 0], [1, 0, 0], [1, 1, 0], [1, 2, 0], [1, 3, 0]], atol=1e-6
    )


def test_resample_to_spacing_and_attributes_interpolate():
    s = Strands.from_list([line(2, 1.0)], widths=[0.1, 0.3], colors=[[0, 0, 0], [1, 1, 1]])
    r = s.resample(spacing=0.25)
    assert r.counts[0] == 5
    np.testing.assert_allclose(r.widths, [0.1, 0.15, 0.2, 0.25, 0.3], atol=1e-6)
    np.testing.assert_allclose(r.colors[:, 0], [0, 0.25, 0.5, 0.75, 1.0], atol=1e-6)
    seg = np.linalg.norm(np.diff(r.strand(0), axis=0), axis=1)
    assert np.all(seg <= 0.25 + 1e-6)
    with pytest.raises(ValueError):
        s.resample()


def test_reverse_makes_the_other_end_the_root_and_clears_grounding():
    s = Strands.from_list(
        [line(3), line(4, 2.0, axis=1)],
        grounded=[True, True],
        root_uv=[[0.1, 0.2], [0.3, 0.4]],
        root_face=[4, 5],
    )
    r = s.reverse([True, False])
    np.testing.assert_allclose(r.roots[0], s.tips[0])
    np.testing.assert_allclose(r.strand(1), s.strand(1))
    assert list(r.grounded) == [False, True] and r.root_face[0] == -1 and np.isnan(r.root_uv[0]).all()
    assert r.reverse([True, False]).points.tolist() == s.points.tolist()


def test_tangents_point_from_root_to_tip():
    s = Strands.from_list([line(4, 3.0, axis=2)])
    np.testing.assert_allclose(s.tangents(), np.tile([0, 0, 1.0], (4, 1)), atol=1e-6)


def test_transform_scales_widths():
    s = Strands.from_list([line(2, 1.0)], widths=[1.0, 1.0])
    m = np.diag([10.0, 10.0, 10.0, 1.0])
    m[:3, 3] = [1, 2, 3]
    t = s.transformed(m)
    np.testing.assert_allclose(t.tips[0], [11, 2, 3])
    np.testing.assert_allclose(t.widths, [10, 10])


def test_undirected_orientation():
    from strandcap.core.conventions import undirected_angle_3d, undirected_angle_diff

    # 2D angles live in [0, pi): 10 and 170 degrees are 20 degrees apart, 0 and pi are equal
    np.testing.assert_allclose(undirected_angle_diff(np.radians(10), np.radians(170)), np.radians(20))
    np.testing.assert_allclose(undirected_angle_diff(0.0, np.pi), 0.0, atol=1e-12)
    np.testing.assert_allclose(undirected_angle_3d([1, 0, 0], [-1, 0, 0]), 0.0, atol=1e-7)
    np.testing.assert_allclose(undirected_angle_3d([1, 0, 0], [1, 1, 0]), np.pi / 4)
    np.testing.assert_allclose(undirected_angle_3d([1, 0, 0], [-1, 1, 0]), np.pi / 4)
