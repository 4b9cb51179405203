"""Stage II end to end: filter -> split -> mean-shift -> trace -> stitch (paper section 3.2).

:class:`TracingConfig` composes the step configs with region presets; :func:`trace_gaussians`
runs them and reports each step (name, seconds, a short figure) to an optional callback, which
is how the CLI shows progress per step and the benchmarks collect timings. With
``region="auto"`` every hair region of a labelled head mesh is traced with its own preset
(``regions.py``: step "regions").
"""

from __future__ import annotations

import dataclasses
import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from strandcap.config_checks import value_problems
from strandcap.core import HAIR_REGIONS, Cameras, GaussianSet, HeadMesh, Strands, region_code
from strandcap.geometry.hair_regions import FALLBACK_REGION, require_region_labels, strand_region_codes
from strandcap.resources import check_memory, trace_peak_bytes
from strandcap.stages.tracing.euler import TRACE_PRESETS, TraceConfig, trace
from strandcap.stages.tracing.filtering import (
    MEAN_SHIFT_PRESETS,
    FilterConfig,
    MeanShiftConfig,
    filter_mask,
    filter_tests,
    mean_shift,
    needle_span_mm,
    reaim_single_points,
    split_counts,
    split_needles,
)
from strandcap.stages.tracing.regions import gaussian_region_codes
from strandcap.stages.tracing.reorient import OrientationEvidence, ReorientConfig, reorient_gaussians
from strandcap.stages.tracing.smoothing import SMOOTH_PRESETS, SmoothConfig, smooth_strands
from strandcap.stages.tracing.stitching import STITCH_PRESETS, StitchConfig, stitch

log = logging.getLogger(__name__)

#: The steps :func:`trace_gaussians` reports, in order (skipped ones are reported too).
TRACE_STEPS = ("filter", "reorient", "split", "mean-shift", "trace", "stitch", "regions")
#: The regions ``TracingConfig(region="auto")`` tells apart (as stage III's).
TRACING_REGIONS = ("eyelash", "eyebrow", "mustache", "stubble", "beard")

#: ``on_step(name, seconds, summary)`` after every step.
StepCallback = Callable[[str, float, str], None]


#: Tracing fields that must be above 0 (the others may be 0, which turns their step off).
POSITIVE_FIELDS = frozenset(
    {
        "filter.split_spacing_mm",
        "filter.max_needle_mm",
        "mean_shift.sigma_p_mm",
        "mean_shift.sigma_d_deg",
        "mean_shift.radius_mm",
        "trace.step_mm",
        "trace.radius_mm",
        "trace.max_steps",
        "stitch.overlap_neighbours",
        "stitch.junction_window_mm",
        "stitch.swap_window_mm",
        "stitch.handover_reach_mm",
        "stitch.handover_mm",
        "smooth.spacing_mm",
    }
)
#: Tracing fields that are shares, between 0 and 1.
FRACTION_FIELDS = frozenset(
    {
        "stitch.enclosed_fraction",
        "stitch.min_change_fraction",
        "reorient.min_matte",
        "trace.direction_inertia",
    }
)


