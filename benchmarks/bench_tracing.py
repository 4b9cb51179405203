"""Stages II+III (issue 4) on stage-I-like Gaussians from the synthetic grooms.

    .venv/bin/python benchmarks/bench_tracing.py quality    # eyebrow, eyelash, dense beard
    .venv/bin/python benchmarks/bench_tracing.py ablations  # the paper's four ablations, one table
    .venv/bin/python benchmarks/bench_tracing.py scale      # 1M and 4.2M Gaussians via `strandcap trace`
    .venv/bin/python benchmarks/bench_tracing.py ceiling    # the quality rows on noise-free Gaussians
    .venv/bin/python benchmarks/bench_tracing.py calibrated # ... with defects as strandcap's stage I's
    .venv/bin/python benchmarks/bench_tracing.py retrace    # the tracer's retrace test on and off
    .venv/bin/python benchmarks/bench_tracing.py chains     # strands joining hairs end to end
    .venv/bin/python benchmarks/bench_tracing.py generators # the quality rows per groom generator
    .venv/bin/python benchmarks/bench_tracing.py subjects   # the quality rows over the paper's n grooms
    .venv/bin/python benchmarks/bench_tracing.py face       # lashes, brows and a beard in one trace
    .venv/bin/python benchmarks/bench_tracing.py arms eyebrow tracing.trace.cylinder_mm=0.05 ...
                                                            # presets against changed ones, per groom
    .venv/bin/python benchmarks/bench_tracing.py subjects scale --noise dense
                                                            # quality, subjects, scale on DENSE

Quality rows print F1 / SC / root accuracy at the paper's three thresholds next to the paper's
"Ours" row, with the strands' count and total length against the ground truth's (duplicates of one
hair raise SC and precision alike, so read them with the length and the stacked share, the
fraction of the length lying on another strand, ``strandcap.eval.stacking``). The ceiling rows run
the same grooms from noise-free Gaussians (``NOISE_FREE``: every needle on its hair, no gaps,
duplicates or outliers; a long beard of 5,000 strands and one of 33,500, the scale row's density,
too): what stages II+III lose on the grooms' geometry alone. The scale rows run the CLI in a child
process (its own peak RSS) on a beard of ~1M Gaussians and a long beard of ~4.2M, print per-step
timings and score the long beard too. The calibrated rows (``CALIBRATED``) take the generator's
two defects that differ most from strandcap's own stage I at the paper's pixel size and set them
to what that stage I gives (benchmarks/HISTORY.md, sixteenth session): fewer missing stretches,
noisier axes. Every quality row also gives stage I's support bound (``strandcap.eval.support``).
The ablations end with opacity weighting paired over ``OPACITY_SEEDS`` eyebrow grooms (mean
difference and its standard error), on the default generator and on one whose fainter needles err
more. The retrace rows run each groom with and without the tracer's retrace test (``retrace_mm``).
The chains rows give each groom's chained share (strands that run from one hair's end on along
another's, ``strandcap.eval.chaining``), the scores of the same strands cut at those hand-overs,
and on the eyebrow shorter TipLink reaches. The generators rows run the quality rows on the
default groom generator, with hairs that slide along the skin (``slide=True``) and with hair-hair
contact too (``contact=1``, ``strandcap.synth.collide``). The subjects rows average the quality
rows over as many grooms (seeds) per region as the paper averages subjects (``PAPER_SUBJECTS``:
eyebrow 5, eyelash 4, beard 3), with each score's spread over the grooms beside the paper's row.
``--noise NAME`` (``NOISES``) runs the quality, subjects, scale and ablations rows on another
generator; the scale rows then take as many hairs as give that generator ~1M and ~4.2M Gaussians
(``DENSE`` needs about a quarter of the default's), and the ablations' "+ unreliable" and
"fainter needles err more" arms add their defect to that generator's.
The face rows trace a full face (eyelashes, eyebrows and a beard on one head) in one run with
``region="auto"`` (each region's Gaussians with its preset), against each region traced alone and
against one preset (the beard's) for all. The arms rows (``arms GROOM [--seeds N] CHANGE ...``)
run the presets and, as one arm per argument, the presets with ``CHANGE`` (``--set`` syntax,
``tracing.trace.cylinder_mm=0.05``; several joined by ``;``) on the same grooms and Gaussians
(the subjects' seeds by default; ``--noise calibrated`` or ``noise-free`` for those inputs):
each arm's mean F1 / SC, its SC paired against the presets per groom, its strands' count, length
and stacked share against the GT's, the GT length traced once and twice for its own hair
(``strandcap.eval.doubling``), and where its SC is lost.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from common import peak_rss_mb, report  # noqa: E402

from strandcap.cli import _trace_config  # noqa: E402
from strandcap.core import GaussianSet, Strands  # noqa: E402
from strandcap.core.errors import StrandcapError  # noqa: E402
from strandcap.eval import THRESHOLDS, doubling, evaluate, evaluate_by_region, sc_breakdown  # noqa: E402
from strandcap.geometry import MeshQuery  # noqa: E402
from strandcap.pipeline import stage_one_support  # noqa: E402
from strandcap.resources import trace_peak_bytes  # noqa: E402
from strandcap.stages.grounding import (  # noqa: E402
    BeardGroundingConfig,
    EyebrowGroundingConfig,
    GroundingConfig,
    frontal_coordinates,
    ground,
)
from strandcap.stages.tracing import (  # noqa: E402
    MEAN_SHIFT_PRESETS,
    TRACE_PRESETS,
    TracingConfig,
    smooth_after_grounding,
    trace_gaussians,
)
from strandcap.synth.gaussians import NOISE_FREE, StageILikeConfig, gaussians_from_strands  # noqa: E402
from strandcap.synth.grooms import STYLES, make_groom  # noqa: E402
from strandcap.synth.head import load_head  # noqa: E402

PAPER = {
    "eyebrow": (0.622, 0.541, 0.806, 0.854, 0.953, 0.985),
    "eyelash": (0.729, 0.641, 0.972, 0.966, 0.996, 0.996),
    "beard": (0.922, 0.630, 0.992, 0.867, 0.996, 0.991),
}
#: subjects the paper's Table 2 averages per region (its n)
PAPER_SUBJECTS = {"eyebrow": 5, "eyelash": 4, "beard": 3}
ROOT_GOAL = {"eyebrow": 0.98, "eyelash": 0.98, "beard": 0.95, "mustache": 0.95}
GRAVITY = (0.0, -1.0, 0.0)
#: grooms (seeds) the opacity ablation is paired over
OPACITY_SEEDS = 8
#: faint, badly oriented Gaussians per true needle in the ablations' "+ unreliable" arms
UNRELIABLE_FRACTION = 0.5
#: the calibrated rows' input: the default defects, with the missing stretches and axis noise of
#: strandcap's stage I on the eyebrow demo at 1024 px (0.054 mm pixels, the paper's ~0.06 mm).
#: Measured there on two grooms (support bound, bench_stage1_noise): 0.4-0.5% of the hair length
#: in interior gaps (the default generator: 4-5%; the 512-px beard patch: 0.5%) and a median
#: axis error of 6.1-6.6 deg (default: 3.4-3.6 deg). missing_fraction 0.01 gives 0.6-1.0% gaps;
#: 7 deg of axis noise gives a median error of about 6 deg.
CALIBRATED = replace(StageILikeConfig(), missing_fraction=0.01, direction_noise_deg=7.0)
#: ... and as many needles, as faint, as strandcap's stage I leaves on a hair. On the 512-px
#: beard patch (0.11 mm pixels) stage I left 12.6 needles per mm of hair after filtering, opacity
#: median 0.09, 14 um from the hair (median); the generator 3.5 per mm, opacity 0.61, 26 um.
#: There ``mean_shift.sigma_p_mm`` 0.05 -> 0.03 doubled hair on stage I's output (traced twice
#: 10.9% -> 15.8%) but not on the generator's (4.5% -> 4.9%), nor on ``CALIBRATED`` (5.2% ->
#: 6.8%); with these needles 5.5% -> 11.5% (``bench_footprint.py --generator``, forty-first
#: session). Presets searched on the default generator should be checked here too.
DENSE = replace(CALIBRATED, spacing_mm=0.08, opacity=(0.03, 0.3), position_noise_mm=0.015)


#: the tightest threshold per region (distance, angle): where the chained share labels hairs
THRESHOLDS_TIGHT = {hair: THRESHOLDS[hair][0] for hair in ("eyebrow", "eyelash", "beard", "mustache")}

NOISE_NAMES = {
    id(NOISE_FREE): " (noise-free)",
    id(CALIBRATED): " (calibrated to stage I)",
    id(DENSE): " (stage I's needle density)",
}
#: ``arms --noise`` inputs
NOISES = {"default": None, "calibrated": CALIBRATED, "dense": DENSE, "noise-free": NOISE_FREE}


def noise_suffix(noise: str) -> str:
    """The results-file suffix for a :data:`NOISES` name ('' for the default generator)."""
    return "" if noise == "default" else "_" + noise.replace("-", "_")


def fmt_scores(ev) -> str:
    return " / ".join(f"{x.f1:.3f}, {x.sc:.3f}" for x in ev.scores)


def fmt_roots(ev) -> str:
    return " / ".join(f"{x.root_accuracy:.3f}" for x in ev.scores)


def sc_losses(pred, gt, hair, top: int = 3) -> tuple[str, list]:
    """Where SC is lost at the loosest threshold: the ``top`` categories as text, and the whole
    breakdown (``strandcap.eval.sc_breakdown``) for the JSON record."""
    rows = sc_breakdown(pred, gt, region=hair)
    last = rows[-1]
    worst = sorted(last.loss.items(), key=lambda kv: -kv[1])[:top]
    text = "; SC lost at the loosest threshold (GT strands): " + ", ".join(
        f"{name} {value:.1f}" for name, value in worst if value > 0
    )
    return text, [r.to_dict() for r in rows]


def support_text(g, gt, hair, q) -> tuple[str, dict]:
    """The support bound (``strandcap.eval.support``) of ``gt`` given the Gaussians stage II keeps:
    the SC a tracer reaches that bridges every gap and never extends past the Gaussians."""
    b = stage_one_support(g, gt, hair, q)
    return "; " + b.summary(), b.to_dict()


def pipeline(g, skin, q, hair, tracing=None, grounding=None, traced: dict | None = None):
    """Stage II + III; returns strands and per-step seconds. ``traced``, where given, gets the
    stage II strands before grounding under ``"strands"`` (what a grounding ablation must start
    from: grounded strands have their roots on the mesh already)."""
    steps = {}
    tcfg = tracing or TracingConfig(region=hair)
    s = trace_gaussians(g, skin, tcfg, q, on_step=lambda n, sec, _: steps.__setitem__(n, sec))
    if traced is not None:
        traced["strands"] = s
    t = time.perf_counter()
    s = ground(s, skin, GRAVITY, grounding or GroundingConfig(region=hair), q)
    steps["ground"] = time.perf_counter() - t
    s = smooth_after_grounding(s, tcfg, lambda n, sec, _: steps.__setitem__(n, sec))
    return s, steps


def scored_cases(cases, skin, q, hair, tracing=None, grounding=None):
    """For each ``(gt, g)`` of ``cases``: ``(gt, strands, evaluation)``, the strands stages II+III
    trace from ``g`` with these configs (None: the region's presets) scored against ``gt``."""
    for gt, g in cases:
        s, _ = pipeline(g, skin, q, hair, tracing=tracing, grounding=grounding)
        yield gt, s, evaluate(s, gt, region=hair)


def shape_ratios(s, gt, ev) -> tuple[float, float, float, float]:
    """Strand count and length against the GT's, and the stacked share of each."""
    return s.n_strands / gt.n_strands, ev.total_length_ratio, ev.stacked_share, ev.gt_stacked_share


def quality_row(
    groom, skin, q, noise: StageILikeConfig | None = None, count: int | None = None, label="", **style
):
    """Stages II+III on ``groom``'s Gaussians (stage-I-like, or ``noise``) against its strands
    (``style``: GroomStyle fields to override, named by ``label`` in the row)."""
    hair = STYLES[groom].hair_type
    gt = make_groom(groom, skin, seed=0, count=count, **style)
    g = gaussians_from_strands(gt, skin, noise, seed=0)
    s, steps = pipeline(g, skin, q, hair)
    ev = evaluate(s, gt, region=hair)
    paper = PAPER[hair if hair in PAPER else "beard"]
    ok_f1_sc = all(x.f1 >= paper[2 * i] and x.sc >= paper[2 * i + 1] for i, x in enumerate(ev.scores))
    ok_root = min(x.root_accuracy for x in ev.scores) >= ROOT_GOAL[hair]
    losses, breakdown = sc_losses(s, gt, hair)
    support, support_record = support_text(g, gt, hair, q)
    return {
        "benchmark": f"{groom}{NOISE_NAMES.get(id(noise), '')}{label}: {len(g)} Gaussians -> "
        f"{s.n_strands} strands (GT {gt.n_strands}), {s.arc_lengths().sum() / 1e3:.2f} m of hair (GT "
        f"{gt.arc_lengths().sum() / 1e3:.2f} m), {stacked_text(ev)}, {100 * s.grounded.mean():.0f}% rooted; "
        + ", ".join(f"{k} {v:.1f} s" for k, v in steps.items()),
        "value": f"F1, SC {fmt_scores(ev)}; root acc {fmt_roots(ev)}" + losses + support,
        "goal": "paper "
        + " / ".join(f"{paper[i]:.3f}, {paper[i + 1]:.3f}" for i in (0, 2, 4))
        + f"; root >= {ROOT_GOAL[hair]}",
        "ok": ok_f1_sc and ok_root,
        "evaluation": ev.to_dict(),
        "sc_breakdown": breakdown,
        "support": support_record,
        "seconds": steps,
    }


def counted_every_d(pred, gt, hair):
    """The scores with the points resampled every d counted themselves, as ``evaluate`` counted
    them before 2026-12-22 (``subdivisions=1``; ``strandcap.eval.metrics``), side by side."""
    return evaluate(pred, gt, region=hair, subdivisions=1).scores


def subject_rows(skin, q, noise: StageILikeConfig | None = None):
    """The quality rows averaged over ``PAPER_SUBJECTS[hair]`` grooms (seeds 0..n-1, each a new
    groom and its stage-I-like Gaussians), as the paper's Table 2 averages F1 and SC over n
    subjects: the mean, the standard deviation over the grooms and the lowest groom per score,
    against the paper's row (goal met when the means reach it and the lowest root accuracy its
    goal). Seeds vary hair placement, lengths and curl within one style, not the style itself.
    ``noise``: the generator's defects (default its own; ``--noise dense`` for stage I's needle
    density and opacity)."""
    rows = []
    for groom in ("eyebrow", "eyelash", "beard"):
        hair = STYLES[groom].hair_type
        n = PAPER_SUBJECTS[hair]
        scores, roots, seconds, before = [], [], [], []
        for seed in range(n):
            gt = make_groom(groom, skin, seed=seed)
            g = gaussians_from_strands(gt, skin, noise, seed=seed)
            t = time.perf_counter()
            s, _ = pipeline(g, skin, q, hair)
            seconds.append(time.perf_counter() - t)
            ev = evaluate(s, gt, region=hair)
            scores.append([y for x in ev.scores for y in (x.f1, x.sc)])
            roots.append(min(x.root_accuracy for x in ev.scores))
            before.append([y for x in counted_every_d(s, gt, hair) for y in (x.f1, x.sc)])
        a = np.array(scores)
        mean, sd, low = a.mean(0), a.std(0, ddof=1), a.min(0)
        mean_before = np.array(before).mean(0)
        paper = PAPER[hair]
        pairs = [(0, 1), (2, 3), (4, 5)]
        rows.append(
            {
                "benchmark": f"{groom}{NOISE_NAMES.get(id(noise), '')}, {n} grooms (the paper's n): "
                "stages II+III, "
                f"{np.mean(seconds):.1f} s a groom",
                "value": "mean F1, SC "
                + " / ".join(f"{mean[i]:.4f}, {mean[j]:.4f}" for i, j in pairs)
                + "; sd "
                + " / ".join(f"{sd[i]:.4f}, {sd[j]:.4f}" for i, j in pairs)
                + "; lowest groom "
                + " / ".join(f"{low[i]:.4f}, {low[j]:.4f}" for i, j in pairs)
                + f"; root acc mean {np.mean(roots):.3f}, lowest {min(roots):.3f}"
                + "; points counted every d (before 2026-12-22): mean F1, SC "
                + " / ".join(f"{mean_before[i]:.4f}, {mean_before[j]:.4f}" for i, j in pairs),
                "goal": "paper "
                + " / ".join(f"{paper[i]:.3f}, {paper[j]:.3f}" for i, j in pairs)
                + f"; root >= {ROOT_GOAL[hair]}",
                "ok": bool(np.all(mean >= np.array(paper)) and min(roots) >= ROOT_GOAL[hair]),
                "scores": a.tolist(),
                "scores_counted_every_d": before,
                "root_accuracy": roots,
                "seconds": seconds,
            }
        )
    return rows


def arm_rows(
    skin,
    q,
    groom: str,
    changes: list[str],
    seeds: int | None = None,
    noise: StageILikeConfig | None = None,
    count: int | None = None,
) -> list[dict]:
    """The presets and each of ``changes`` (one arm each; ``;`` joins several overrides in one arm)
    on ``seeds`` grooms of style ``groom`` (default: the paper's n for its hair type) and their
    stage-I-like Gaussians (``noise``: the generator's defects, default its own; ``count``
    hairs, default the style's). Per arm: mean F1 / SC at the region's thresholds; the paired SC
    difference from the presets (mean, standard error, grooms ahead) at each threshold; strand
    count, total length and stacked share against the GT's; the GT length traced once and twice
    for its own hair (``strandcap.eval.doubling``); the largest SC losses at the loosest
    threshold, in GT strands per groom. Duplicated hair raises SC, so read it with the length
    and the doubled share."""
    hair = STYLES[groom].hair_type
    n = seeds or PAPER_SUBJECTS.get(hair, 3)
    arms = []
    for change in [""] + changes:
        try:  # what `strandcap trace --region HAIR --set ...` would run, checked the same way
            arms.append(
                (change or "presets", _trace_config(hair, [c for c in change.split(";") if c.strip()]))
            )
        except StrandcapError as exc:
            raise SystemExit(f"bench_tracing.py arms: {exc}") from None
    cases = []
    for seed in range(n):
        gt = make_groom(groom, skin, seed=seed, count=count)
        cases.append((gt, gaussians_from_strands(gt, skin, noise, seed=seed)))
    per_arm = []
    for label, (tracing, grounding) in arms:
        sc, f1, extra, lost = [], [], [], {}
        t = time.perf_counter()
        for gt, s, ev in scored_cases(cases, skin, q, hair, tracing, grounding):
            sc.append([x.sc for x in ev.scores])
            f1.append([x.f1 for x in ev.scores])
            twice = doubling(s, gt)
            extra.append((*shape_ratios(s, gt, ev), twice.covered, twice.doubled))
            loosest = [(ev.scores[-1].distance_mm, ev.scores[-1].angle_deg)]
            for k, v in sc_breakdown(s, gt, thresholds=loosest)[0].loss.items():
                lost[k] = lost.get(k, 0.0) + v / n
        seconds = time.perf_counter() - t
        per_arm.append((label, np.array(sc), np.array(f1), np.array(extra).mean(0), lost, seconds))
    base_sc = per_arm[0][1]
    rows = []
    for label, sc, f1, (strands, length, stacked, gt_stacked, covered, doubled), lost, seconds in per_arm:
        d = sc - base_sc
        paired = ""
        if label != "presets":
            se = d.std(0, ddof=1) / np.sqrt(n) if n > 1 else np.zeros(d.shape[1])
            paired = "; SC vs presets " + " / ".join(
                f"{m:+.4f} +- {e:.4f} (ahead {int((c > 0).sum())}/{n})"
                for m, e, c in zip(d.mean(0), se, d.T, strict=True)
            )
        worst = sorted(lost.items(), key=lambda kv: -kv[1])[:3]
        rows.append(
            {
                "benchmark": f"{groom}{NOISE_NAMES.get(id(noise), '')}, {n} grooms: {label} "
                f"({seconds:.0f} s)",
                "value": "mean F1, SC "
                + " / ".join(f"{a:.4f}, {b:.4f}" for a, b in zip(f1.mean(0), sc.mean(0), strict=True))
                + paired
                + f"; {strands:.3f}x the GT's strands, {length:.3f}x its length, stacked "
                f"{100 * stacked:.1f}% (GT {100 * gt_stacked:.1f}%), GT length traced for its own hair "
                f"{100 * covered:.1f}%, twice {100 * doubled:.2f}%; SC lost at the loosest threshold "
                "(GT strands a groom): " + ", ".join(f"{k} {v:.1f}" for k, v in worst if v > 0),
                "scores": {"f1": f1.tolist(), "sc": sc.tolist()},
                "sc_lost": lost,
            }
        )
    return rows


#: the full face's grooms: (groom, hair count or None for the style's own)
FACE_GROOMS = (("eyelash", None), ("eyebrow", None), ("beard", 5000))


def face_rows(skin, q):
    """Eyelashes, eyebrows and a 5,000-hair beard on one head, their stage-I-like Gaussians in
    one set. Three arms, F1 / SC / root accuracy per region (``strandcap.eval.evaluate_by_region``:
    a region's ground truth against the strands stage III gave its family of regions; beard and
    mustache score one another):
    each groom's Gaussians traced alone with its region's preset (what the paper does, one
    capture per region); all of them in one run with ``region="auto"``; and all in one run with
    the beard's preset (``region="beard"`` for tracing, grounding per region by the labels: what
    ``strandcap trace --region auto`` did before 2026-12-20)."""
    grooms = [(name, make_groom(name, skin, seed=0, count=n)) for name, n in FACE_GROOMS]
    gauss = [gaussians_from_strands(gt, skin, None, seed=0) for _, gt in grooms]
    together = GaussianSet.concatenate(gauss)
    gt_all = Strands.concatenate([gt for _, gt in grooms])

    rows = []
    t = time.perf_counter()
    hair_of = {name: STYLES[name].hair_type for name, _ in grooms}
    alone = [pipeline(g, skin, q, hair_of[name])[0] for (name, _), g in zip(grooms, gauss, strict=True)]
    t_alone = time.perf_counter() - t
    arms = [("each region alone (its preset)", Strands.concatenate(alone), t_alone)]
    for label, tracing in (
        ("one run, region auto", TracingConfig(region="auto")),
        ("one run, the beard's preset for all", TracingConfig(region="beard")),
    ):
        t = time.perf_counter()
        s, _ = pipeline(together, skin, q, "auto", tracing=tracing, grounding=GroundingConfig(region="auto"))
        arms.append((label, s, time.perf_counter() - t))
    face_picture(arms[1][1], grooms, skin, q)
    for label, s, sec in arms:
        texts, record = [], {}
        for name, ev in evaluate_by_region(s, gt_all).items():
            texts.append(f"{name} {fmt_scores(ev)}, root {min(x.root_accuracy for x in ev.scores):.3f}")
            record[name] = ev.to_dict()
        rows.append(
            {
                "benchmark": f"full face ({len(together)} Gaussians), {label}: {s.n_strands} strands, "
                f"stages II+III {sec:.1f} s",
                "value": "; ".join(texts),
                "evaluation": record,
                "seconds": sec,
            }
        )
    return rows


def face_picture(s, grooms, skin, q, name="full_face_auto.png"):
    """The left eye's lashes and brow and the beard: the ground truth (left) and the strands of
    the ``region="auto"`` run (right), coloured by region."""
    import cv2

    from strandcap.core import Cameras
    from strandcap.core.cameras import look_at
    from strandcap.io.images import write_image
    from strandcap.render.preview import render_preview
    from strandcap.report import region_colors

    gt = Strands.concatenate([g for _, g in grooms])
    lash = grooms[0][1]
    left = lash.roots[:, 0] > 0 if (lash.roots[:, 0] > 0).any() else np.ones(lash.n_strands, bool)
    target = lash.roots[left].mean(0) + np.array([0.0, 8.0, 0.0])
    w = h = 560
    K = np.array([[2.0 * w, 0, w / 2], [0, 2.0 * w, h / 2], [0, 0, 1.0]])
    tiles = []
    for strands, title in ((gt, "ground truth"), (s, "one trace, region auto")):
        for eye, aim, f in (
            (target + [25.0, 5.0, 110.0], target, 2.0),
            ((0.0, -60.0, 380.0), (0.0, -10.0, 60.0), 1.2),
        ):
            k = K.copy()
            k[0, 0] = k[1, 1] = f * w
            cams = Cameras(look_at(eye, aim)[None], k[None], [w], [h])
            img = render_preview(cams, 0, skin, strands, strand_colors=region_colors(strands), query=q)
            img = np.ascontiguousarray((img * 255).astype(np.uint8))
            cv2.putText(img, title, (12, 28), cv2.FONT_HERSHEY_SIMPLEX, 0.7, (0, 0, 0), 1, cv2.LINE_AA)
            tiles.append(img)
    grid = np.vstack([np.hstack(tiles[0::2]), np.hstack(tiles[1::2])])
    DOCS.mkdir(parents=True, exist_ok=True)
    write_image(DOCS / name, grid.astype(np.float32) / 255.0)


#: the default groom generator, hairs that slide along the skin, and sliding with hair-hair contact
GENERATORS = (
    (" [default generator]", {}),
    (" [slide=True]", {"slide": True}),
    (" [slide=True, contact=1]", {"slide": True, "contact": 1.0}),
)


def generator_rows(skin, q):
    """The quality rows (and a 5,000-hair long beard) on each of ``GENERATORS``, side by side:
    what the grooms' geometry, rather than stages II+III, does to the scores."""
    rows = []
    for groom, count in (("eyebrow", None), ("eyelash", None), ("beard", None), ("long_beard", 5000)):
        for label, style in GENERATORS:
            rows.append(quality_row(groom, skin, q, count=count, label=label, **style))
    return rows


def stacked_text(ev) -> str:
    """The groom's stacked share (``strandcap.eval.stacking``) beside the GT's, its chained
    share (``strandcap.eval.chaining``) and its length distribution's distance from the GT's."""
    return (
        f"stacked {100 * ev.stacked_share:.1f}% (GT {100 * ev.gt_stacked_share:.1f}%), "
        f"chained {100 * ev.chained_share:.1f}% of the strands, length W1 {ev.length_wasserstein_mm:.2f} mm"
    )


def retrace_rows(skin, q):
    """The tracer's retrace test (``TraceConfig.retrace_mm``) against none (the seventeenth
    session's stage II), side by side on each groom's stage-I-like Gaussians: F1 / SC, the
    length of hair against the GT's and the stacked share, which F1 and SC do not see."""
    rows = []
    for groom, count in (("eyebrow", None), ("eyelash", None), ("beard", None), ("long_beard", 5000)):
        hair = STYLES[groom].hair_type
        gt = make_groom(groom, skin, seed=0, count=count)
        g = gaussians_from_strands(gt, skin, seed=0)
        for name, retrace in (("retrace test (full)", None), ("no retrace test", 0.0)):
            tcfg = TracingConfig(region=hair)
            if retrace is not None:
                tcfg = replace(tcfg, trace=replace(tcfg.trace_config(), retrace_mm=retrace))
            s, _ = pipeline(g, skin, q, hair, tracing=tcfg)
            ev = evaluate(s, gt, region=hair)
            rows.append(
                {
                    "benchmark": f"{groom}{'' if count is None else f' {count}'}: {name}",
                    "value": f"F1, SC {fmt_scores(ev)}; {s.n_strands} strands (GT {gt.n_strands}), "
                    f"length {ev.total_length_ratio:.2f}x the GT's, {stacked_text(ev)}",
                    "evaluation": ev.to_dict(),
                }
            )
    return rows


def chain_rows(skin, q):
    """Chained strands (``strandcap.eval.chaining``): per groom, the production output, the same
    output cut at every hand-over (``cut_at_hand_overs``: what the chains buy in F1 / SC), and on
    the eyebrow TipLink's reach (``StitchConfig.link_mm``) and its hand-over test
    (``StitchConfig.handover_lateral_mm``) against the chaining they cause."""
    from strandcap.eval.chaining import ChainLabels, cut_at_hand_overs

    rows = []
    for groom, count in (("eyebrow", None), ("eyelash", None), ("beard", None), ("long_beard", 5000)):
        hair = STYLES[groom].hair_type
        gt = make_groom(groom, skin, seed=0, count=count)
        g = gaussians_from_strands(gt, skin, seed=0)
        tcfg = TracingConfig(region=hair)
        arms = [("production", tcfg)]
        if groom == "eyebrow":
            for link in (2.0, 1.5):
                shorter = replace(tcfg.stitch_config(), link_mm=link)
                arms.append((f"link_mm {link:g}", replace(tcfg, stitch=shorter)))
            for lateral in (0.3, 0.2):
                handover = replace(tcfg.stitch_config(), handover_lateral_mm=lateral)
                arms.append((f"hand-over test {lateral:g} mm", replace(tcfg, stitch=handover)))
        for name, cfg in arms:
            s, _ = pipeline(g, skin, q, hair, tracing=cfg)
            tight = THRESHOLDS_TIGHT[hair]
            variants = [(name, s)]
            if name == "production":
                cut = cut_at_hand_overs(s, gt, ChainLabels.at(*tight))
                variants.append(("production cut at its hand-overs", cut))
            for label, x in variants:
                ev = evaluate(x, gt, region=hair)
                rows.append(
                    {
                        "benchmark": f"{groom}{'' if count is None else f' {count}'}: {label}",
                        "value": f"F1, SC {fmt_scores(ev)}; {x.n_strands} strands (GT {gt.n_strands}), "
                        f"length {ev.total_length_ratio:.2f}x, {ev.hand_overs} hand-overs, "
                        + stacked_text(ev),
                        "evaluation": ev.to_dict(),
                    }
                )
    return rows


def glabella_subset(s, skin, gt):
    """Strands whose midpoint lies in the innermost quarter of each brow (as the GT spans it)."""
    cfg = EyebrowGroundingConfig()
    a_gt, _, _ = frontal_coordinates(0.5 * (gt.roots + gt.tips), skin, GRAVITY, cfg)
    lo = a_gt.min()
    cut = lo + 0.25 * (a_gt.max() - lo)
    a, _, _ = frontal_coordinates(0.5 * (s.roots + s.tips), skin, GRAVITY, cfg)
    return s[a <= cut], gt[a_gt <= cut]


DOCS = Path(__file__).parent.parent / "docs" / "tracing"


def root_correct(pred, gt):
    """Per predicted strand: True / False where most of its points near GT (0.5 mm, 20 deg) run
    the same / the opposite way as that GT; None-like (-1) where undecided. ``(S,)`` int8."""
    import numpy as np
    from scipy.spatial import cKDTree

    d, i = cKDTree(gt.points).query(pred.points, distance_upper_bound=0.5, workers=-1)
    ok = np.isfinite(d)
    dots = np.sum(pred.tangents() * gt.tangents()[np.where(ok, i, 0)], 1)
    ok &= np.abs(dots) > np.cos(np.radians(20))
    sid = np.repeat(np.arange(pred.n_strands), pred.counts)
    fw = np.bincount(sid, weights=ok & (dots > 0), minlength=pred.n_strands)
    bw = np.bincount(sid, weights=ok & (dots < 0), minlength=pred.n_strands)
    return np.where(fw + bw < 2, -1, (fw > bw).astype(np.int8)).astype(np.int8)


def picture(strands, gt, skin, q, eye, target, name, title):
    """Strands over the skin from ``eye``: green = root at the GT root end, red = reversed."""
    import cv2
    import numpy as np

    from strandcap.core import Cameras
    from strandcap.core.cameras import look_at
    from strandcap.io.images import write_image
    from strandcap.render.preview import render_preview

    w = h = 640
    K = np.array([[2.2 * w, 0, w / 2], [0, 2.2 * w, h / 2], [0, 0, 1.0]])
    cams = Cameras(look_at(eye, target)[None], K[None], [w], [h])
    ok = root_correct(strands, gt)
    colors = np.where(
        (ok == 1)[:, None], [0.1, 0.6, 0.1], np.where((ok == 0)[:, None], [0.9, 0.1, 0.1], [0.5] * 3)
    )
    img = render_preview(cams, 0, skin, strands, strand_colors=colors, query=q)
    img = np.ascontiguousarray((img * 255).astype(np.uint8))
    cv2.putText(img, title, (12, 28), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 0, 0), 1, cv2.LINE_AA)
    DOCS.mkdir(parents=True, exist_ok=True)
    write_image(DOCS / name, img.astype(np.float32) / 255.0)


