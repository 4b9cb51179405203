"""Doubled hair (strandcap.eval.doubling): closed-form cases and the fast path against the
reference."""

import numpy as np
import pytest

from strandcap.core import Strands
from strandcap.eval.doubling import doubling


def _line(x: float, y0: float, y1: float, z: float = 0.0) -> np.ndarray:
    y = np.linspace(y0, y1, int(round((y1 - y0) / 0.05)) + 1)
    return np.column_stack([np.full_like(y, x), y, np.full_like(y, z)]).astype(np.float32)


def test_each_hair_traced_once_is_covered_and_not_doubled():
    # two touching hairs 0.05 mm apart: the stacked share would call them stacked
    gt = Strands.from_list([_line(0.0, 0.0, 4.0), _line(0.05, 0.0, 4.0)])
    pred = Strands.from_list([_line(0.005, 0.0, 4.0), _line(0.045, 0.0, 4.0)])
    d = doubling(pred, gt)
    assert d.covered == pytest.approx(1.0)
    assert d.doubled == pytest.approx(0.0)


def test_one_hair_traced_twice_over_half_its_length():
    gt = Strands.from_list([_line(0.0, 0.0, 4.0), _line(1.0, 0.0, 4.0)])
    # hair 0 traced whole, and again (0.02 mm aside) over its first half; hair 1 not at all
    pred = Strands.from_list([_line(0.0, 0.0, 4.0), _line(0.02, 0.0, 2.0)])
    d = doubling(pred, gt)
    assert d.covered == pytest.approx(0.5, abs=0.01)
    assert d.doubled == pytest.approx(0.25, abs=0.02)


def test_a_strand_across_the_hair_is_not_attributed_to_it():
    gt = Strands.from_list([_line(0.0, 0.0, 4.0)])
    cross = np.column_stack([np.linspace(-1, 1, 41), np.full(41, 2.0), np.zeros(41)]).astype(np.float32)
    d = doubling(Strands.from_list([_line(0.0, 0.0, 4.0), cross]), gt)
    assert d.covered == pytest.approx(1.0)
    assert d.doubled == pytest.approx(0.0)


def test_empty_sets():
    gt = Strands.from_list([_line(0.0, 0.0, 1.0)])
    empty = Strands.from_list([])
    assert doubling(empty, gt).covered == 0.0
    assert doubling(gt, empty).doubled == 0.0


@pytest.mark.parametrize("chunk", [None, 37])  # 37: the pair search split across strands
def test_fast_path_agrees_with_reference(chunk, monkeypatch):
    if chunk:
        import importlib  # the package's name ``doubling`` is the function

        monkeypatch.setattr(importlib.import_module("strandcap.eval.doubling"), "PAIR_CHUNK", chunk)
    rng = np.random.default_rng(3)
    hairs, pred = [], []
    for i in range(12):
        base = np.array([0.08 * i, 0.0, 0.0])
        t = np.linspace(0, 3, 61)[:, None]
        hair = base + t * np.array([0.02 * rng.normal(), 1.0, 0.0]) + 0.05 * np.sin(t) * np.array([0, 0, 1.0])
        hairs.append(hair.astype(np.float32))
        for _ in range(rng.integers(0, 3)):
            lo, hi = sorted(rng.integers(0, 61, 2))
            if hi - lo > 3:
                pred.append((hair[lo:hi] + rng.normal(0, 0.02, (hi - lo, 3))).astype(np.float32))
    gt, pr = Strands.from_list(hairs), Strands.from_list(pred)
    fast, ref = doubling(pr, gt), doubling(pr, gt, reference=True)
    assert fast.covered == pytest.approx(ref.covered)
    assert fast.doubled == pytest.approx(ref.doubled)
    assert 0 < fast.doubled < fast.covered < 1


def test_a_coarse_footprint_counts_within_a_pixel():
    from strandcap.eval.doubling import DOUBLING_RADIUS_MM, Doubling, doubling_radius

    assert doubling_radius(None) == DOUBLING_RADIUS_MM
    assert doubling_radius(0.03) == DOUBLING_RADIUS_MM  # finer pixels keep the default
    assert doubling_radius(0.22) == pytest.approx(0.22)
    # a second trace 0.15 mm aside (a 0.22 mm pixel's scatter) counts only within that pixel
    gt = Strands.from_list([_line(0.0, 0.0, 4.0), _line(1.0, 0.0, 4.0)])
    pred = Strands.from_list([_line(0.0, 0.0, 4.0), _line(0.15, 0.0, 4.0)])
    fine, coarse = doubling(pred, gt), doubling(pred, gt, radius_mm=doubling_radius(0.22))
    assert fine.doubled == pytest.approx(0.0) and fine.radius_mm == DOUBLING_RADIUS_MM
    assert coarse.doubled == pytest.approx(0.5, abs=0.01) and coarse.radius_mm == pytest.approx(0.22)
    # the attribution reach scales with the radius: 0.15 mm for 0.06 mm, as before
    assert doubling(pred, gt, reach_mm=0.15) == fine
    # a record reads back (metrics.json, the report and the demo read it)
    assert Doubling.from_dict(coarse.to_dict()) == coarse
    assert "50.0% by two or more" in coarse.summary() and "0.22 mm" in coarse.summary()