@dataclass
class TracingConfig:
    """Stage II.

    Attributes:
        region: hair region whose tracing preset applies (eyelash: 0.1 mm steps), or "auto":
            each region of a head mesh with region labels traced with its own preset (a
            full-face capture; ``regions.py``). With "auto" a group's preset read without a
            region (``trace_config()``, ``--set``) is the fallback region's, the beard's, and
            the fields a group set here changes from it apply to every region's preset
            (:meth:`for_region`).
        filter: opacity / effective-rank / inside-mesh filtering and needle splitting.
        reorient: directions of the kept Gaussians re-triangulated from the orientation maps
            (strandcap's step II.0, used when the maps are given; ``reorient.py``).
        mean_shift: opacity-weighted mean-shift consolidation; None takes
            ``MEAN_SHIFT_PRESETS[region]``.
        trace: Euler tracing; None takes ``TRACE_PRESETS[region]``.
        stitch: EnclosedPrune / TipLink / OverlapMerge rounds; None takes
            ``STITCH_PRESETS[region]``.
        smooth: Gaussian smoothing of the strands along their length, run after stage III's
            grounding by :func:`smooth_after_grounding`; None takes ``SMOOTH_PRESETS[region]``
            (widened by :func:`adapt_to_footprint` at coarse pixel footprints).
        footprint_mm: the capture's pixel footprint at the hair, mm per pixel
            (:func:`footprint_mm_per_px`), which :func:`adapt_to_footprint` records; 0:
            unknown (Gaussians from elsewhere, or generated ones). Where a region's preset asks
            (``TraceConfig.cylinder_px``), the suppression cylinder in force is widened to it.
    """

    region: str = "beard"
    filter: FilterConfig = field(default_factory=FilterConfig)
    reorient: ReorientConfig = field(default_factory=ReorientConfig)
    mean_shift: MeanShiftConfig | None = None
    trace: TraceConfig | None = None
    stitch: StitchConfig | None = None
    smooth: SmoothConfig | None = None
    footprint_mm: float = 0.0

    def _preset(self, value, presets: dict):
        if value is not None:
            return value
        region = FALLBACK_REGION if self.region == "auto" else self.region
        if region not in presets:
            raise ValueError(f"unknown region {self.region!r}; expected auto or one of {', '.join(presets)}")
        return presets[region]

    def for_region(self, region: str) -> TracingConfig:
        """This configuration for one region (what ``region="auto"`` traces that region's
        Gaussians with): the region's presets, with the groups set here. With ``region="auto"``
        a group set here counts as the fallback region's preset with changes (as ``--set``
        makes it), and only those changes go onto the region's own preset: a cylinder set for
        a full face leaves the lashes their 0.1 mm step."""
        if self.region != "auto":
            return dataclasses.replace(self, region=region)
        groups = {}
        for name, presets in (
            ("mean_shift", MEAN_SHIFT_PRESETS),
            ("trace", TRACE_PRESETS),
            ("stitch", STITCH_PRESETS),
            ("smooth", SMOOTH_PRESETS),
        ):
            value, base = getattr(self, name), presets[FALLBACK_REGION]
            if value is not None:
                changed = {
                    f.name: getattr(value, f.name)
                    for f in dataclasses.fields(value)
                    if getattr(value, f.name) != getattr(base, f.name)
                }
                groups[name] = dataclasses.replace(presets[region], **changed)
        return dataclasses.replace(self, region=region, **groups)

    def _steps_in_force(self, region: str) -> str:
        """What decides how a region's Gaussians are traced, as text: equal texts trace alike
        (the configs are mutable dataclasses, so not hashable themselves)."""
        c = self.for_region(region)
        return repr((c.filter, c.mean_shift_config(), c.trace_config(), c.stitch_config()))

    def trace_config(self) -> TraceConfig:
        """The tracing parameters in force: ``trace``, else the region's preset, with the
        suppression cylinder at least ``cylinder_px`` pixels of ``footprint_mm`` (at most
        :data:`COARSE_CYLINDER_MM`) where both are set."""
        tr = self._preset(self.trace, TRACE_PRESETS)
        if tr.cylinder_px <= 0 or not self.footprint_mm > 0:
            return tr
        widened = max(tr.cylinder_mm, min(tr.cylinder_px * self.footprint_mm, COARSE_CYLINDER_MM))
        return tr if widened == tr.cylinder_mm else dataclasses.replace(tr, cylinder_mm=widened)

    def mean_shift_config(self) -> MeanShiftConfig:
        """The mean-shift parameters in force: ``mean_shift``, else the region's preset."""
        return self._preset(self.mean_shift, MEAN_SHIFT_PRESETS)

    def stitch_config(self) -> StitchConfig:
        """The stitching parameters in force: ``stitch``, else the region's preset."""
        return self._preset(self.stitch, STITCH_PRESETS)

    def smooth_config(self) -> SmoothConfig:
        """The smoothing parameters in force: ``smooth``, else the region's preset."""
        return self._preset(self.smooth, SMOOTH_PRESETS)

    def problems(self) -> list[str]:
        """What is wrong with the values in force, one sentence each (empty when all is well):
        every number must be finite and at least 0, the sizes in :data:`POSITIVE_FIELDS` above
        0 and the shares in :data:`FRACTION_FIELDS` at most 1. Checked before a run starts, so a
        bad ``--set`` fails before stage I. With ``region="auto"``, every region's."""
        if self.region == "auto":
            found = []
            for region in TRACING_REGIONS:
                for p in self.for_region(region).problems():
                    if p not in found:
                        found.append(p)
            return found
        return value_problems(self.with_presets(), "tracing.", POSITIVE_FIELDS, FRACTION_FIELDS)

    def with_presets(self) -> TracingConfig:
        """A copy with every preset group (None) filled with the region's preset, so that a
        saved configuration lists the values in force. With ``region="auto"`` the unset groups
        stay None (each region's preset: :meth:`presets_by_region` lists them)."""
        if self.region == "auto":
            self._preset(None, TRACE_PRESETS)  # an unknown region fails here, as below
            return self
        return dataclasses.replace(
            self,
            mean_shift=self.mean_shift_config(),
            trace=self.trace_config(),
            stitch=self.stitch_config(),
            smooth=self.smooth_config(),
        )

    def presets_by_region(self) -> dict[str, TracingConfig]:
        """The configuration in force per region (one entry, this region's, unless "auto")."""
        if self.region != "auto":
            return {self.region: self.with_presets()}
        return {r: self.for_region(r).with_presets() for r in TRACING_REGIONS}