def crossing_patch(n_per_layer=200, angle_deg=35.0, spacing_mm=0.35, seed=0):
    """A dense patch of two crossing layers of straight 12 mm strands in one plane (no mesh)."""
    import numpy as np

    from strandcap.core import Strands

    rng = np.random.default_rng(seed)
    polys = []
    for layer, ang in enumerate((0.0, np.radians(angle_deg))):
        d = np.array([np.cos(ang), np.sin(ang), 0.0])
        perp = np.array([-np.sin(ang), np.cos(ang), 0.0])
        for k in range(n_per_layer):
            c = (k - n_per_layer / 2) * spacing_mm * perp + rng.normal(0, 0.03, 3) * [1, 1, 0]
            c[2] = 0.03 * layer
            t = np.linspace(-6.0, 6.0, 49)[:, None]
            polys.append(c + t * d)
    return Strands.from_list(polys)


def ablations(skin, q, noise_name: str = "default"):
    """The paper's ablations side by side, on the generator ``NOISES[noise_name]``."""
    noise = NOISES[noise_name]
    base = noise or StageILikeConfig()
    gen = NOISE_NAMES.get(id(noise), "")
    pic = noise_suffix(noise_name)
    rows = []
    # crossing-aware suppression where it matters: a dense patch of crossing strands, scored
    # after tracing alone and after stitching (which re-joins strands broken at crossings)
    from strandcap.stages.tracing import FilterConfig, TraceConfig, stitch, trace
    from strandcap.stages.tracing.filtering import filter_mask, mean_shift, split_needles

    gt = crossing_patch()
    g = gaussians_from_strands(gt, None, noise, seed=0)
    pts = mean_shift(
        split_needles(g.subset(filter_mask(g, FilterConfig())), FilterConfig()), MEAN_SHIFT_PRESETS["beard"]
    )
    for r_c in (0.12, 0.3):
        for name, aware in (("crossing-aware (full)", True), ("no crossing-aware suppression", False)):
            raw = trace(pts, TraceConfig(crossing_aware=aware, cylinder_mm=r_c))
            ev_raw = evaluate(raw, gt, region="beard")
            st = stitch(raw)
            ev = evaluate(st, gt, region="beard")
            rows.append(
                {
                    "benchmark": f"crossing patch{gen} ({gt.n_strands}, 35 deg) cylinder {r_c} mm: {name}",
                    "value": "traced: recall "
                    + " / ".join(f"{x.recall:.3f}" for x in ev_raw.scores)
                    + f", F1, SC {fmt_scores(ev_raw)} ({raw.n_strands} strands); stitched: recall "
                    + " / ".join(f"{x.recall:.3f}" for x in ev.scores)
                    + f", F1, SC {fmt_scores(ev)} ({st.n_strands} strands)",
                }
            )
    # stage II ablations on the dense beard (crossings) and the eyebrow (SC)
    # "+ unreliable": the generator with the paper's faint, badly oriented Gaussians added
    # (StageILikeConfig.unreliable_fraction), the population opacity weighting is meant for
    cases = [(groom, unreliable) for unreliable in (False, True) for groom in ("beard", "eyebrow")]
    traced = {}  # groom -> (full method's stage II strands before grounding, GT), for stage III's ablations
    for groom, unreliable in cases:
        hair = STYLES[groom].hair_type
        gt = make_groom(groom, skin, seed=0)
        source = replace(base, unreliable_fraction=UNRELIABLE_FRACTION) if unreliable else noise
        g = gaussians_from_strands(gt, skin, source, seed=0)
        preset = TRACE_PRESETS[hair]
        variants = {
            "full method": TracingConfig(region=hair),
            "no opacity weighting": TracingConfig(
                region=hair,
                mean_shift=replace(MEAN_SHIFT_PRESETS[hair], opacity_weighting=False),
                trace=replace(preset, opacity_weighting=False),
            ),
        }
        if not unreliable:
            variants["no crossing-aware suppression"] = TracingConfig(
                region=hair, trace=replace(preset, crossing_aware=False)
            )
        for name, tcfg in variants.items():
            ungrounded = {}
            s, steps = pipeline(g, skin, q, hair, tracing=tcfg, traced=ungrounded)
            ev = evaluate(s, gt, region=hair)
            rows.append(
                {
                    "benchmark": f"{groom}{gen}{' + unreliable' * unreliable}: {name} "
                    f"({s.n_strands} strands)",
                    "value": "recall "
                    + " / ".join(f"{x.recall:.3f}" for x in ev.scores)
                    + f"; F1, SC {fmt_scores(ev)}",
                    "evaluation": ev.to_dict(),
                }
            )
            if name == "full method" and not unreliable:
                traced[groom] = (ungrounded["strands"], gt)
    rows += opacity_over_seeds(skin, q, noise=noise)
    # stage III ablations: gravity for beards, projection for eyebrows near the glabella
    s, gt = traced["beard"]
    for name, cfg in {
        "gravity-blended reference (full)": BeardGroundingConfig(),
        "normal-only reference": BeardGroundingConfig(use_gravity=False),
    }.items():
        out = ground(s, skin, GRAVITY, GroundingConfig(region="beard", beard=cfg), q)
        out = smooth_after_grounding(out, TracingConfig(region="beard"))
        ev = evaluate(out, gt, region="beard")
        tag = "gravity" if cfg.use_gravity else "normal"
        picture(
            out,
            gt,
            skin,
            q,
            (-160.0, -90.0, 120.0),
            (0.0, -75.0, 40.0),
            f"beard_{tag}{pic}.png",
            f"beard, {name}: green = root right, red = reversed",
        )
        rows.append({"benchmark": f"beard{gen} grounding: {name}", "value": f"root acc {fmt_roots(ev)}"})
    gt_flat = make_groom("eyebrow", skin, seed=0, elevation_deg=(2.0, 6.0))
    g_flat = gaussians_from_strands(gt_flat, skin, noise, seed=0)
    flat = trace_gaussians(g_flat, skin, TracingConfig(region="eyebrow"), q)
    brows = ((traced["eyebrow"], f"eyebrow{gen}"), ((flat, gt_flat), f"flat-lying eyebrow{gen} (2-6 deg)"))
    for (s, gt), brow in brows:
        rows += eyebrow_grounding_rows(s, gt, skin, q, brow, pic)
    return rows


