"""End to end: capture folder -> grounded groom (stages 0, I, II, III), resumable.

:func:`reconstruct` runs the stages in order into a run folder. Every stage writes its outputs
atomically and records itself in ``RUN/state.json`` with a fingerprint of its configuration;
a rerun skips the stages already done with the same configuration, and stage I continues from
its last checkpoint. ``RUN/config.json`` holds the resolved configuration, ``RUN/summary.json``
the timings, peak memory and counts per stage, ``RUN/run.log`` the log.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import resource
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from strandcap.config_checks import require_no_problems, tracing_in_force
from strandcap.core.errors import StrandcapError
from strandcap.geometry.hair_regions import has_region_labels
from strandcap.stages.gaussians import GaussianStageConfig, preset
from strandcap.stages.grounding import GroundingConfig
from strandcap.stages.orientation import OrientationConfig
from strandcap.stages.tracing import TracingConfig

log = logging.getLogger(__name__)


@dataclass
class ReconstructConfig:
    """A whole reconstruction of one region.

    Attributes:
        region: eyelash, eyebrow, mustache, stubble or beard.
        orientation: stage 0 Gabor bank.
        gaussians: stage I (defaults to the region preset).
        tracing: stage II (region preset for tracing).
        grounding: stage III (region given).
        adapt_tracing: scale stage II's spatial parameters with the pixel footprint of the
            capture at the hair (:func:`~strandcap.stages.tracing.adapt_to_footprint`); the
            paper's values apply unchanged to captures that resolve single hairs.
        report: write ``RUN/report.html`` at the end (a few seconds).
    """

    region: str = "eyebrow"
    orientation: OrientationConfig = field(default_factory=OrientationConfig)
    gaussians: GaussianStageConfig | None = None
    tracing: TracingConfig | None = None
    grounding: GroundingConfig | None = None
    adapt_tracing: bool = True
    report: bool = True

    def problems(self) -> list[str]:
        """What is wrong with the values of every stage (presets resolved), one sentence each:
        every number finite and at least 0, sizes above 0, shares at most 1
        (:mod:`strandcap.config_checks`). Checked before a run starts, so a bad ``--set`` fails
        before any work or output."""
        from strandcap.config_checks import value_problems
        from strandcap.stages import gaussians, orientation

        cfg = self.resolved()
        return [
            *value_problems(cfg.orientation, "orientation.", orientation.gabor.POSITIVE_FIELDS),
            *value_problems(
                cfg.gaussians,
                "gaussians.",
                gaussians.config.POSITIVE_FIELDS,
                gaussians.config.FRACTION_FIELDS,
            ),
            *cfg.tracing.problems(),
            *cfg.grounding.problems(),
        ]

    def resolved(self) -> ReconstructConfig:
        return dataclasses.replace(
            self,
            gaussians=self.gaussians or preset(self.region),
            tracing=self.tracing or TracingConfig(region=self.region),
            grounding=self.grounding or GroundingConfig(region=self.region),
        )


#: Version of each stage's algorithm, part of its fingerprint: a bump makes existing run folders
#: redo that stage (and the ones after it) instead of reusing outputs the old code wrote.
#: strands 2: smoothing after grounding (step II.4).
STAGE_VERSIONS = {"orientation": 1, "gaussians": 1, "strands": 2}


def _stage_fingerprint(stage: str, *configs) -> str:
    """Fingerprint of a stage's configurations and its :data:`STAGE_VERSIONS` entry (version 1
    adds nothing, so folders written before versions existed keep their fingerprints)."""
    version = STAGE_VERSIONS[stage]
    return "".join(_fingerprint(c) for c in configs) + (f"v{version}" if version > 1 else "")


def _fingerprint(obj) -> str:
    return hashlib.sha256(
        json.dumps(dataclasses.asdict(obj), sort_keys=True, default=str).encode()
    ).hexdigest()[:16]


class _Run:
    """Bookkeeping of a run folder: state, summary, atomic JSON."""

    def __init__(self, out: Path):
        self.out = out
        self.state_path = out / "state.json"
        self.state = json.loads(self.state_path.read_text()) if self.state_path.exists() else {}
        self.summary = {"stages": {}}

    def done(self, stage: str, fingerprint: str, outputs: list[str]) -> bool:
        rec = self.state.get(stage)
        return bool(
            rec and rec["fingerprint"] == fingerprint and all((self.out / o).exists() for o in outputs)
        )

    def save(self) -> None:
        from strandcap.io.atomic import write_text_atomic

        write_text_atomic(self.state_path, json.dumps(self.state, indent=1))

    def finish(self, stage: str, fingerprint: str, seconds: float, reused: bool = False, **figures) -> None:
        """Record a finished stage. A ``reused`` stage (skipped: done before with the same
        configuration) keeps the seconds and memory of the run that computed it."""
        old = self.state.get(stage, {}).get("record")
        if reused and old:
            self.summary["stages"][stage] = {**old, "reused": True}
            return
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
        record = {"seconds": round(seconds, 2), "peak_rss_mb": round(peak), **figures}
        self.state[stage] = {
            "fingerprint": fingerprint,
            "record": json.loads(json.dumps(record, default=str)),
        }
        self.save()
        self.summary["stages"][stage] = record

    def write_summary(self) -> None:
        from strandcap.io.atomic import write_text_atomic

        write_text_atomic(self.out / "summary.json", json.dumps(self.summary, indent=1, default=str))


def orientation_stage(capture, folder: Path, cfg: OrientationConfig, reuse: bool, progress=None):
    """Stage 0 for every view: ``[(angle, confidence), ...]``, written to ``folder/<view>.npz``
    (atomically); with ``reuse``, maps already in ``folder`` are read instead of recomputed."""
    from strandcap.stages.orientation import load_orientations, orientation_map, save_orientations
    from strandcap.stages.orientation.maps import OrientationMaps

    folder.mkdir(parents=True, exist_ok=True)
    maps = []
    for v in capture.views:
        path = folder / f"{v.name}.npz"
        if reuse and path.exists():
            m = load_orientations(path)
        else:
            angle, conf, _ = orientation_map(v.image, cfg)
            m = OrientationMaps(v.name, angle, conf)
            save_orientations(m, path)
        maps.append((m.angle, m.confidence))
        if progress:
            progress(v.name)
    return maps


def stage_two_tracing(tracing: TracingConfig, footprint_mm: float) -> TracingConfig:
    """The stage II parameters a run uses for Gaussians fitted at ``footprint_mm`` per pixel:
    :func:`~strandcap.stages.tracing.adapt_to_footprint`, knowing that a run has the
    orientation maps (step II.0 then applies wherever its footprint test passes)."""
    from strandcap.stages.tracing import adapt_to_footprint

    return adapt_to_footprint(tracing, footprint_mm, tracing.reorient.applies(footprint_mm))


def trace_and_ground(
    g,
    capture,
    maps,
    tracing: TracingConfig,
    grounding: GroundingConfig,
    query=None,
    depth_maps=None,
    on_step=None,
    region: str | None = None,
):
    """Stages II and III as ``reconstruct`` runs them: trace ``g`` (with step II.0's
    directions from the stage 0 ``maps``, ``[(angle, confidence), ...]`` per view, when
    ``tracing.reorient`` is enabled), ground on the capture's mesh, then smooth (step II.4).

    ``tracing`` is used as given (see :func:`stage_two_tracing` for a run's adaptation);
    ``depth_maps`` (per view, mm) are computed when None; step II.0 reads the mattes of
    ``region`` (default ``tracing.region``). ``on_step(name, seconds, summary)`` after every
    step. Returns the grounded Strands (mm).
    """
    from strandcap.geometry import MeshQuery
    from strandcap.stages.grounding import ground
    from strandcap.stages.tracing import OrientationEvidence, smooth_after_grounding, trace_gaussians

    q = query or MeshQuery(capture.mesh)
    on_step = on_step or (lambda *_: None)
    evidence = None
    if tracing.reorient.enabled:
        if depth_maps is None:
            depth_maps = [q.depth_map(capture.cameras, i) for i in range(len(capture.views))]
        evidence = OrientationEvidence.from_maps(capture, maps, region or tracing.region, depth_maps)
    s = trace_gaussians(g, capture.mesh, tracing, q, on_step=on_step, evidence=evidence)
    t = time.perf_counter()
    s = ground(s, capture.mesh, capture.gravity, grounding, q)
    on_step("ground", time.perf_counter() - t, f"{int(s.grounded.sum())} of {s.n_strands} grounded")
    return smooth_after_grounding(s, tracing, on_step)


def stage_one_support(
    g, gt, region: str, query=None, filter_cfg=None, footprint_mm: float = float("nan"), radius_mm=None
):
    """Stage I's support bound (:func:`strandcap.eval.support.support_bound`) of the GT strands
    ``gt`` given the Gaussians ``g``, after stage II's filtering (``filter_cfg``, default
    ``FilterConfig()``; Gaussians inside ``query``'s mesh are left out when it is given), within
    ``radius_mm`` (default :func:`~strandcap.eval.support.support_radius` of ``footprint_mm``)."""
    from strandcap.eval.support import support_bound, support_radius
    from strandcap.stages.tracing import FilterConfig, filter_mask

    kept = g.subset(filter_mask(g, filter_cfg or FilterConfig(), query))
    radius = support_radius(footprint_mm) if radius_mm is None else radius_mm
    return support_bound(kept, gt, region=region, radius_mm=radius)


def reconstruct(capture_path, out, cfg: ReconstructConfig, unit_mm=None, progress=None) -> dict:
    """Reconstruct ``cfg.region`` of the capture at ``capture_path`` into the folder ``out``.

    Returns the summary (also in ``out/summary.json``). Bad input raises StrandcapError (or
    CaptureError with every problem) before any output is written.
    """
    import torch

    from strandcap.geometry import MeshQuery
    from strandcap.io import CaptureOptions, load_capture, read_gaussians, write_gaussians, write_strands
    from strandcap.io.atomic import write_text_atomic
    from strandcap.stages.gaussians import evaluate_views, pick_device, prepare_views, train_gaussians

    cfg = cfg.resolved()
    # after every override (a region set by hand picks its own presets)
    cfg = dataclasses.replace(cfg, tracing=tracing_in_force(cfg.tracing))
    require_no_problems(cfg.problems())
    out = Path(out)
    cap = load_capture(capture_path, CaptureOptions(unit_mm=unit_mm, regions=(cfg.region,)))
    if "auto" in (cfg.tracing.region, cfg.grounding.region) and not has_region_labels(cap.mesh):
        raise StrandcapError(f"{capture_path}: region 'auto' needs a head mesh with region labels")
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".write-test"
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        raise StrandcapError(f"{out}: cannot write the run folder ({exc.strerror or exc})") from None
    for stale in list(out.glob(".*.tmp*")) + list((out / "orientation").glob(".*.tmp*")):
        stale.unlink()  # the temp file of a write a killed run never finished
    handler = logging.FileHandler(out / "run.log", encoding="utf-8")
    handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(name)s: %(message)s"))
    logging.getLogger("strandcap").addHandler(handler)
    try:
        write_text_atomic(out / "config.json", json.dumps(dataclasses.asdict(cfg), indent=1, default=str))
        run = _Run(out)
        q = MeshQuery(cap.mesh)

        # stage 0: orientation maps
        t = time.perf_counter()
        fp0 = _stage_fingerprint("orientation", cfg.orientation)
        names = [f"orientation/{v.name}.npz" for v in cap.views]
        # maps of an interrupted stage 0 with the same configuration are kept (atomic files)
        reuse = run.state.get("orientation_started") == fp0
        run.state["orientation_started"] = fp0
        run.save()
        ori = orientation_stage(
            cap,
            out / "orientation",
            cfg.orientation,
            reuse,
            (lambda name: progress("orientation", name)) if progress else None,
        )
        run.finish("orientation", fp0, time.perf_counter() - t, views=len(names))

        # stage I: depth-gated Gaussians (resumes from its checkpoint)
        t = time.perf_counter()
        g_cfg = cfg.gaussians
        fp1 = _stage_fingerprint("gaussians", g_cfg) + fp0
        stage1_reused = run.done("gaussians", fp1, ["gaussians.ply"])
        depth = None  # mesh depth per view: stage I's gate, then stage II.0's visibility test
        if stage1_reused:
            g = read_gaussians(out / "gaussians.ply")
            log.info("stage I already done: %d Gaussians", len(g))
            figures = run.state.get("gaussians_figures", {})
        else:
            if (
                run.state.get("gaussians", {}).get("fingerprint") not in (None, fp1)
                and (out / "stage1.ckpt").exists()
            ):
                (out / "stage1.ckpt").unlink()  # a checkpoint of another configuration
            dev = pick_device(g_cfg.device)
            depth = [q.depth_map(cap.cameras, i) for i in range(len(cap.views))]
            try:
                views = prepare_views(cap, cfg.region, ori, depth, dev)
                g, hist = train_gaussians(
                    cap,
                    views,
                    g_cfg,
                    depth,
                    run_dir=out,
                    on_iteration=(lambda it, st: progress("gaussians", (it, st))) if progress else None,
                )
            except ValueError as exc:
                raise StrandcapError(f"{capture_path}: {exc}") from None
            held = [i for i in range(len(views)) if g_cfg.holdout_every and i % g_cfg.holdout_every == 0]
            scores = evaluate_views(hist["params"], views, g_cfg, held)
            write_gaussians(g, out / "gaussians.ply")
            figures = {
                "gaussians": len(g),
                "heldout_iou": float(np.mean([r["iou"] for r in scores])) if scores else None,
                "heldout_psnr": float(np.mean([r["psnr"] for r in scores])) if scores else None,
                "device": str(dev),
            }
            run.state["gaussians_figures"] = figures
            del hist, views
            if torch.cuda.is_available():
                torch.cuda.empty_cache()
        run.finish("gaussians", fp1, time.perf_counter() - t, reused=stage1_reused, **figures)

        # stages II + III
        t = time.perf_counter()
        from strandcap.stages.tracing import footprint_mm_per_px

        footprint = footprint_mm_per_px(g, cap.cameras)
        tracing = stage_two_tracing(cfg.tracing, footprint) if cfg.adapt_tracing else cfg.tracing
        if tracing is not cfg.tracing:
            log.info("stage II parameters for the %.3f mm pixel footprint", footprint)
            cfg = dataclasses.replace(cfg, tracing=tracing)
            write_text_atomic(out / "config.json", json.dumps(dataclasses.asdict(cfg), indent=1, default=str))
        fp2 = _stage_fingerprint("strands", cfg.tracing, cfg.grounding) + fp1
        outputs = ["strands.npz", "strands.usdc", "strands.hair"]
        strands_reused = run.done("strands", fp2, outputs)
        if strands_reused:
            from strandcap.io import read_strands

            s = read_strands(out / "strands.npz")
            steps = run.state.get("strands_steps", {})
        else:
            steps = {}

            def on_step(name, seconds, what):
                steps[name] = seconds
                if progress:
                    progress("strands", (name, what))

            s = trace_and_ground(g, cap, ori, cfg.tracing, cfg.grounding, q, depth, on_step, cfg.region)
            if s.n_strands == 0:
                raise StrandcapError(
                    f"{capture_path}: no strands could be traced from the {cfg.region} Gaussians"
                )
            write_strands(s, out / "strands.npz")
            write_strands(s, out / "strands.usdc", mesh=cap.mesh)
            write_strands(s, out / "strands.hair")
            run.state["strands_steps"] = {k: round(v, 3) for k, v in steps.items()}
        run.finish(
            "strands",
            fp2,
            time.perf_counter() - t,
            reused=strands_reused,
            strands=s.n_strands,
            grounded=int(s.grounded.sum()),
            footprint_mm_per_px=round(footprint, 4),
            steps=steps,
        )
        run.summary["region"] = cfg.region
        run.summary["capture"] = str(capture_path)

        # evaluation against the ground truth a synthetic capture carries, then the report
        gt_path = Path(capture_path) / "gt_strands.npz"
        if gt_path.exists():
            from strandcap.eval import doubling, doubling_radius, evaluate, sc_breakdown
            from strandcap.io import read_strands

            gt = read_strands(gt_path)
            record = evaluate(s, gt, region=cfg.region).to_dict()
            record["sc_breakdown"] = [r.to_dict() for r in sc_breakdown(s, gt, region=cfg.region)]
            # how much of the loss is stage I's: the SC a perfect stage II reaches on these Gaussians
            bound = stage_one_support(g, gt, cfg.region, q, cfg.tracing.filter, footprint_mm=footprint)
            record["support"] = bound.to_dict()
            # hair drawn twice, which F1 and SC do not see, within a pixel where pixels are coarse
            record["doubling"] = doubling(s, gt, radius_mm=doubling_radius(footprint)).to_dict()
            write_text_atomic(out / "metrics.json", json.dumps(record, indent=1))
            run.summary["metrics"] = "metrics.json"
        run.write_summary()
        if cfg.report:
            from strandcap.report import write_report

            t = time.perf_counter()
            if progress:
                progress("report", "report.html")
            write_report(out, cap, query=q)  # the run's mesh query, not a second one
            run.summary["report_seconds"] = round(time.perf_counter() - t, 2)
            run.write_summary()
        return run.summary
    finally:
        logging.getLogger("strandcap").removeHandler(handler)
        handler.close()


#: the groom files :func:`combine_regions` writes (and every region's run holds)
GROOM_FILES = ("strands.npz", "strands.usdc", "strands.hair")


def combine_regions(out, regions, capture, report: bool = True) -> dict:
    """One groom of a capture's regions: the strands of ``OUT/REGION/strands.npz`` for each of
    ``regions`` (each strand keeps its region, roots and UVs) written together as
    ``OUT/strands.npz``, ``.usdc`` (with the capture's mesh) and ``.hair``, ``OUT/regions.json``
    (strands per region) and, with ``report``, ``OUT/report.html`` (the regions, their scores,
    links to their reports, the groom rendered by region and its UV root density:
    :func:`strandcap.report.build_regions_page`). What a full-face capture delivers to a
    groomer: one file to load.

    Args:
        out: the run folder holding one finished run per region.
        regions: the regions to combine, in order.
        capture: the :class:`~strandcap.core.Capture` they were reconstructed from.
        report: write the page.
    """
    from strandcap.core import Strands
    from strandcap.io import read_strands, write_strands
    from strandcap.io.atomic import write_text_atomic

    out = Path(out)
    parts = {r: read_strands(out / r / "strands.npz") for r in regions}
    s = Strands.concatenate(list(parts.values()))
    write_strands(s, out / "strands.npz")
    write_strands(s, out / "strands.usdc", mesh=capture.mesh)
    write_strands(s, out / "strands.hair")
    record = {"regions": {r: p.n_strands for r, p in parts.items()}, "strands": s.n_strands}
    write_text_atomic(out / "regions.json", json.dumps(record, indent=1))
    if report:
        from strandcap.report import build_regions_page

        write_text_atomic(out / "report.html", build_regions_page(out, parts, s, capture))
    log.info("combined %s into %s: %d strands", ", ".join(regions), out, s.n_strands)
    return record
