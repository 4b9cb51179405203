"""Stage II end to end: filter -> split -> mean-shift -> trace -> stitch (paper section 3.2).

:class:`TracingConfig` composes the step configs with region presets; :func:`trace_gaussians`
runs them and reports each step (name, seconds, a short figure) to an optional callback, which
is how the CLI shows progress per step and the benchmarks collect timings.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from strandcap.core import GaussianSet, HeadMesh, Strands
from strandcap.stages.tracing.euler import TRACE_PRESETS, TraceConfig, trace
from strandcap.stages.tracing.filtering import (
    FilterConfig,
    MeanShiftConfig,
    filter_mask,
    mean_shift,
    split_needles,
)
from strandcap.stages.tracing.stitching import StitchConfig, stitch

log = logging.getLogger(__name__)

#: ``on_step(name, seconds, summary)`` after every step.
StepCallback = Callable[[str, float, str], None]


@dataclass
class TracingConfig:
    """Stage II.

    Attributes:
        region: hair region whose tracing preset applies (eyelash: 0.1 mm steps).
        filter: opacity / effective-rank / inside-mesh filtering and needle splitting.
        mean_shift: opacity-weighted mean-shift consolidation.
        trace: Euler tracing; None takes ``TRACE_PRESETS[region]``.
        stitch: EnclosedPrune / TipLink / OverlapMerge rounds.
    """

    region: str = "beard"
    filter: FilterConfig = field(default_factory=FilterConfig)
    mean_shift: MeanShiftConfig = field(default_factory=MeanShiftConfig)
    trace: TraceConfig | None = None
    stitch: StitchConfig = field(default_factory=StitchConfig)

    def trace_config(self) -> TraceConfig:
        if self.trace is not None:
            return self.trace
        if self.region not in TRACE_PRESETS:
            raise ValueError(f"unknown region {self.region!r}; expected one of {', '.join(TRACE_PRESETS)}")
        return TRACE_PRESETS[self.region]


def trace_gaussians(
    g: GaussianSet,
    mesh: HeadMesh | None = None,
    cfg: TracingConfig | None = None,
    query=None,
    on_step: StepCallback | None = None,
) -> Strands:
    """Strands (ungrounded, arbitrary point order) from stage-I Gaussians (mm).

    Args:
        g: the Gaussians (any count; millions are fine).
        mesh: head mesh for the inside-mesh filter (skipped if None and no ``query``).
        cfg: stage II configuration.
        query: a prebuilt ``MeshQuery`` of ``mesh``.
        on_step: called after each step with its name, seconds and a short summary.
    """
    cfg = cfg or TracingConfig()
    tcfg = cfg.trace_config()
    if query is None and mesh is not None and cfg.filter.remove_inside_mesh:
        from strandcap.geometry import MeshQuery

        query = MeshQuery(mesh)
    t = time.perf_counter()

    def done(name: str, summary: str) -> None:
        nonlocal t
        now = time.perf_counter()
        log.info("%-10s %6.2f s  %s", name, now - t, summary)
        if on_step is not None:
            on_step(name, now - t, summary)
        t = now

    keep = filter_mask(g, cfg.filter, query)
    done("filter", f"{int(keep.sum())} of {len(g)} Gaussians kept")
    pts = split_needles(g.subset(keep), cfg.filter)
    done("split", f"{len(pts)} points")
    pts = mean_shift(pts, cfg.mean_shift)
    done("mean-shift", f"{len(pts)} points consolidated")
    s = trace(pts, tcfg)
    done("trace", f"{s.n_strands} strands")
    s = stitch(s, cfg.stitch)
    done("stitch", f"{s.n_strands} strands")
    return s