#: Pixel footprint (mm per pixel at the hair) up to which the paper's step sizes apply unchanged;
#: the paper's captures resolve single hairs (a few hair widths per pixel at most).
FINE_FOOTPRINT_MM = 0.15
#: Mean-shift bandwidth at coarse footprints with directions from the maps (CT2Hair's 0.1 mm).
#: The fine presets' 0.02-0.05 mm keep resolved hairs apart; on unresolved ones they leave the
#: duplicates stage I makes of each hair: on the eyebrow demo 0.02 mm gave F1 / SC 0.934 / 0.819
#: at 0.5 mm with 12,069 strands and 238 m of hair (GT 2,400 and 18.4 m), 0.1 mm 0.903 / 0.783
#: with 7,606 strands and 117 m. The groom's density is part of what a capture delivers.
COARSE_SIGMA_P_MM = 0.1
#: Smoothing along the strands at coarse footprints, in pixels (sigma = this x footprint). On the
#: eyebrow demo's grounded strands (0.295 mm pixels), F1 / SC at 0.5 mm / 30 deg: none
#: 0.902 / 0.790, sigma 1.2 mm 0.948 / 0.828, 1.8 mm 0.959 / 0.836, 2.4 mm 0.965 / 0.840 (also
#: +0.1-0.15 F1 at 0.2 mm / 20 deg). Six pixels: past it the gain is small and real bends go.
SMOOTH_PX = 6.0
#: Beyond this footprint the adaptation stops growing: such images do not resolve strands (a
#: pixel spans five or more hairs), and wider searches only join neighbours and cost memory.
COARSEST_ADAPTED_FOOTPRINT_MM = 0.35
#: Smallest suppression cylinder at coarse footprints, mm (the tracing default): stage I places a
#: Gaussian only to within about a pixel, so the fine presets' thinner cylinders leave a hair's
#: own scattered Gaussians to be traced again (the beard demo at 0.22 mm pixels with 0.06 mm:
#: 2,516 strands and 23.4 m of strands for 613 hairs and 6.45 m; with 0.12 mm 1,139 and 9.6 m,
#: F1 / SC at 1 mm / 90 deg 0.993 / 0.959; 0.11 mm gave 0.993 / 0.958 and 10.2 m).
COARSE_CYLINDER_MM = 0.12


