"""Metrics with closed-form answers (issue 3)."""

import numpy as np
import pytest

from strandcap.core import Strands
from strandcap.eval import evaluate, format_table
from strandcap.eval.metrics import Evaluation, evaluate_reference


def wavy_strands(n=60, length=6.0, seed=0):
    """Smooth curved strands ~1 mm apart (no two closer than the thresholds)."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 1, 40)[:, None]
    polys = []
    for i in range(n):
        base = np.array([(i % 10) * 1.5, (i // 10) * 1.5, 0.0])
        bend = rng.uniform(-0.5, 0.5, 3)
        p = base + np.c_[0.3 * np.sin(3 * t), 0.2 * t, length * t] + bend * t**2
        polys.append(p)
    return Strands.from_list(polys)


def test_identical_strands_score_one_everywhere():
    gt = wavy_strands()
    ev = evaluate(gt, gt, region="eyebrow")
    for s in ev.scores:
        assert (s.precision, s.recall, s.f1, s.sc, s.root_accuracy) == pytest.approx((1, 1, 1, 1, 1))
    assert ev.strand_count_ratio == 1 and ev.length_wasserstein_mm == 0 and ev.length_hist_l1 == 0
    assert ev.total_length_ratio == pytest.approx(1.0)
    assert "F1" in format_table(ev)


def test_a_groom_with_every_hair_twice_scores_perfectly_but_twice_the_length():
    # duplicates sit on the hairs, so precision, recall and SC cannot see them; the length can
    gt = wavy_strands()
    twice = Strands.concatenate([gt, gt])
    ev = evaluate(twice, gt, region="eyebrow")
    for s in ev.scores:
        assert (s.f1, s.sc) == pytest.approx((1.0, 1.0))
    assert ev.total_length_ratio == pytest.approx(2.0)
    assert "total length ratio 2.000" in format_table(ev)
    # ... and the stacked share: all of it lies on another strand, none of the GT's
    assert ev.stacked_share == pytest.approx(1.0)
    assert ev.gt_stacked_share == pytest.approx(0.0)


def test_hairs_joined_end_to_end_score_perfectly_but_show_as_chained():
    # each pair of hairs on one line, the second rooted 0.3 mm past the first one's tip: one
    # strand through both covers both, so SC cannot see the join; the chained share does
    first = [np.c_[np.linspace(0, 5, 51), np.full(51, 1.5 * i), np.zeros(51)] for i in range(10)]
    second = [np.c_[np.linspace(5.3, 9, 38), np.full(38, 1.5 * i), np.zeros(38)] for i in range(10)]
    gt = Strands.from_list(first + second)
    joined = Strands.from_list(
        [np.c_[np.linspace(0, 9, 91), np.full(91, 1.5 * i), np.zeros(91)] for i in range(10)]
    )
    ev = evaluate(joined, gt, region="eyebrow")
    assert [s.sc for s in ev.scores] == pytest.approx([1.0, 1.0, 1.0], abs=0.02)
    assert (ev.chained_share, ev.hand_overs) == (1.0, 10)
    assert "chained" in format_table(ev)
    assert evaluate(gt, gt, region="eyebrow").chained_share == 0.0


def test_an_evaluation_record_from_before_the_length_ratio_still_reads():
    d = evaluate(wavy_strands(), wavy_strands(), region="eyebrow").to_dict()
    del d["total_length_ratio"]
    assert np.isnan(Evaluation.from_dict(d).total_length_ratio)


def test_shift_by_0_15_mm_fails_at_0_1_and_passes_at_0_2():
    # straight strands along z shifted along x: every point is exactly 0.15 mm away
    shift = np.array([0.15, 0.0, 0.0])
    gt_straight = Strands.from_list(
        [
            np.c_[np.full(30, (i % 10) * 1.5), np.full(30, (i // 10) * 1.5), np.linspace(0, 5, 30)]
            for i in range(40)
        ]
    )
    pred = gt_straight.replace(points=gt_straight.points + shift)
    ev = evaluate(pred, gt_straight, thresholds=[(0.1, 10), (0.2, 10)])
    assert ev.scores[0].f1 == 0.0
    assert ev.scores[1].f1 == pytest.approx(1.0)


def test_sc_and_recall_are_the_covered_fraction_of_the_hair_length():
    # a 10 mm hair, predicted over its first 5 mm: within 0.5 mm of the prediction lie its
    # first 5.5 mm, so SC and recall are 0.55 and precision is 1
    hair = np.c_[np.linspace(0, 10, 41), np.zeros(41), np.zeros(41)]
    half = np.c_[np.linspace(0, 5, 21), np.zeros(21), np.zeros(21)]
    gt, pred = Strands.from_list([hair]), Strands.from_list([half])
    (s,) = evaluate(pred, gt, thresholds=[(0.5, 30.0)]).scores
    assert (s.sc, s.recall, s.precision) == pytest.approx((0.55, 0.55, 1.0), abs=0.003)
    (r,) = evaluate_reference(pred, gt, thresholds=[(0.5, 30.0)]).scores
    assert (r.sc, r.recall, r.precision) == pytest.approx((s.sc, s.recall, s.precision), abs=1e-12)
    # counted every d (no subdivisions), both end points weigh a 21st of the hair: 12 of 21
    (coarse,) = evaluate(pred, gt, thresholds=[(0.5, 30.0)], subdivisions=1).scores
    assert coarse.sc == pytest.approx(12 / 21, abs=1e-9)


def test_a_kinked_groom_scored_against_itself_scores_one_exactly():
    # counted points lie on their own segments with the tangent interpolated there, so sharp
    # kinks (where a point's own chord and the segment's end tangents disagree) match too
    rng = np.random.default_rng(3)
    polys = [np.cumsum(rng.normal(0, 0.4, (12, 3)), 0) + 5.0 * i for i in range(20)]
    s = Strands.from_list(polys)
    for region in ("eyebrow", "beard"):
        for x in evaluate(s, s, region=region).scores:
            assert (x.precision, x.recall, x.sc, x.root_accuracy) == (1.0, 1.0, 1.0, 1.0)


def test_counted_points_split_each_segment_evenly():
    from strandcap.eval.metrics import _Points, _Samples

    s = wavy_strands(4, length=2.0)
    samples = _Samples(s, 0.3)
    pts = _Points(samples, 1, 3, 4)
    for j, g in enumerate((1, 2)):
        p = samples.points[samples.offsets[g] : samples.offsets[g + 1]]
        t = samples.tangents[samples.offsets[g] : samples.offsets[g + 1]]
        w = np.linspace(0, 1, 5)[:-1, None]
        want_p = np.vstack([(1 - w) * a + w * b for a, b in zip(p[:-1], p[1:], strict=True)] + [p[-1:]])
        want_t = np.vstack([(1 - w) * a + w * b for a, b in zip(t[:-1], t[1:], strict=True)] + [t[-1:]])
        want_t /= np.linalg.norm(want_t, axis=1, keepdims=True)
        got = slice(pts.offsets[j], pts.offsets[j + 1])
        np.testing.assert_allclose(pts.points[got], want_p, atol=1e-12)
        np.testing.assert_allclose(pts.tangents[got], want_t, atol=1e-12)


def test_copy_cut_into_four_pieces_keeps_f1_and_has_sc_near_quarter():
    gt = wavy_strands()
    pieces = []
    for st in gt:
        # cut at shared points so the pieces cover the strand without gaps
        for k in range(4):
            pieces.append(st[k * 10 - (k > 0) : (k + 1) * 10])
    pred = Strands.from_list(pieces)
    ev = evaluate(pred, gt, thresholds=[(0.1, 10)])
    s = ev.scores[0]
    assert s.f1 == pytest.approx(1.0)
    assert 0.2 < s.sc < 0.32
    assert s.root_accuracy == pytest.approx(1.0)
    assert ev.strand_count_ratio == 4


def test_root_accuracy_reads_the_running_direction_of_a_short_tip_piece():
    # a prediction that only covers the last 0.3 mm of each GT strand still runs root -> tip
    gt = Strands.from_list(
        [np.column_stack([np.linspace(0, 10, 41), np.full(41, y), np.zeros(41)]) for y in (0, 5)]
    )
    tip = Strands.from_list([gt.strand(i)[-2:] for i in range(2)])
    for pred, want in ((tip, 1.0), (tip.reverse(), 0.0)):
        for ev in (evaluate(pred, gt, region="eyebrow"), evaluate_reference(pred, gt, region="eyebrow")):
            assert [s.root_accuracy for s in ev.scores] == [want] * 3


def test_reversed_strands_have_root_accuracy_zero():
    gt = wavy_strands()
    ev = evaluate(gt.reverse(), gt, region="eyebrow")
    for s in ev.scores:
        assert s.f1 == pytest.approx(1.0) and s.sc == pytest.approx(1.0)
        assert s.root_accuracy == 0.0


def test_angle_threshold_rejects_crossing_strands():
    gt = Strands.from_list([np.c_[np.linspace(0, 5, 50), np.zeros(50), np.zeros(50)]])
    # same place, crossing at 45 degrees: close in distance only near the crossing point
    c = np.linspace(-2, 2, 50)
    pred = Strands.from_list([np.c_[2.5 + c, c, np.zeros(50)]])
    ev = evaluate(pred, gt, thresholds=[(0.5, 10), (0.5, 50)])
    assert ev.scores[0].recall == 0.0
    assert ev.scores[1].recall > 0.0


def test_dense_neighbourhoods_do_not_lose_matches():
    # 400 parallel strands 0.01 mm apart: every point has more than K candidates in range
    z = np.linspace(0, 2, 21)
    gt = Strands.from_list([np.c_[np.full(21, 0.01 * i), np.zeros(21), z] for i in range(400)])
    ev = evaluate(gt, gt, thresholds=[(0.1, 10)])
    assert ev.scores[0].sc == pytest.approx(1.0) and ev.scores[0].f1 == pytest.approx(1.0)


def test_empty_prediction_scores_zero():
    gt = wavy_strands(5)
    ev = evaluate(Strands.empty(), gt, region="beard")
    assert all(s.recall == 0 and s.f1 == 0 and s.sc == 0 for s in ev.scores)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_compiled_matcher_agrees_with_the_all_pairs_reference(seed):
    from strandcap.eval.metrics import evaluate_reference

    rng = np.random.default_rng(seed)
    gt = wavy_strands(12, length=3.0, seed=seed)
    # a messy prediction: noisy, some reversed, some cut, some missing, some extra
    pred = gt.replace(points=gt.points + rng.normal(0, 0.08, gt.points.shape))
    pred = pred.reverse(rng.random(pred.n_strands) < 0.3)
    pieces = [p[: len(p) // 2 + 1] for p in pred[:4]] + [p[len(p) // 2 :] for p in pred[:4]]
    pred = Strands.concatenate([pred[6:], Strands.from_list(pieces), wavy_strands(3, seed=9)])
    th = [(0.1, 10), (0.3, 30), (1.0, 90)]
    fast = evaluate(pred, gt, thresholds=th, spacing=0.1, subdivisions=3)
    ref = evaluate_reference(pred, gt, thresholds=th, spacing=0.1, subdivisions=3)
    # each threshold's own spacing (d), two counted points per segment
    fast_default = evaluate(pred, gt, thresholds=th, subdivisions=2)
    ref_default = evaluate_reference(pred, gt, thresholds=th, subdivisions=2)
    for f, r in zip(fast.scores + fast_default.scores, ref.scores + ref_default.scores, strict=True):
        assert (f.precision, f.recall, f.sc) == pytest.approx((r.precision, r.recall, r.sc), abs=1e-12)
        assert f.root_accuracy == pytest.approx(r.root_accuracy, abs=1e-12, nan_ok=True)


def test_scoring_in_many_chunks_gives_the_scores_of_one(monkeypatch):
    import strandcap.eval.metrics as metrics

    rng = np.random.default_rng(3)
    gt = wavy_strands(30, length=4.0, seed=3)
    pred = gt.replace(points=gt.points + rng.normal(0, 0.08, gt.points.shape))
    pred = Strands.concatenate([pred[5:].reverse(rng.random(25) < 0.3), wavy_strands(4, seed=8)])
    th = [(0.1, 10), (0.3, 30), (1.0, 90)]
    whole = evaluate(pred, gt, thresholds=th)
    monkeypatch.setattr(metrics, "COUNT_CHUNK", 50)  # a few strands a chunk
    assert len(metrics._chunks(metrics._Samples(gt, 0.1), metrics.COUNT_SUBDIVISIONS)) > 5
    chunked = evaluate(pred, gt, thresholds=th)
    for w, c in zip(whole.scores, chunked.scores, strict=True):
        assert (w.precision, w.recall, w.sc, w.root_accuracy) == (
            c.precision,
            c.recall,
            c.sc,
            c.root_accuracy,
        )


def test_compiled_sample_arrays_match_polyline_reference():
    from strandcap.core import polyline
    from strandcap.eval.metrics import _Samples

    gt = wavy_strands(7, seed=3)
    s = _Samples(gt, 0.2)
    np.testing.assert_allclose(s.tangents, polyline.tangents(s.points, s.offsets), atol=1e-12)
    np.testing.assert_array_equal(s.strand, polyline.strand_index(s.offsets))
    last = np.zeros(len(s.points), bool)
    last[s.offsets[1:] - 1] = True
    np.testing.assert_array_equal(s.seg_a, s.points[~last])
    np.testing.assert_array_equal(s.seg_b, s.points[np.flatnonzero(~last) + 1])


def test_a_full_face_scores_each_region_at_its_thresholds_and_beard_family_strands_score_each_other():
    from strandcap.core import region_code
    from strandcap.eval import evaluate_by_region

    x = np.linspace(0.0, 8.0, 41)
    brow = [np.stack([x, np.full_like(x, k), np.zeros_like(x)], 1) for k in range(3)]
    beard = [np.stack([x, np.full_like(x, 20.0 + k), np.zeros_like(x)], 1) for k in range(3)]
    codes = np.array([region_code("eyebrow")] * 3 + [region_code("beard")] * 3, np.int8)
    gt = Strands.from_list(brow + beard, region=codes)
    # the prediction calls the beard's strands mustache (as a labelled mesh may) and shifts the
    # brow by 0.15 mm: off at the brow's 0.1 mm threshold, within the beard's 0.5 mm
    pred_codes = np.where(codes == region_code("beard"), region_code("mustache"), codes).astype(np.int8)
    shifted = [p + [0.0, 0.15, 0.0] for p in brow] + beard
    scores = evaluate_by_region(Strands.from_list(shifted, region=pred_codes), gt)
    assert list(scores) == ["eyebrow", "beard"]
    assert [s.distance_mm for s in scores["eyebrow"].scores] == [0.1, 0.2, 0.5]
    assert scores["eyebrow"].scores[0].f1 == 0.0 and scores["eyebrow"].scores[1].f1 == pytest.approx(1.0)
    assert all(s.f1 == pytest.approx(1.0) and s.sc == pytest.approx(1.0) for s in scores["beard"].scores)


def test_loss_points_of_a_full_face_take_each_region_at_its_loosest_threshold():
    from strandcap.core import region_code
    from strandcap.eval import evaluate_by_region
    from strandcap.eval.by_region import sc_loss_points_by_region

    x = np.linspace(0.0, 8.0, 41)
    brow = [np.stack([x, np.full_like(x, 3.0 * k), np.zeros_like(x)], 1) for k in range(3)]
    beard = [np.stack([x, np.full_like(x, 20.0 + 3.0 * k), np.zeros_like(x)], 1) for k in range(3)]
    codes = np.array([region_code("eyebrow")] * 3 + [region_code("beard")] * 3, np.int8)
    gt = Strands.from_list(brow + beard, region=codes)
    # the brow shifted 0.7 mm (off at its loosest 0.5 mm), the beard 0.7 mm too (within its 1 mm);
    # the beard's strands called mustache, which scores the beard
    pred_codes = np.where(codes == region_code("beard"), region_code("mustache"), codes).astype(np.int8)
    pred = Strands.from_list([p + [0.0, 0.7, 0.0] for p in brow + beard], region=pred_codes)
    pts, state = sc_loss_points_by_region(pred, gt)
    assert pts.n_strands == 6 and len(state) == pts.n_points
    is_brow = np.repeat(np.arange(6) < 3, pts.counts)
    assert (state[is_brow] == 3).all() and (state[~is_brow] == 0).all()
    scores = evaluate_by_region(pred, gt)
    assert scores["eyebrow"].scores[-1].sc == 0.0 and scores["beard"].scores[-1].sc == pytest.approx(1.0)