def opacity_over_seeds(skin, q, seeds: int = OPACITY_SEEDS, noise: StageILikeConfig | None = None):
    """Opacity weighting against its ablation on the eyebrow over ``seeds`` grooms (each seed a
    new groom and its Gaussians), paired per seed: one run's SC differences are a few
    thousandths, the size of a groom's own scatter. Two generators: the default one (opacity
    drawn independently of a needle's error) and one whose fainter needles err more
    (``opacity_reliability`` 2, RMS error unchanged), as the paper observes of stage I; both
    from ``noise``'s generator where given."""
    base = noise or StageILikeConfig()
    tag = NOISE_NAMES.get(id(noise), "")
    rows = []
    hair = "eyebrow"
    ablation = TracingConfig(
        region=hair,
        mean_shift=replace(MEAN_SHIFT_PRESETS[hair], opacity_weighting=False),
        trace=replace(TRACE_PRESETS[hair], opacity_weighting=False),
    )
    for label, gen in (
        ("default generator" if noise is None else "generator", base),
        ("fainter needles err more (opacity_reliability 2)", replace(base, opacity_reliability=2.0)),
    ):
        full, abl = [], []
        for seed in range(seeds):
            gt = make_groom(hair, skin, seed=seed)
            g = gaussians_from_strands(gt, skin, gen, seed=seed)
            for arm, cfg in ((full, None), (abl, ablation)):
                ev = evaluate(pipeline(g, skin, q, hair, tracing=cfg)[0], gt, region=hair)
                arm.append([x.sc for x in ev.scores] + [x.f1 for x in ev.scores])
        full, abl = np.array(full), np.array(abl)
        d = full - abl
        se = d.std(0, ddof=1) / np.sqrt(len(d))
        rows.append(
            {
                "benchmark": f"eyebrow{tag}, {label}, {seeds} grooms: opacity weighting (full) against none",
                "value": "mean SC full "
                + " / ".join(f"{x:.4f}" for x in full[:, :3].mean(0))
                + ", ablation "
                + " / ".join(f"{x:.4f}" for x in abl[:, :3].mean(0))
                + "; full - ablation "
                + " / ".join(f"{m:+.4f} +- {e:.4f}" for m, e in zip(d[:, :3].mean(0), se[:3], strict=True))
                + f" (standard error; full ahead in {' / '.join(str(int(x)) for x in (d[:, :3] > 0).sum(0))}"
                + f" of {seeds}); F1 full - ablation "
                + " / ".join(f"{m:+.4f}" for m in d[:, 3:].mean(0)),
                "full": full.tolist(),
                "ablation": abl.tolist(),
            }
        )
    return rows


