"""Where SC is lost (strandcap.eval.breakdown): closed-form cases on straight strands."""

import numpy as np
import pytest

from strandcap.core import Strands
from strandcap.eval import evaluate
from strandcap.eval.breakdown import CATEGORIES, breakdown_reference, sc_breakdown

TH = [(0.5, 20.0)]


def line(x0, x1, y=0.0, z=0.0, n=None):
    n = n or int(round((x1 - x0) / 0.1)) + 1
    return np.column_stack([np.linspace(x0, x1, n), np.full(n, y), np.full(n, z)])


GT = Strands.from_list([line(0, 10)])


def only(rows, category, value, tol=0.03):
    """The loss is all in ``category`` and equals ``value`` (GT-strand equivalents)."""
    (r,) = rows
    assert r.loss[category] == pytest.approx(value, abs=tol)
    rest = sum(v for c, v in r.loss.items() if c != category)
    assert rest == pytest.approx(0.0, abs=0.02)


# at 0.5 mm a strand covers the hair up to 0.5 mm beyond its end: a strand ending at x = 6 on
# the 10 mm hair loses (10 - 6.5) / 10 of it


def test_a_strand_broken_in_two_loses_its_tip_to_the_other():
    pred = Strands.from_list([line(0, 6), line(6.1, 10)])
    rows = sc_breakdown(pred, GT, TH, spacing=0.1)
    only(rows, "tip: best strand ends, another strand traces it", 0.35)
    assert rows[0].sc == pytest.approx(0.65, abs=0.03)


def test_a_short_strand_loses_the_rest_to_nothing():
    only(
        sc_breakdown(Strands.from_list([line(0, 6)]), GT, TH, spacing=0.1),
        "tip: best strand ends, nothing within d",
        0.35,
    )
    only(
        sc_breakdown(Strands.from_list([line(3, 10)]), GT, TH, spacing=0.1),
        "root: best strand ends, nothing within d",
        0.25,
    )


def test_a_strand_that_turns_away_leaves_the_tip():
    # along the hair to x = 6, then off at 45 degrees for 5 mm (0.5 mm off the hair at x = 6.5);
    # another strand covers 6.2-10
    turn = np.vstack([line(0, 6), line(6, 6, n=1) + np.linspace(0.1, 5, 50)[:, None] * [0.7071, 0.7071, 0]])
    pred = Strands.from_list([turn, line(6.2, 10, y=0.05)])
    # at 90 deg: at 20 deg the corner's tangent (22.5 deg, central differences) ends it earlier
    rows = sc_breakdown(pred, GT, [(0.5, 90.0)], spacing=0.1)
    only(rows, "tip: best strand leaves, another strand traces it", 0.35)


def test_a_detour_is_an_interior_loss():
    # along the hair, a 2 mm bump 1 mm off it between x = 4 and 6, back on it to 10: the hair
    # between 4.5 and 5.5 is more than 0.5 mm from it
    x = np.linspace(0, 10, 101)
    y = np.where((x > 4) & (x < 6), 1.0, 0.0)
    pred = Strands.from_list([np.column_stack([x, y, np.zeros_like(x)])])
    rows = sc_breakdown(pred, GT, [(0.5, 90.0)], spacing=0.1)
    only(rows, "interior: best strand leaves and returns, nothing within d", 0.1, tol=0.02)


def test_a_hair_only_neighbours_pass_is_not_traced():
    # the strand stops at x = 6 (covering the hair to 7 at 1 mm); a neighbouring hair 0.7 mm away
    # from x = 5 on is traced: at 1 mm it covers the rest, but nothing follows the hair itself
    pred = Strands.from_list([line(0, 6), line(5, 10, y=0.7)])
    gt = Strands.from_list([line(0, 10), line(5, 10, y=0.7)])
    (r,) = sc_breakdown(pred, gt, [(1.0, 90.0)], spacing=0.1)
    assert r.loss["tip: best strand ends, only neighbours within d"] == pytest.approx(0.3, abs=0.03)
    assert sum(r.loss.values()) == pytest.approx(0.3, abs=0.03)  # the neighbour's own hair: whole