def footprint_mm_per_px(g: GaussianSet, cameras: Cameras) -> float:
    """Median over views of (median camera depth of the Gaussians in front) / focal length: the
    size of one pixel at the hair, mm. NaN when no Gaussian is in front of any camera."""
    per_view = []
    for i in range(len(cameras)):
        z = cameras.to_camera(g.means, i)[:, 2]
        z = z[z > 0]
        if len(z):
            per_view.append(float(np.median(z)) / float(cameras.Ks[i, 0, 0]))
    return float(np.median(per_view)) if per_view else float("nan")


def adapt_to_footprint(cfg: TracingConfig, footprint_mm: float, reoriented: bool = True) -> TracingConfig:
    """Stage II parameters for Gaussians fitted to images whose pixel covers ``footprint_mm``.

    Stage I positions are only as sharp as a pixel: once a pixel spans several hairs
    (footprint above :data:`FINE_FOOTPRINT_MM`), the spatial scales grow with it (never below
    the preset): tracing radius 1.7 px, stitch gap 10 px (never below the preset's
    ``coarse_link_mm`` where it sets one) with end tangents over 3.4 px; the
    suppression cylinder is at least :data:`COARSE_CYLINDER_MM`;
    angular tolerances widen (tracing 35 deg, stitching 40 deg) and the needle test admits
    flatter Gaussians (erank 2.2). The mean-shift bandwidth grows to 0.7 px (search radius
    twice that) only when the directions are the Gaussians' own (``reoriented`` False): their
    axes scatter at such footprints, and a wide kernel averages that out; with directions
    triangulated from the maps (step II.0) it is :data:`COARSE_SIGMA_P_MM`. Bridging and
    lateral and angular weighting and the step shift limit are off: they keep a path on one
    resolved hair, and such pixels resolve none (on the eyebrow demo, bridging 3 mm cost F1
    0.018 at 0.5 mm and root accuracy 0.07; lateral weighting with sigma 0.05 or 0.2 mm cost
    F1 and SC at every threshold; angular weighting with sigma 6 deg cost SC 0.022 on the
    eyebrow demo and 0.004 on the beard patch, whose directions scatter by about 14 deg).
    Junction clean-up in stitching is off too (and with it the hook join): it
    re-pairs strands where one kinks, and at such footprints the kinks are the directions'
    scatter (on the beard demo it cost SC 0.004-0.005);
    so is TipLink's corner allowance (``StitchConfig.corner_deg``, measured at fine pixels only),
    and the crossing swap reaches the default ``StitchConfig.swap_mm`` at most (the brows' and
    lashes' wider swap was measured at fine pixels only). The
    grounded strands are smoothed along their length over :data:`SMOOTH_PX` pixels. The
    minimum strand length stays the preset's: raising it
    with the footprint helped the dense brow's precision but cost the sparse beard its recall.
    Measured on the demo captures at 512 px (benchmarks/HISTORY.md, bench_footprint). Finer
    footprints keep the presets; coarser ones than :data:`COARSEST_ADAPTED_FOOTPRINT_MM` are
    adapted as for that footprint. Every finite footprint is recorded
    (``TracingConfig.footprint_mm``), for the presets that scale with it at any footprint
    (``TraceConfig.cylinder_px``); an unknown one (NaN, or not above 0) returns ``cfg``.
    """
    if not np.isfinite(footprint_mm) or footprint_mm <= 0:
        return cfg
    if footprint_mm <= FINE_FOOTPRINT_MM:
        return dataclasses.replace(cfg, footprint_mm=float(footprint_mm))
    f = min(float(footprint_mm), COARSEST_ADAPTED_FOOTPRINT_MM)
    if footprint_mm > COARSEST_ADAPTED_FOOTPRINT_MM:
        log.warning(
            "a pixel covers %.2f mm at the hair: too coarse to resolve single strands "
            "(aim for %.2f mm or finer); stage II adapts as for %.2f mm",
            footprint_mm,
            FINE_FOOTPRINT_MM,
            f,
        )
    tr = cfg.trace_config()
    ms = cfg.mean_shift_config()
    sigma = max(ms.sigma_p_mm, COARSE_SIGMA_P_MM) if reoriented else max(ms.sigma_p_mm, 0.7 * f)
    st = cfg.stitch_config()
    sm = cfg.smooth_config()
    return dataclasses.replace(
        cfg,
        footprint_mm=float(footprint_mm),
        filter=dataclasses.replace(cfg.filter, max_erank=max(cfg.filter.max_erank, 2.2)),
        mean_shift=dataclasses.replace(ms, sigma_p_mm=sigma, radius_mm=max(ms.radius_mm, 2.0 * sigma)),
        trace=dataclasses.replace(
            tr,
            radius_mm=max(tr.radius_mm, 1.7 * f),
            cylinder_mm=max(tr.cylinder_mm, COARSE_CYLINDER_MM),
            angle_deg=max(tr.angle_deg, 35.0),
            bridge_mm=0.0,
            lateral_sigma_mm=0.0,
            angular_sigma_deg=0.0,
            max_shift_mm=0.0,
        ),
        stitch=dataclasses.replace(
            st,
            link_mm=max(st.coarse_link_mm or st.link_mm, 10.0 * f),
            junction_mm=0.0,
            junction_ahead_mm=0.0,
            corner_deg=0.0,
            swap_mm=min(st.swap_mm, StitchConfig.swap_mm),
            tangent_mm=max(st.tangent_mm, 3.4 * f),
            angle_deg=max(st.angle_deg, 40.0),
        ),
        smooth=dataclasses.replace(sm, sigma_mm=max(sm.sigma_mm, SMOOTH_PX * f)),
    )