def eyebrow_grounding_rows(s, gt, skin, q, brow, suffix=""):
    rows = []
    for name, method in {"projection (full)": "projection", "3D proximity": "proximity"}.items():
        cfg = GroundingConfig(region="eyebrow", eyebrow=EyebrowGroundingConfig(method=method))
        # from the traced strands, whose ends are as stage II left them: grounded ones already
        # have a root snapped onto the mesh, which 3D proximity would then always pick
        out = smooth_after_grounding(ground(s, skin, GRAVITY, cfg, q), TracingConfig(region="eyebrow"))
        sub, sub_gt = glabella_subset(out, skin, gt)
        picture(
            out,
            gt,
            skin,
            q,
            (0.0, 30.0, 330.0),
            (0.0, 20.0, 60.0),
            f"eyebrow_{'flat_' if 'flat' in brow else ''}{method}{suffix}.png",
            f"{brow}, {name} grounding: green = root right, red = reversed",
        )
        ev_all = evaluate(out, gt, region="eyebrow")
        ev = evaluate(sub, sub_gt, region="eyebrow")
        rows.append(
            {
                "benchmark": f"{brow} grounding: {name}",
                "value": f"root acc near the glabella {fmt_roots(ev)} ({sub.n_strands} strands); "
                f"whole brow {fmt_roots(ev_all)}",
            }
        )
    return rows


