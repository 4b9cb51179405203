"""Stages II+III give the same groom bit for bit whatever the thread count: the compiled kernels'
parallel loops each write their own rows, and every reduction runs in one order."""

import numba
import numpy as np
import pytest

from strandcap.stages.grounding import GroundingConfig, ground
from strandcap.stages.tracing import TracingConfig, smooth_after_grounding, trace_gaussians
from strandcap.synth.gaussians import gaussians_from_strands
from strandcap.synth.grooms import make_groom


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs numba with two threads")
@pytest.mark.parametrize("region, groom, count", [("eyebrow", "eyebrow", 150), ("beard", "beard", 120)])
def test_the_groom_is_the_same_with_one_thread_or_two(skin, query, region, groom, count):
    gt = make_groom(groom, skin, seed=3, count=count)
    g = gaussians_from_strands(gt, skin, seed=3)
    cfg = TracingConfig(region=region)
    before = numba.get_num_threads()
    grooms = []
    try:
        for threads in (1, 2):
            numba.set_num_threads(threads)
            s = trace_gaussians(g, skin, cfg, query)
            s = ground(s, skin, (0.0, -1.0, 0.0), GroundingConfig(region=region), query)
            grooms.append(smooth_after_grounding(s, cfg))
    finally:
        numba.set_num_threads(before)
    one, two = grooms
    assert one.n_strands > 10
    np.testing.assert_array_equal(one.offsets, two.offsets)
    np.testing.assert_array_equal(one.points, two.points)
    np.testing.assert_array_equal(one.root_face, two.root_face)