def trace_gaussians(
    g: GaussianSet,
    mesh: HeadMesh | None = None,
    cfg: TracingConfig | None = None,
    query=None,
    on_step: StepCallback | None = None,
    evidence: OrientationEvidence | None = None,
    on_progress: Callable[[str, str], None] | None = None,
) -> Strands:
    """Strands (ungrounded, arbitrary point order) from stage-I Gaussians (mm).

    Args:
        g: the Gaussians (any count; millions are fine).
        mesh: head mesh for the inside-mesh filter (skipped if None and no ``query``).
        cfg: stage II configuration.
        query: a prebuilt ``MeshQuery`` of ``mesh``.
        on_step: called after each step with its name, seconds and a short summary (the
            :data:`TRACE_STEPS`; a skipped reorient or regions step is reported as skipped).
        evidence: orientation maps and cameras for step II.0 (skipped when None, when
            ``cfg.reorient.enabled`` is False, or at footprints of at most
            ``cfg.reorient.min_footprint_mm``).
        on_progress: called within the long steps with the step's name and where it is
            (mean-shift's iterations, stitching's rounds), for progress displays.
    """
    cfg = cfg or TracingConfig()
    auto = cfg.region == "auto"
    if auto:
        require_region_labels(mesh)
    if query is None and mesh is not None and (cfg.filter.remove_inside_mesh or auto):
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

    fails = filter_tests(g, cfg.filter)
    keep = filter_mask(g, cfg.filter, query, fails)
    too_long = int(fails["length"].sum())
    also = f"; {too_long} longer than {cfg.filter.max_needle_mm:g} mm dropped" if too_long else ""
    done("filter", f"{int(keep.sum())} of {len(g)} Gaussians kept{also}")
    kept = g.subset(keep)
    axes = None
    if evidence is not None and cfg.reorient.enabled and len(kept):
        footprint = footprint_mm_per_px(g, evidence.cameras)  # as reconstruct measures it
        if cfg.reorient.applies(footprint):
            axes, used = reorient_gaussians(kept, evidence, cfg.reorient)
            done("reorient", f"{int(used.sum())} of {len(kept)} directions from the maps")
        else:
            done("reorient", f"skipped: {footprint:.3f} mm pixels resolve single hairs")
    else:  # reported all the same, so that progress counts the same steps in every run
        why = "off (tracing.reorient.enabled=false)" if not cfg.reorient.enabled else "no orientation maps"
        done("reorient", f"skipped: {why}" if len(kept) else "skipped: no Gaussians kept")
    s = _trace_kept(kept, axes, cfg, done, on_progress)
    if auto:
        s, summary = _retrace_by_region(kept, axes, s, cfg, mesh, query, on_progress)
        done("regions", summary)
    else:
        done("regions", f"skipped: one region ({cfg.region})")
    return s