CHILD = """
import resource, sys
from strandcap.cli import app
try:
    app(sys.argv[1:], standalone_mode=False)
finally:
    print("PEAK_RSS_MB", resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, file=sys.stderr)
"""


#: the scale rows' hair counts on the default generator (~1M and ~4.2M Gaussians)
SCALE_COUNTS = {"beard": 26000, "long_beard": 33500}


def scale_counts(skin, noise: StageILikeConfig | None) -> dict[str, int]:
    """Hair counts that give ``noise``'s generator the scale rows' Gaussian counts: the default
    counts scaled by Gaussians per hair on a 1,000-hair probe of each groom (a denser generator
    needs fewer hairs for the same input size)."""
    if noise is None:
        return dict(SCALE_COUNTS)
    counts = {}
    for groom, count in SCALE_COUNTS.items():
        gt = make_groom(groom, skin, seed=0, count=1000)
        base = len(gaussians_from_strands(gt, skin, seed=0))
        ratio = base / len(gaussians_from_strands(gt, skin, noise, seed=0))
        counts[groom] = int(round(count * ratio, -2))
    return counts


def scale(skin, noise: StageILikeConfig | None = None):
    # the inputs (about 400 MB of .ply) go when the row is done
    with tempfile.TemporaryDirectory(prefix="strandcap-scale-") as tmp:
        return _scale_rows(skin, Path(tmp), noise)


