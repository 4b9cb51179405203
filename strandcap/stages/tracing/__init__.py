"""Stage II: from Gaussians to strands (paper section 3.2): filtering, needle splitting and
opacity-weighted mean-shift (II.1; beards first re-aim their single-point needles), with
directions re-triangulated from the orientation maps when they are given (II.0, strandcap's
addition for coarse pixel footprints), crossing-aware Euler tracing (II.2), TipLink stitching
(II.3: EnclosedPrune, TipLink, OverlapMerge) and, at coarse pixel footprints, smoothing along
the strands (II.4, strandcap's addition)."""

from strandcap.stages.tracing.euler import TRACE_PRESETS, TraceConfig, trace
from strandcap.stages.tracing.filtering import (
    MEAN_SHIFT_PRESETS,
    FilterConfig,
    MeanShiftConfig,
    OrientedPoints,
    effective_rank,
    filter_mask,
    mean_shift,
    reaim_single_points,
    reaim_single_points_reference,
    split_needles,
)
from strandcap.stages.tracing.pipeline import (
    TRACE_STEPS,
    TracingConfig,
    adapt_to_footprint,
    footprint_mm_per_px,
    smooth_after_grounding,
    trace_gaussians,
)
from strandcap.stages.tracing.reorient import (
    OrientationEvidence,
    ReorientConfig,
    reorient,
    reorient_gaussians,
    reorient_reference,
)
from strandcap.stages.tracing.smoothing import SMOOTH_PRESETS, SmoothConfig, smooth_strands
from strandcap.stages.tracing.stitching import (
    STITCH_PRESETS,
    StitchConfig,
    enclosed_prune,
    overlap_merge,
    stitch,
)

__all__ = [
    "TRACE_STEPS",
    "TRACE_PRESETS",
    "MEAN_SHIFT_PRESETS",
    "STITCH_PRESETS",
    "SMOOTH_PRESETS",
    "adapt_to_footprint",
    "footprint_mm_per_px",
    "FilterConfig",
    "StitchConfig",
    "TraceConfig",
    "MeanShiftConfig",
    "OrientedPoints",
    "OrientationEvidence",
    "ReorientConfig",
    "reorient",
    "reorient_gaussians",
    "reorient_reference",
    "effective_rank",
    "enclosed_prune",
    "overlap_merge",
    "filter_mask",
    "mean_shift",
    "reaim_single_points",
    "reaim_single_points_reference",
    "split_needles",
    "stitch",
    "SmoothConfig",
    "smooth_strands",
    "smooth_after_grounding",
    "trace",
    "trace_gaussians",
    "TracingConfig",
]
