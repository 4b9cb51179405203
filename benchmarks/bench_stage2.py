"""Stage II as it stands (issue 4, in progress): filtering -> split -> mean-shift -> trace ->
stitching, and for beards stage III grounding (steps III.1-III.2, with the normal-only ablation),
on stage-I-like Gaussians from the synthetic grooms. Prints per-step timings and the paper-style
scores against the ground truth.

    .venv/bin/python benchmarks/bench_stage2.py [groom ...]
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from common import peak_rss_mb, report  # noqa: E402

from strandcap.eval import evaluate  # noqa: E402
from strandcap.geometry import MeshQuery  # noqa: E402
from strandcap.stages.grounding import BeardGroundingConfig, ground_beard  # noqa: E402
from strandcap.stages.tracing import (  # noqa: E402
    TRACE_PRESETS,
    FilterConfig,
    MeanShiftConfig,
    filter_mask,
    mean_shift,
    split_needles,
    stitch,
    trace,
)
from strandcap.synth.gaussians import gaussians_from_strands  # noqa: E402
from strandcap.synth.grooms import STYLES, make_groom  # noqa: E402
from strandcap.synth.head import load_head  # noqa: E402

PAPER = {
    "eyebrow": (0.622, 0.541, 0.806, 0.854, 0.953, 0.985),
    "eyelash": (0.729, 0.641, 0.972, 0.966, 0.996, 0.996),
    "beard": (0.922, 0.630, 0.992, 0.867, 0.996, 0.991),
}


def run(groom: str, skin, q):
    hair = STYLES[groom].hair_type
    gt = make_groom(groom, skin, seed=0)
    g = gaussians_from_strands(gt, skin, seed=0)
    t, steps = time.perf_counter(), {}

    def mark(name):
        nonlocal t
        now = time.perf_counter()
        steps[name] = now - t
        t = now

    keep = filter_mask(g, FilterConfig(), q)
    mark("filter")
    op = split_needles(g.subset(keep), FilterConfig())
    mark("split")
    op = mean_shift(op, MeanShiftConfig())
    mark("mean-shift")
    s = trace(op, TRACE_PRESETS[hair])
    mark("trace")
    s = stitch(s)
    mark("stitch")
    grounded = ""
    if hair in ("beard", "mustache"):
        s = ground_beard(s, skin, (0.0, -1.0, 0.0), BeardGroundingConfig(region=hair), q)
        mark("ground")
        normal_only = ground_beard(
            s.reverse(), skin, (0.0, -1.0, 0.0), BeardGroundingConfig(region=hair, use_gravity=False), q
        )
        ev_n = evaluate(normal_only, gt, region=hair)
        grounded = (
            f"; {100 * s.grounded.mean():.0f}% rooted on the skin; root accuracy "
            + " / ".join(f"{x.root_accuracy:.3f}" for x in evaluate(s, gt, region=hair).scores)
            + " (normal-only ablation "
            + " / ".join(f"{x.root_accuracy:.3f}" for x in ev_n.scores)
            + ")"
        )
    ev = evaluate(s, gt, region=hair)
    scores = " / ".join(f"{x.f1:.3f}, {x.sc:.3f}" for x in ev.scores)
    paper = PAPER.get(hair if hair != "mustache" else "beard")
    paper_txt = " / ".join(f"{paper[i]:.3f}, {paper[i + 1]:.3f}" for i in (0, 2, 4)) if paper else ""
    timing = ", ".join(f"{k} {v:.2f} s" for k, v in steps.items())
    return {
        "benchmark": f"{groom}: {len(g)} Gaussians -> {len(op)} points -> {s.n_strands} strands "
        f"(GT {gt.n_strands}); {timing}",
        "value": f"F1, SC {scores}{grounded}",
        "goal": f"paper {paper_txt}",
        "evaluation": ev.to_dict(),
        "seconds": sum(steps.values()),
    }


def main():
    grooms = sys.argv[1:] or ["eyebrow", "eyelash", "beard"]
    skin = load_head()
    q = MeshQuery(skin)
    rows = [run(gm, skin, q) for gm in grooms]
    rows.append({"benchmark": "peak RSS", "value": f"{peak_rss_mb():.0f} MB"})
    report("bench_stage2", rows)


if __name__ == "__main__":
    main()
