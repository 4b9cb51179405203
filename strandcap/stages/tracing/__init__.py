"""Stage II: from Gaussians to strands (paper section 3.2). Filtering and consolidation are in
place; tracing and stitching follow."""

from strandcap.stages.tracing.filtering import (
    FilterConfig,
    MeanShiftConfig,
    OrientedPoints,
    effective_rank,
    filter_mask,
    mean_shift,
    split_needles,
)

__all__ = [
    "FilterConfig",
    "MeanShiftConfig",
    "OrientedPoints",
    "effective_rank",
    "filter_mask",
    "mean_shift",
    "split_needles",
]
