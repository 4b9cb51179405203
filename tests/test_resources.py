"""The memory check before stages II+III (strandcap.resources)."""

import logging

import numpy as np
import pytest

from strandcap.core import GaussianSet
from strandcap.resources import (
    REFUSE_RATIO,
    WARN_SHARE,
    MemoryLimitError,
    check_memory,
    memory_ceiling_bytes,
    trace_peak_bytes,
)
from strandcap.stages.tracing import FilterConfig
from strandcap.stages.tracing.filtering import split_counts, split_needles

GB = 2**30


def test_check_memory_refuses_warns_or_passes_by_the_ceiling(caplog):
    with pytest.raises(MemoryLimitError, match=r"the step would need about 13.0 GB .* leaves 10 GB"):
        check_memory(13 * GB, "the step", ceiling_bytes=10 * GB)
    assert REFUSE_RATIO * 10 > 12.4  # 12.4 GB of 10 is a warning, not a refusal
    with caplog.at_level(logging.WARNING, logger="strandcap.resources"):
        check_memory(12.4 * GB, "the step", ceiling_bytes=10 * GB)
    assert "may need about 12.4 GB" in caplog.text
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="strandcap.resources"):
        check_memory((WARN_SHARE - 0.01) * 10 * GB, "the step", ceiling_bytes=10 * GB)
    assert caplog.text == ""


def test_the_check_can_be_turned_off_and_the_ceiling_capped(monkeypatch):
    monkeypatch.setenv("STRANDCAP_MEMORY_CHECK", "off")
    check_memory(1e15, "the step", ceiling_bytes=GB)  # no error
    monkeypatch.delenv("STRANDCAP_MEMORY_CHECK")
    monkeypatch.setenv("STRANDCAP_MEMORY_LIMIT_GB", "0.5")
    assert memory_ceiling_bytes() <= GB // 2
    monkeypatch.setenv("STRANDCAP_MEMORY_LIMIT_GB", "-1")
    with pytest.raises(Exception, match="must be above 0"):
        memory_ceiling_bytes()


def test_the_estimate_counts_the_points_split_needles_makes():
    scales = np.array([[0.25, 0.02, 0.02], [1.0, 0.02, 0.02], [0.02, 0.25, 0.02]])
    quats = np.tile([1.0, 0, 0, 0], (3, 1))
    g = GaussianSet.from_activated(np.zeros((3, 3)), scales, quats, np.full(3, 0.9))
    n = split_counts(g, FilterConfig())
    np.testing.assert_array_equal(n, [6, 21, 6])
    assert len(split_needles(g, FilterConfig())) == n.sum()
    # at or above the measured peaks: 4.42M split points 1.40 GB, 0.68M 0.43 GB
    assert trace_peak_bytes(4_423_751) > 1.40 * GB and trace_peak_bytes(677_840) > 0.43 * GB
