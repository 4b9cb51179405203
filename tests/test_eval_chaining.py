"""Chained hair: closed-form cases, and the compiled pass against the reference."""

import numpy as np
import pytest

from strandcap.core import Strands
from strandcap.eval.chaining import (
    ChainLabels,
    chaining,
    chaining_reference,
    cut_at_hand_overs,
    strand_hand_overs,
)


def line(start, direction, length, n=51):
    d = np.asarray(direction, np.float64)
    d /= np.linalg.norm(d)
    return np.asarray(start, np.float64) + np.linspace(0, length, n)[:, None] * d


# two hairs on one line, the second rooted 0.4 mm past the first one's tip
HAIR_A = line([0, 0, 0], [1, 0, 0], 5.0)
HAIR_B = line([5.4, 0, 0], [1, 0, 0], 4.6)


@pytest.mark.parametrize("count", [chaining, chaining_reference])
def test_a_strand_running_from_one_hair_on_along_the_next_is_one_hand_over(count):
    gt = Strands.from_list([HAIR_A, HAIR_B])
    joined = line([0, 0.02, 0], [1, 0, 0], 10.0)
    got = count(Strands.from_list([joined]), gt)
    assert (got.n_strands, got.chained_strands, got.hand_overs) == (1, 1, 1)
    assert got.chained_share == 1.0
    assert count(Strands.from_list([joined[::-1]]), gt).hand_overs == 1  # either way along it
    # the same hairs as two strands: no hand-over
    apart = count(Strands.from_list([HAIR_A + [0, 0.02, 0], HAIR_B + [0, 0.02, 0]]), gt)
    assert (apart.chained_strands, apart.hand_overs, apart.chained_share) == (0, 0, 0.0)
    assert count(gt, gt).hand_overs == 0


@pytest.mark.parametrize("count", [chaining, chaining_reference])
def test_three_hairs_in_a_row_are_two_hand_overs_of_one_strand(count):
    hair_c = line([10.3, 0, 0], [1, 0, 0], 4.0)
    gt = Strands.from_list([HAIR_A, HAIR_B, hair_c])
    pred = Strands.from_list([line([0, 0, 0], [1, 0, 0], 14.3, 144), HAIR_A + [0, 5, 0]])
    got = count(pred, gt)
    assert (got.n_strands, got.chained_strands, got.hand_overs) == (2, 1, 2)
    assert strand_hand_overs(pred, gt).tolist() == [2, 0]


@pytest.mark.parametrize("count", [chaining, chaining_reference])
def test_changing_hairs_mid_way_is_not_a_hand_over(count):
    # two parallel 10 mm hairs 0.3 mm apart; the strand follows one to x = 5, then the other
    a = line([0, 0, 0], [1, 0, 0], 10.0, 101)
    b = line([0, 0.3, 0], [1, 0, 0], 10.0, 101)
    path = np.vstack([a[:50], b[51:]])
    got = count(Strands.from_list([path]), Strands.from_list([a, b]))
    assert got.hand_overs == 0
    # but leaving a at its tip onto b where b starts is: b rooted at x = 10.3 beside a's line
    b2 = line([10.3, 0.3, 0], [1, 0, 0], 5.0)
    path = np.vstack([a, b2])
    assert count(Strands.from_list([path]), Strands.from_list([a, b2])).hand_overs == 1


def test_a_crossing_hair_does_not_label_the_strand():
    gt = Strands.from_list([HAIR_A, HAIR_B, line([2.5, -3, 0], [0, 1, 0], 6.0)])  # a hair across A
    got = chaining(Strands.from_list([HAIR_A]), gt)
    assert got.hand_overs == 0


def test_cutting_at_the_hand_overs_gives_back_the_hairs():
    gt = Strands.from_list([HAIR_A, HAIR_B])
    cut = cut_at_hand_overs(Strands.from_list([line([0, 0, 0], [1, 0, 0], 10.0)]), gt)
    assert cut.n_strands == 2
    lengths = np.sort(cut.arc_lengths())
    # one 0.1 mm sample is dropped at the cut, midway across the 0.4 mm gap
    assert lengths == pytest.approx([4.7, 5.1], abs=0.11)
    assert chaining(cut, gt).hand_overs == 0
    # a groom without chains comes back whole (resampled)
    same = cut_at_hand_overs(gt, gt)
    assert same.n_strands == 2
    assert np.allclose(np.sort(same.arc_lengths()), np.sort(gt.arc_lengths()), atol=1e-4)


def test_compiled_pass_matches_the_reference_on_a_random_groom():
    rng = np.random.default_rng(5)
    hairs = []
    for _ in range(80):
        start = rng.uniform(0, 3, 3) * [4, 1, 0.2]
        d = np.array([1.0, 0, 0]) + rng.normal(0, 0.15, 3)
        hairs.append(line(start, d, rng.uniform(2, 6), 31) + rng.normal(0, 0.03, (31, 3)).cumsum(0))
    gt = Strands.from_list(hairs)
    # predictions: hairs joined in pairs at their nearest ends, with noise, and some alone
    pred = []
    for i in range(0, 60, 2):
        a, b = hairs[i], hairs[i + 1]
        pred.append(np.vstack([a, b]) + rng.normal(0, 0.02, (62, 3)))
    pred += [h + rng.normal(0, 0.02, h.shape) for h in hairs[60:]]
    s = Strands.from_list(pred)
    for radius, angle in ((0.1, 10.0), (0.3, 30.0)):
        labels = ChainLabels(radius_mm=radius, angle_deg=angle)
        assert chaining(s, gt, labels) == chaining_reference(s, gt, labels)
    assert chaining(s, gt, ChainLabels(radius_mm=0.3, angle_deg=30.0)).hand_overs > 0
    assert ChainLabels.at(0.5, 20.0) == ChainLabels(radius_mm=0.5, angle_deg=20.0, spacing_mm=0.25)
