"""Stage II: from Gaussians to strands (paper section 3.2): filtering, needle splitting and
opacity-weighted mean-shift (II.1), crossing-aware Euler tracing (II.2) and TipLink stitching
(II.3, with EnclosedPrune; OverlapMerge is still to come)."""

from strandcap.stages.tracing.filtering import (
    FilterConfig,
    MeanShiftConfig,
    OrientedPoints,
    effective_rank,
    filter_mask,
    mean_shift,
    split_needles,
)
from strandcap.stages.tracing.stitch import StitchConfig, enclosed_prune, stitch
from strandcap.stages.tracing.trace import TRACE_PRESETS, TraceConfig, trace

__all__ = [
    "TRACE_PRESETS",
    "FilterConfig",
    "StitchConfig",
    "TraceConfig",
    "MeanShiftConfig",
    "OrientedPoints",
    "effective_rank",
    "enclosed_prune",
    "filter_mask",
    "mean_shift",
    "split_needles",
    "stitch",
    "trace",
]