def _scale_rows(skin, work: Path, noise: StageILikeConfig | None = None):
    from strandcap.io import read_strands, write_gaussians, write_mesh

    rows = []
    q = MeshQuery(skin)
    write_mesh(skin, work / "head.obj")
    counts = scale_counts(skin, noise)
    name = NOISE_NAMES.get(id(noise), "")
    cases = [
        (f"beard ~1M{name}", "beard", {"count": counts["beard"]}, 60.0),
        (f"long beard ~4.2M{name}", "long_beard", {"count": counts["long_beard"]}, 300.0),
    ]
    for label, groom, kw, limit in cases:
        gt = make_groom(groom, skin, seed=0, **kw)
        g = gaussians_from_strands(gt, skin, noise, seed=0)
        write_gaussians(g, work / f"{groom}.ply")
        out = work / f"{groom}.usdc"
        cmd = [
            sys.executable,
            "-c",
            CHILD,
            "trace",
            str(work / f"{groom}.ply"),
            "--mesh",
            str(work / "head.obj"),
            "--region",
            "beard",
            "--out",
            str(out),
            "--overwrite",
        ]
        t = time.perf_counter()
        r = subprocess.run(cmd, capture_output=True, text=True)
        wall = time.perf_counter() - t
        if r.returncode != 0:
            raise SystemExit(r.stderr)
        peak = float(r.stderr.rsplit("PEAK_RSS_MB", 1)[1].split()[0])
        # strandcap.resources' estimate from the split count the run logged, beside the peak
        split = re.search(r"split\s+[\d.]+ s\s+(\d+) points", r.stderr)
        n_split = int(split.group(1)) if split else 0
        estimate = trace_peak_bytes(n_split) / 2**30
        rec = json.loads(Path(str(out) + ".json").read_text())
        s = read_strands(out)
        ev = evaluate(s, gt, region="beard")
        support, support_record = support_text(g, gt, "beard", q)
        compute = sum(rec["timings_s"].values())
        rows.append(
            {
                "benchmark": f"{label}: {len(g)} Gaussians -> {s.n_strands} strands (GT {gt.n_strands}); "
                + ", ".join(f"{k} {v:.1f} s" for k, v in rec["timings_s"].items()),
                "value": f"stages II+III {compute:.0f} s (command {wall:.0f} s incl. reading/writing), "
                f"peak {peak / 1024:.2f} GB (the memory check's estimate from {n_split} split points: "
                f"{estimate:.2f} GB); F1, SC {fmt_scores(ev)}; root acc {fmt_roots(ev)}; "
                f"{stacked_text(ev)}" + support,
                "goal": f"< {limit:.0f} s" + (", < 8 GB" if limit > 100 else ""),
                "ok": wall < limit and (peak < 8192 or limit < 100),
                "evaluation": ev.to_dict(),
                "support": support_record,
                "record": rec,
            }
        )
    return rows


