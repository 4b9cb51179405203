"""Stage II at a coarse pixel footprint, side by side on one stage I result: the paper's
parameters, the footprint-adapted ones (`strandcap.stages.tracing.adapt_to_footprint`) on the
Gaussians' own axes, and adapted with the directions triangulated from the run's orientation
maps (step II.0, `strandcap.stages.tracing.reorient`; what `reconstruct` does).

    .venv/bin/python benchmarks/bench_footprint.py RUN CAPTURE [--region eyebrow] [--ablations] \
        [--arm FIELD=VALUE ...] [--also RUN CAPTURE ...]

RUN is a finished `strandcap reconstruct`/`demo` run folder (its gaussians.ply is traced again
both ways), CAPTURE its synthetic capture (gt_strands.npz gives the metrics).

Every arm ends with step II.4's smoothing, as ``reconstruct`` does (before 2026-12-18 it did
not). Each arm also gives ``strandcap.eval.doubling``: the share of the GT length traced for
its own hair, and the share traced twice, within the larger of 0.06 mm and the pixel
footprint. The last row is stage I's support bound (``strandcap.eval.support``, within the
larger of 0.08 mm and the pixel footprint, as ``reconstruct`` records it).

``--also RUN CAPTURE`` (repeatable) runs every arm on more stage I results too, each run's rows
in turn, and ends with each arm's mean F1 / SC over the runs: one real capture's spread (a
hair of 500 is 0.002 of SC) is as large as most arms' effects, so compare arms over several
(e.g. ``strandcap demo --seed 0/1/2``).

``--generator dense`` (or ``default``, ``calibrated``, ``noise-free``: ``bench_tracing.NOISES``)
also runs every arm on the stage-I-like generator's Gaussians for the same ground truth, and
each input's first row says what stage II gets (needles, opacity, distance from the hairs).
Preset changes are searched on the generator (``bench_search.py``); this says whether the
generator predicts what one does on real output.

``--ablations`` adds the paper's stage II/III ablations to the production arm (adapted, with
the maps' directions), on this real stage I output rather than on generated Gaussians: no
opacity weighting (mean-shift and tracing), no crossing-aware suppression, and the region's
grounding ablation (3D proximity for eyebrows, normal-only for beards). ``--arm
stitch.link_lateral_mm=0`` adds the production arm with one TracingConfig field changed, side
by side on the same Gaussians.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from bench_tracing import NOISES  # noqa: E402
from common import report  # noqa: E402

from strandcap.config_overrides import apply_overrides  # noqa: E402
from strandcap.eval import doubling, doubling_radius, evaluate  # noqa: E402
from strandcap.geometry import MeshQuery  # noqa: E402
from strandcap.io import CaptureOptions, load_capture, read_gaussians, read_strands  # noqa: E402
from strandcap.pipeline import stage_one_support  # noqa: E402
from strandcap.stages.grounding import GroundingConfig, ground  # noqa: E402
from strandcap.stages.orientation import load_orientations  # noqa: E402
from strandcap.stages.tracing import (  # noqa: E402
    FilterConfig,
    OrientationEvidence,
    TracingConfig,
    adapt_to_footprint,
    filter_mask,
    footprint_mm_per_px,
    smooth_after_grounding,
    trace_gaussians,
)
from strandcap.synth.gaussians import gaussians_from_strands  # noqa: E402


def needle_summary(g, gt, q) -> str:
    """What stage II gets: the needles left after filtering, their median opacity, and how
    far their centres lie from the nearest GT hair (those within 0.1 mm)."""
    from scipy.spatial import cKDTree

    kept = g.subset(filter_mask(g, FilterConfig(), q))
    d = cKDTree(gt.resample(spacing=0.01).points).query(kept.means.astype(np.float64))[0]
    near = d < 0.1
    hair_m = gt.arc_lengths().sum() / 1e3
    return (
        f"{len(kept.means):,} needles after filtering ({len(kept.means) / hair_m / 1e3:.1f} per mm of GT "
        f"hair), opacity median {np.median(kept.opacities):.2f}; {100 * near.mean():.0f}% within 0.1 mm "
        f"of a hair, those {1e3 * np.median(d[near]):.0f} um from it (median), "
        f"{1e3 * np.percentile(d[near], 90):.0f} um (p90)"
    )


def chain_picture(s, gt, cap, q, region: str, path: Path) -> None:
    """Three panels from the capture's first view: the ground truth; ``s`` with its chained
    strands (``strandcap.eval.chaining``) red and the rest green; ``s`` cut at its hand-overs."""
    import cv2
    import numpy as np

    from strandcap.eval.chaining import ChainLabels, cut_at_hand_overs, strand_hand_overs
    from strandcap.eval.metrics import THRESHOLDS
    from strandcap.io.images import write_image
    from strandcap.render.preview import render_preview

    labels = ChainLabels.at(*THRESHOLDS[region][0])
    pieces = cut_at_hand_overs(s, gt, labels)
    count = strand_hand_overs(s, gt, labels)
    red, green, grey = [0.85, 0.1, 0.1], [0.1, 0.55, 0.15], [0.25, 0.25, 0.25]
    # crop every panel to the ground truth's box in that view, with a margin
    uv = np.asarray(cap.cameras.project(np.asarray(gt.points, np.float64), 0)[0])
    w, h = int(cap.cameras.widths[0]), int(cap.cameras.heights[0])
    (u0, v0), (u1, v1) = uv.min(0), uv.max(0)
    pad = 0.08 * max(u1 - u0, v1 - v0)
    box = (
        slice(int(max(v0 - pad, 0)), int(min(v1 + pad, h))),
        slice(int(max(u0 - pad, 0)), int(min(u1 + pad, w))),
    )
    panels = []
    for title, strands, colors in (
        (f"ground truth: {gt.n_strands} hairs", gt, np.tile(grey, (gt.n_strands, 1))),
        (
            f"strands: {s.n_strands}, red = chained ({int((count > 0).sum())})",
            s,
            np.where((count > 0)[:, None], red, green),
        ),
        (f"cut at the hand-overs: {pieces.n_strands}", pieces, np.tile(green, (pieces.n_strands, 1))),
    ):
        img = render_preview(cap.cameras, 0, cap.mesh, strands, strand_colors=np.asarray(colors), query=q)
        img = np.ascontiguousarray((img[box] * 255).astype(np.uint8))
        cv2.putText(img, title, (10, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 0, 0), 1, cv2.LINE_AA)
        panels.append(img)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_image(path, np.hstack(panels).astype(np.float32) / 255.0)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("run", type=Path)
    ap.add_argument("capture", type=Path)
    ap.add_argument("--region", default="eyebrow")
    ap.add_argument("--ablations", action="store_true")
    ap.add_argument(
        "--arm",
        action="append",
        default=[],
        metavar="FIELD=VALUE",
        help="also run the production arm with this TracingConfig field changed, e.g. "
        "stitch.link_lateral_mm=0 (repeatable; each is its own arm; ';' joins several in one)",
    )
    ap.add_argument(
        "--also",
        nargs=2,
        action="append",
        default=[],
        metavar=("RUN", "CAPTURE"),
        help="also run every arm on this stage I result (repeatable); ends with each arm's mean "
        "over the runs",
    )
    ap.add_argument(
        "--generator",
        action="append",
        default=[],
        choices=sorted(NOISES),
        help="also run every arm on the stage-I-like generator's Gaussians for the same GT "
        "(repeatable): does the generator predict what an arm does on real stage I output?",
    )
    ap.add_argument(
        "--chain-picture",
        type=Path,
        default=None,
        metavar="PNG",
        help="also draw the ground truth, the production arm's strands with the chained ones in "
        "red, and those strands cut at their hand-overs (strandcap.eval.chaining), from the first view",
    )
    a = ap.parse_args()
    runs = [(a.run, a.capture), *((Path(r), Path(c)) for r, c in a.also)]
    rows, scores, meta = [], {}, []
    for run, capture in runs:
        label = f"{run}: " if len(runs) > 1 else ""
        run_rows, run_scores, n, f = run_arms(
            run, capture, a, chain_picture_path=a.chain_picture if run == a.run else None
        )
        rows += [{**r, "benchmark": label + r["benchmark"]} for r in run_rows]
        for name, sc in run_scores.items():
            scores.setdefault(name, []).append(sc)
        meta.append({"run": str(run), "gaussians": n, "footprint_mm_per_px": f})
        print(f"{run}: {n} Gaussians; pixel footprint {f:.3f} mm")
    if len(runs) > 1:
        for name, per_run in scores.items():
            m = np.mean(per_run, 0)
            rows.append(
                {
                    "benchmark": f"mean over {len(runs)} runs, {name}: F1/SC at the 3 thresholds",
                    "value": " ".join(f"{m[i]:.4f}/{m[i + 1]:.4f}" for i in (0, 2, 4))
                    + f"; GT length traced for its own hair {100 * m[6]:.1f}% (twice {100 * m[7]:.1f}%)",
                }
            )
    report(f"footprint_{a.region}", rows, {"runs": meta})


def run_arms(run: Path, capture: Path, a, chain_picture_path: Path | None):
    """Every arm on one stage I result: its rows, each arm's F1 / SC [6], the Gaussian count
    and the pixel footprint."""
    g = read_gaussians(run / "gaussians.ply")
    gt = read_strands(capture / "gt_strands.npz")
    cap = load_capture(capture, CaptureOptions(regions=(a.region,)))
    q = MeshQuery(cap.mesh)
    f = footprint_mm_per_px(g, cap.cameras)
    maps = [load_orientations(run / "orientation" / f"{v.name}.npz") for v in cap.views]
    evidence = OrientationEvidence.from_maps(
        cap,
        [(m.angle, m.confidence) for m in maps],
        a.region,
        [q.depth_map(cap.cameras, i) for i in range(len(cap.views))],
    )
    paper = TracingConfig(region=a.region)
    full = adapt_to_footprint(paper, f)
    g_full = GroundingConfig(region=a.region)
    arms = [
        ("paper parameters", paper, None, g_full),
        ("footprint-adapted, own axes", adapt_to_footprint(paper, f, reoriented=False), None, g_full),
        ("footprint-adapted, directions from the maps", full, evidence, g_full),
    ]
    for change in a.arm:
        changed = apply_overrides(full, [c for c in change.split(";") if c.strip()])
        arms.append((f"production with {change}", changed, evidence, g_full))
    if a.ablations:
        rp = dataclasses.replace
        tr = full.trace_config()
        arms += [
            (
                "ablation: no opacity weighting",
                rp(
                    full,
                    mean_shift=rp(full.mean_shift_config(), opacity_weighting=False),
                    trace=rp(tr, opacity_weighting=False),
                ),
                evidence,
                g_full,
            ),
            (
                "ablation: no crossing-aware suppression",
                rp(full, trace=rp(tr, crossing_aware=False)),
                evidence,
                g_full,
            ),
        ]
        if a.region == "eyebrow":
            g_abl = rp(g_full, eyebrow=rp(g_full.eyebrow, method="proximity"))
            arms.append(("ablation: 3D-proximity grounding", full, evidence, g_abl))
        elif a.region in ("beard", "mustache", "stubble"):
            g_abl = rp(g_full, beard=rp(g_full.beard, use_gravity=False))
            arms.append(("ablation: normal-only grounding", full, evidence, g_abl))
    picture = chain_picture_path and (lambda s: chain_picture(s, gt, cap, q, a.region, chain_picture_path))
    rows, scores = score_arms(g, gt, cap, q, f, arms, a.region, picture)
    for noise_name in a.generator:
        gen = gaussians_from_strands(gt, cap.mesh, NOISES[noise_name], seed=0)
        label = f"generator ({noise_name}) on this GT: "
        rows.append({"benchmark": label + "input", "value": needle_summary(gen, gt, q)})
        gen_rows, _ = score_arms(gen, gt, cap, q, f, arms, a.region)
        rows += [{**r, "benchmark": label + r["benchmark"]} for r in gen_rows]
    rows.insert(0, {"benchmark": "stage I's Gaussians", "value": needle_summary(g, gt, q)})
    bound = stage_one_support(g, gt, a.region, q, footprint_mm=f)
    rows.append({"benchmark": "stage I's support bound", "value": bound.summary(), "record": bound.to_dict()})
    return rows, scores, len(g), f


def score_arms(g, gt, cap, q, f: float, arms, region: str, picture=None):
    """Stages II+III of every arm ``(name, TracingConfig, evidence, GroundingConfig)`` on the
    Gaussians ``g``, scored against ``gt``: the rows and each arm's F1 / SC [6] + doubling [2].
    ``picture(strands)`` is called with the production arm's strands."""
    rows, scores = [], {}
    for name, cfg, ev_in, gcfg in arms:
        t = time.perf_counter()
        traced = trace_gaussians(g, cap.mesh, cfg, q, evidence=ev_in)
        s = ground(traced, cap.mesh, cap.gravity, gcfg, q)
        s = smooth_after_grounding(s, cfg)  # step II.4, as reconstruct runs it
        sec = time.perf_counter() - t
        ev = evaluate(s, gt, region=region)
        if picture is not None and name == "footprint-adapted, directions from the maps":
            picture(s)
        dbl = doubling(s, gt, radius_mm=doubling_radius(f))
        scores[name] = [y for x in ev.scores for y in (x.f1, x.sc)] + [dbl.covered, dbl.doubled]
        cells = " ".join(f"{x.f1:.3f}/{x.sc:.3f}" for x in ev.scores)
        cells += "; P/R at the loosest " + f"{ev.scores[-1].precision:.3f}/{ev.scores[-1].recall:.3f}"
        cells += "; root accuracy " + "/".join(f"{x.root_accuracy:.3f}" for x in ev.scores)
        rows.append(
            {
                "benchmark": f"{name}: F1/SC at the 3 thresholds",
                "value": f"{cells}; {s.n_strands} strands ({gt.n_strands} GT), total length "
                f"{s.arc_lengths().sum() / 1e3:.1f} m ({gt.arc_lengths().sum() / 1e3:.1f} m GT), "
                f"stacked {100 * ev.stacked_share:.1f}% (GT {100 * ev.gt_stacked_share:.1f}%), "
                f"chained {100 * ev.chained_share:.1f}% of the strands, "
                f"W1 {ev.length_wasserstein_mm:.2f} mm, GT length traced for its own hair "
                f"{100 * dbl.covered:.1f}% (twice {100 * dbl.doubled:.1f}%), {sec:.1f} s",
            }
        )
    return rows, scores


if __name__ == "__main__":
    main()