def _trace_kept(kept: GaussianSet, axes, cfg: TracingConfig, done=None, on_progress=None) -> Strands:
    """Split -> mean-shift -> trace -> stitch of filtered Gaussians (``axes``: ``(N, 3)`` or
    None), each step reported to ``done(name, summary)`` and its progress within to
    ``on_progress(name, text)`` when given."""
    report = done or (lambda name, summary: None)
    tell = on_progress or (lambda name, text: None)
    counts = split_counts(kept, cfg.filter)
    n_points = int(counts.sum())
    check_memory(
        trace_peak_bytes(n_points), f"stages II+III on {len(kept)} Gaussians ({n_points} split points)"
    )
    pts = split_needles(kept, cfg.filter, axes)
    ms = cfg.mean_shift_config()
    reaimed = ""
    if ms.reaim_radius_mm > 0 and (counts == 1).any():
        # per-point arrays as arguments only, so that none outlives the call into mean-shift
        pts, n = reaim_single_points(
            pts,
            (counts == 1)[pts.parent],
            needle_span_mm(kept, cfg.filter)[pts.parent],
            ms.reaim_radius_mm,
            ms.reaim_neighbours,
        )
        reaimed = f"; {n} single-point needles re-aimed"
    report("split", f"{len(pts)} points{reaimed}")
    pts = mean_shift(pts, ms, lambda text: tell("mean-shift", text))
    report("mean-shift", f"{len(pts)} points consolidated")
    s = trace(pts, cfg.trace_config())
    report("trace", f"{s.n_strands} strands")
    s = stitch(s, cfg.stitch_config(), lambda text: tell("stitch", text))
    report("stitch", f"{s.n_strands} strands")
    return s


def _retrace_by_region(
    kept: GaussianSet, axes, s: Strands, cfg: TracingConfig, mesh, query, on_progress=None
):
    """``region="auto"``: ``s`` was traced with the fallback region's preset. Each strand takes
    its region from the mesh labels, each Gaussian the region of its nearest strand, and the
    Gaussians of every region whose steps differ from the fallback's are traced again with
    that region's (regions that trace alike are traced together). Returns the strands, each
    with its region code (``Strands.region``), and a summary. ``on_progress(name, text)``
    hears each retrace's steps as ``("regions", "eyebrow: stitch: round 1: ...")``."""
    codes = strand_region_codes(s, mesh, query)
    fallback = cfg._steps_in_force(FALLBACK_REGION)
    groups: dict[str, list[str]] = {}
    for code in np.unique(codes):
        groups.setdefault(cfg._steps_in_force(HAIR_REGIONS[code]), []).append(HAIR_REGIONS[code])
    present = ", ".join(
        f"{HAIR_REGIONS[c]} {n}" for c, n in zip(*np.unique(codes, return_counts=True), strict=True)
    )
    keep = np.isin(codes, [region_code(r) for r in groups.get(fallback, [])])
    parts = [s[keep].replace(region=codes[keep])]
    retraced = []
    if any(k != fallback for k in groups):
        g_axes = kept.principal_axes() if axes is None else axes
        g_codes = gaussian_region_codes(kept.means, s, codes, axes=g_axes)
        for steps, regions in groups.items():
            pick = np.isin(g_codes, [region_code(r) for r in regions])
            if steps == fallback or not pick.any():
                continue
            sub_axes = None if axes is None else axes[pick]
            name = "/".join(regions)

            def tell(step, text, name=name):
                if on_progress is not None:
                    on_progress("regions", f"{name}: {step}: {text}")

            # its steps' summaries and their progress within both go to on_progress
            part = _trace_kept(kept.subset(pick), sub_axes, cfg.for_region(regions[0]), tell, tell)
            if len(regions) == 1:
                part_codes = np.full(part.n_strands, region_code(regions[0]), np.int8)
            else:
                part_codes = strand_region_codes(part, mesh, query)
            parts.append(part.replace(region=part_codes))
            retraced.append(f"{'/'.join(regions)} ({int(pick.sum())} Gaussians -> {part.n_strands} strands)")
    out = Strands.concatenate(parts)
    again = f"traced again with their presets: {', '.join(retraced)}" if retraced else "none traced again"
    return out, f"first pass {present} strands; {again}"