def main():
    what = sys.argv[1:] or ["quality"]
    if what[0] == "arms":
        import argparse

        ap = argparse.ArgumentParser(prog="bench_tracing.py arms")
        ap.add_argument("groom", choices=sorted(STYLES))
        ap.add_argument("changes", nargs="*", help="one arm each: path=value[;path=value...]")
        ap.add_argument("--seeds", type=int, default=None, help="grooms (default: the paper's n)")
        ap.add_argument("--noise", choices=sorted(NOISES), default="default")
        ap.add_argument("--count", type=int, default=None, help="hairs per groom (default: the style's)")
        a = ap.parse_args(what[1:])
        noise = NOISES[a.noise]
        skin = load_head()
        rows = arm_rows(skin, MeshQuery(skin), a.groom, a.changes, a.seeds, noise, a.count)
        rows.append({"benchmark": "peak RSS (this process)", "value": f"{peak_rss_mb():.0f} MB"})
        suffix = noise_suffix(a.noise)
        report(f"bench_tracing_arms_{a.groom}{suffix}", rows)
        return
    parts = (
        "quality",
        "ablations",
        "scale",
        "ceiling",
        "calibrated",
        "retrace",
        "chains",
        "generators",
        "subjects",
        "face",
    )
    noise_name = "default"
    if "--noise" in what:  # the generator for subjects, quality, scale, ablations (arms: its own)
        i = what.index("--noise")
        noise_name = what[i + 1] if i + 1 < len(what) else ""
        if noise_name not in NOISES:
            raise SystemExit(f"bench_tracing.py: --noise takes one of {', '.join(NOISES)}")
        what = what[:i] + what[i + 2 :]
    noise = NOISES[noise_name]
    unknown = [w for w in what if w not in parts]
    if unknown:
        raise SystemExit(f"bench_tracing.py: unknown part {unknown[0]!r}; give any of {', '.join(parts)}")
    skin = load_head()
    q = MeshQuery(skin)
    rows = []
    if "quality" in what:
        rows += [quality_row(gm, skin, q, noise) for gm in ("eyebrow", "eyelash", "beard")]
    if "ablations" in what:
        rows += ablations(skin, q, noise_name)
    if "scale" in what:
        rows += scale(skin, noise)
    if "ceiling" in what:
        rows += [quality_row(gm, skin, q, NOISE_FREE) for gm in ("eyebrow", "eyelash", "beard")]
        rows.append(quality_row("long_beard", skin, q, NOISE_FREE, count=5000))
        # the scale row's density (33,500 hairs, ~4.2M Gaussians with noise): how much of its
        # shortfall the geometry alone accounts for
        rows.append(quality_row("long_beard", skin, q, NOISE_FREE, count=33500))
    if "calibrated" in what:
        rows += [quality_row(gm, skin, q, CALIBRATED) for gm in ("eyebrow", "eyelash", "beard")]
        rows.append(quality_row("long_beard", skin, q, CALIBRATED, count=5000))
    if "retrace" in what:
        rows += retrace_rows(skin, q)
    if "chains" in what:
        rows += chain_rows(skin, q)
    if "generators" in what:
        rows += generator_rows(skin, q)
    if "subjects" in what:
        rows += subject_rows(skin, q, noise)
    if "face" in what:
        rows += face_rows(skin, q)
    rows.append({"benchmark": "peak RSS (this process)", "value": f"{peak_rss_mb():.0f} MB"})
    report("bench_tracing_" + "_".join(what) + noise_suffix(noise_name), rows)


if __name__ == "__main__":
    main()