def test_unmatched_and_sums():
    gt = Strands.from_list([line(0, 10), line(0, 10, y=20.0)])
    pred = Strands.from_list([line(0, 6), line(6.1, 10)])
    (r,) = sc_breakdown(pred, gt, TH)
    assert r.loss["unmatched"] == pytest.approx(1.0)
    assert r.places["unmatched"] == 1
    assert sum(r.loss.values()) == pytest.approx(r.n_gt * (1 - r.sc))


def test_fast_matches_reference_and_evaluate():
    rng = np.random.default_rng(0)
    gt = Strands.from_list(
        [np.cumsum(rng.normal(0, 0.25, (40, 3)), 0) + rng.uniform(0, 3, 3) for _ in range(30)]
    )
    polys = []
    for p in gt:
        cut = rng.integers(5, 35)
        polys += [
            p[:cut] + rng.normal(0, 0.05, (cut, 3)),
            p[cut + 2 :] + rng.normal(0, 0.05, (len(p) - cut - 2, 3)),
        ]
    pred = Strands.from_list(polys)
    for d, a in [(0.5, 20.0), (1.0, 90.0)]:
        (r,) = sc_breakdown(pred, gt, [(d, a)], spacing=d / 2)
        lost, sc = breakdown_reference(pred, gt, d, a, d / 2)
        assert np.allclose([r.loss[c] for c in CATEGORIES], lost, atol=1e-9)
        assert r.sc == pytest.approx(sc)
        exact = evaluate(pred, gt, [(d, a)], spacing=d / 2).scores[0].sc
        assert r.sc == pytest.approx(exact, abs=1e-9)  # the same test on the same samples
        (default,) = sc_breakdown(pred, gt, [(d, a)])
        # the evaluator's segments are float32 and the breakdown admits 1e-5 mm beyond d for it:
        # among 6,000 counted points one lies 3e-7 mm beyond 0.5 mm (1 / 222 of its strand)
        assert default.sc == pytest.approx(evaluate(pred, gt, [(d, a)]).scores[0].sc, abs=2e-4)
        assert r.sc < 0.95  # the cuts do cost SC


def test_a_record_with_the_breakdown_reads_back_as_an_evaluation():
    # reconstruct's metrics.json: the evaluation plus "sc_breakdown" (the demo reads it back)
    from strandcap.eval import Evaluation

    pred = Strands.from_list([line(0, 6)])
    record = evaluate(pred, GT, region="beard").to_dict()
    record["sc_breakdown"] = [r.to_dict() for r in sc_breakdown(pred, GT, region="beard")]
    assert Evaluation.from_dict(record).to_dict() == evaluate(pred, GT, region="beard").to_dict()


def test_loss_points_colour_each_gt_point_as_sc_counts_it():
    from strandcap.eval import LOSS_STATES, sc_loss_points

    # the hair split at x = 6: covered to 6.5 by its best strand, the rest by the other piece;
    # a second hair 3 mm away has a neighbour 0.3 mm off it for its first half and then none
    gt = Strands.from_list([line(0, 10), line(0, 10, y=3.0)])
    pred = Strands.from_list([line(0, 6), line(6.1, 10), line(0, 5, y=3.3)])
    pts, state = sc_loss_points(pred, gt, 0.5, 20.0, close_mm=0.2)
    assert len(LOSS_STATES) == 4 and pts.n_strands == 2 and len(state) == pts.n_points
    x = pts.points[:, 0]
    first = np.repeat([True, False], pts.counts)
    assert (state[first & (x < 6.4)] == 0).all() and (state[first & (x > 6.6)] == 1).all()
    # the second hair: its best strand (0.3 mm off) covers to x = 5.5 (it is within 0.5 mm);
    # beyond, nothing is within d
    assert (state[~first & (x < 5.4)] == 0).all() and (state[~first & (x > 5.6)] == 3).all()
    # the lost share, each point weighted as SC weighs it, is 1 - SC
    w = 1.0 / np.repeat(pts.counts, pts.counts)
    sc = evaluate(pred, gt, thresholds=[(0.5, 20.0)]).scores[0].sc
    assert 1.0 - (w * (state > 0)).sum() / gt.n_strands == pytest.approx(sc, abs=1e-9)