def smooth_after_grounding(s: Strands, cfg: TracingConfig, on_step: StepCallback | None = None) -> Strands:
    """``cfg.smooth_config()`` applied to stage III's grounded strands, reported as step "smooth".

    It runs after grounding so that the segment grounding adds to reach the skin is smoothed
    with the rest of the strand; the ends stay in place, so the roots stay on the skin with
    their root_face / root_bary / root_uv. (On the eyebrow demo, smoothing before grounding gave
    F1 / SC 0.935 / 0.829 at 0.5 mm, after it 0.958 / 0.836.) With ``region="auto"`` each
    strand takes its region's smoothing (``s.region``, set by stage III or the regions step)."""
    t = time.perf_counter()
    sm = cfg.smooth_config()
    if cfg.region == "auto":
        out, sigmas = _smooth_by_region(s, cfg)
    else:
        out, sigmas = smooth_strands(s, sm, cfg.trace_config().step_mm), {cfg.region: sm.sigma_mm}
    if any(v > 0 for v in sigmas.values()):
        per = ", ".join(f"{r} {v:.2f}" for r, v in sigmas.items())
        per = per if len(sigmas) > 1 else f"{next(iter(sigmas.values())):.2f}"
        summary = f"sigma {per} mm along {out.n_strands} strands"
    else:
        summary = "skipped: off (tracing.smooth.sigma_mm=0)"
    seconds = time.perf_counter() - t
    log.info("%-10s %6.2f s  %s", "smooth", seconds, summary)
    if on_step is not None:
        on_step("smooth", seconds, summary)
    return out


def _smooth_by_region(s: Strands, cfg: TracingConfig) -> tuple[Strands, dict[str, float]]:
    """Each strand smoothed with its region's smoothing and step (``s.region``; the fallback
    region's where unknown), in its place; and the sigma (mm) used per region present."""
    codes = np.where(s.region > 0, s.region, region_code(FALLBACK_REGION))
    order, parts = [], []
    settings: dict[str, tuple] = {}
    sigmas = {}
    for code in np.unique(codes):
        c = cfg.for_region(HAIR_REGIONS[code])
        sm, step = c.smooth_config(), c.trace_config().step_mm
        settings.setdefault(repr((sm, step)), (sm, step, []))[2].append(int(code))
        sigmas[HAIR_REGIONS[code]] = sm.sigma_mm
    for sm, step, group in settings.values():
        idx = np.flatnonzero(np.isin(codes, group))
        order.append(idx)
        parts.append(smooth_strands(s[idx], sm, step))
    if len(parts) <= 1:
        return (parts[0] if parts else s), sigmas
    joined = Strands.concatenate(parts)
    return joined[np.argsort(np.concatenate(order), kind="stable")], sigmas
