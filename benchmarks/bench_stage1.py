"""Stage I (issue 5): depth-gated Gaussian optimisation on synthetic captures, with and without
the gate (same seed, same iterations), then stages II+III on its output.

    .venv/bin/python benchmarks/bench_stage1.py [eyebrow|brow_patch|beard|beard_patch ...] [--subsurface]
        [--subsurface-mm MM] [--loose-mattes PX] [--eps MM] [--res PX] [--iterations N]

Per run: held-out-view matte IoU and PSNR, time, Gaussian count, and the share of opacity mass
whose centre lies inside the head (signed distance < 0) or deeper than the gate's eps (3 mm).
Pictures of both runs go to docs/stage1/.

``--loose-mattes PX`` grows every matte by PX pixels with a soft edge (an elliptical dilation,
then a Gaussian blur) before stage I, as a real matting network's mattes are: the
premultiplied targets then hold skin around and between the hairs. That, with the subsurface
start, is the paper's setting for the DGR ablation: the ungated optimiser may explain the skin
with Gaussians at or under it, which the gate hides.

``--subsurface`` starts both arms from a plain 3DGS's initialisation (the visual hull without
the mesh, down to max_distance under the skin: ``InitConfig.subsurface``), the setting in which
the paper shows the ungated optimiser keeping sub-surface Gaussians; the default starts both
from strandcap's initialisation, outside the skin. ``--subsurface-mm MM`` lets that start reach
MM under the skin (``InitConfig.subsurface_mm``; a plain 3DGS is bounded only by the hull).

``--eps MM`` sets the gate's tolerance (paper: 3 mm, for registration error and root
proximity) in both arms; ``--res PX`` and ``--iterations N`` override a case's image size and
stage I steps.
"""

from __future__ import annotations

import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).parent))
from common import peak_rss_mb, report  # noqa: E402

from strandcap.eval import evaluate  # noqa: E402
from strandcap.geometry import MeshQuery  # noqa: E402
from strandcap.pipeline import stage_two_tracing, trace_and_ground  # noqa: E402
from strandcap.stages.gaussians import evaluate_views, prepare_views, preset, train_gaussians  # noqa: E402
from strandcap.stages.grounding import GroundingConfig  # noqa: E402
from strandcap.stages.orientation import orientation_map  # noqa: E402
from strandcap.stages.tracing import TracingConfig, footprint_mm_per_px  # noqa: E402
from strandcap.synth.capture import BROW_PATCH, CHIN_PATCH, SynthConfig, synthesize  # noqa: E402
from strandcap.synth.render import RenderConfig  # noqa: E402

DOCS = Path(__file__).parent.parent / "docs" / "stage1"
CASES = {
    "eyebrow": dict(
        synth=SynthConfig(groom="eyebrow", views=16, resolution=256, render=RenderConfig(spp=32)),
        region="eyebrow",
        iterations=2000,
    ),
    "beard": dict(
        synth=SynthConfig(groom="beard", views=16, resolution=256, count=3000, render=RenderConfig(spp=32)),
        region="beard",
        iterations=1500,
    ),
    # the eyebrow demo's capture: the middle of the left brow (~520 strands), 20 views at 512 px, 0.11 mm
    # per pixel, where "eyebrow" above sees both brows at 0.6 mm per pixel
    "brow_patch": dict(
        synth=SynthConfig(
            groom="eyebrow", views=20, resolution=512, patch=BROW_PATCH, render=RenderConfig(spp=32)
        ),
        region="eyebrow",
        iterations=1500,
    ),
    # a small patch of the full-density beard on the chin (~600 strands rooted within 15 mm),
    # framed on it at 512 px: 0.11 mm per pixel (the brow patch's; the paper's photographs:
    # about 0.06 mm), where "beard" above spreads 3,000 strands over the whole beard at 0.83 mm
    # per pixel (a hair covers 8% of a pixel, and matte > 0.5 only where several overlap).
    # 3,000 iterations: at 1,500 the training views score IoU 0.87 (held out 0.82), i.e. a
    # volume of overlapping hairs needs more steps and Gaussians than a brow
    "beard_patch": dict(
        synth=SynthConfig(
            groom="beard",
            views=20,
            resolution=512,
            patch=CHIN_PATCH,
            render=RenderConfig(spp=32),
        ),
        region="beard",
        iterations=3000,
    ),
}


def picture(g, cap, q, name, title):
    """Gaussian centres over the head seen from the side: green outside the skin, red inside."""
    import cv2

    from strandcap.core import Cameras
    from strandcap.core.cameras import look_at
    from strandcap.io.images import write_image
    from strandcap.render.preview import render_preview

    centre = g.means.mean(0)
    w = h = 512
    eye = centre + np.array([-260.0, 20.0, 120.0])
    K = np.array([[3.0 * w, 0, w / 2], [0, 3.0 * w, h / 2], [0, 0, 1.0]])
    cams = Cameras(look_at(eye, centre)[None], K[None], [w], [h])
    img = render_preview(cams, 0, cap.mesh, query=q)
    sd = q.closest(g.means).signed_distance
    op = 1 / (1 + np.exp(-g.opacity_logits))
    uv, z = cams.project(g.means, 0)
    depth = q.depth_map(cams, 0)
    img = np.ascontiguousarray(img.copy())
    for (u, v), s, o, zz in zip(uv, sd, op, z, strict=True):
        if not np.isfinite(u) or not (0 <= u < w and 0 <= v < h) or o < 0.02:
            continue
        col = (0.9, 0.1, 0.1) if s < 0 else (0.1, 0.6, 0.1)
        a = min(1.0, 2 * o) * (0.35 if zz > depth[int(v), int(u)] else 1.0)  # faint where the head hides it
        img[int(v), int(u)] = (1 - a) * img[int(v), int(u)] + a * np.array(col)
    img8 = (np.clip(img, 0, 1) * 255).astype(np.uint8)
    cv2.putText(img8, title, (10, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (0, 0, 0), 1, cv2.LINE_AA)
    DOCS.mkdir(parents=True, exist_ok=True)
    write_image(DOCS / name, img8.astype(np.float32) / 255)


def loosen_mattes(cap, px: int) -> None:
    """Grow every matte of ``cap`` by ``px`` pixels, soft-edged (in place)."""
    import cv2

    k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * px + 1, 2 * px + 1))
    for v in cap.views:
        for r, m in v.mattes.items():
            grown = cv2.dilate(m.astype(np.float32), k)
            v.mattes[r] = np.clip(np.maximum(cv2.GaussianBlur(grown, (0, 0), px / 2), m), 0, 1)


def run_case(
    name, spec, subsurface=False, loose=0, subsurface_mm=None, eps_mm=None, res=None, iterations=None
):
    torch.set_num_threads(2)
    t = time.perf_counter()
    synth = spec["synth"] if res is None else replace(spec["synth"], resolution=res)
    steps = iterations or spec["iterations"]
    sc = synthesize(synth)
    cap = sc.capture
    if loose:
        loosen_mattes(cap, loose)
    q = MeshQuery(cap.mesh)
    depth = [q.depth_map(cap.cameras, i) for i in range(len(cap.views))]
    ori = [orientation_map(v.image)[:2] for v in cap.views]
    prep = time.perf_counter() - t
    rows = []
    for gate in (True, False):
        cfg = preset(spec["region"], iterations=steps, gate=gate)
        if eps_mm is not None:
            cfg.gate_eps_mm = eps_mm  # both arms: the "deeper than eps" share is measured with it
        cfg.init.subsurface = subsurface
        cfg.init.subsurface_mm = subsurface_mm
        views = prepare_views(cap, cfg.region, ori, depth, torch.device("cpu"))
        g, hist = train_gaussians(cap, views, cfg, depth)
        held = [i for i in range(len(views)) if i % cfg.holdout_every == 0]
        ev = evaluate_views(hist["params"], views, cfg, held)
        sd = q.closest(g.means).signed_distance
        op = 1 / (1 + np.exp(-g.opacity_logits))
        inside = float(op[sd < 0].sum() / op.sum())
        deep = float(op[sd < -cfg.gate_eps_mm].sum() / op.sum())
        tag = ("gated" if gate else "ungated") + ("_subsurface" if subsurface else "")
        tag += f"_loose{loose}" if loose else ""
        tag += f"_deep{subsurface_mm:g}" if subsurface and subsurface_mm is not None else ""
        tag += _variant_tag(eps_mm, res, iterations)
        picture(
            g, cap, q, f"{name}_{tag}.png", f"{name}, {tag}: {100 * inside:.1f}% of opacity inside the skin"
        )
        t2 = time.perf_counter()
        # stages II+III as `strandcap reconstruct` runs them (footprint adaptation, step II.0's
        # directions from the maps, smoothing)
        tracing = stage_two_tracing(TracingConfig(region=spec["region"]), footprint_mm_per_px(g, cap.cameras))
        strands = trace_and_ground(g, cap, ori, tracing, GroundingConfig(region=spec["region"]), q, depth)
        sev = evaluate(strands, sc.strands, region=spec["region"])
        rows.append(
            {
                "benchmark": f"{name} {tag}: {len(cap.views)} views at {cap.views[0].width} px, "
                f"{cfg.iterations} iterations -> {len(g)} Gaussians",
                "value": f"held-out IoU {np.mean([r['iou'] for r in ev]):.3f}, "
                f"PSNR {np.mean([r['psnr'] for r in ev]):.1f} dB; "
                f"opacity inside the skin {100 * inside:.2f}% (deeper than eps {100 * deep:.2f}%); stage I "
                f"{hist['seconds']:.0f} s (+{prep:.0f} s synth/orientation/depth); stages II+III "
                f"{time.perf_counter() - t2:.0f} s -> {strands.n_strands} strands "
                f"(GT {sc.strands.n_strands}): F1, SC "
                + " / ".join(f"{x.f1:.3f}, {x.sc:.3f}" for x in sev.scores),
                "goal": "IoU >= 0.9; gated inside share >= 5x smaller; < 600 s" if gate else "",
                "inside": inside,
                "deep": deep,
                "seconds": hist["seconds"],
                "iou": float(np.mean([r["iou"] for r in ev])),
            }
        )
    ratio = rows[1]["inside"] / max(rows[0]["inside"], 1e-9)
    deep_ratio = rows[1]["deep"] / max(rows[0]["deep"], 1e-9)
    rows[0]["ok"] = rows[0]["iou"] >= 0.9 and ratio >= 5 and rows[0]["seconds"] < 600
    rows.append(
        {
            "benchmark": f"{name}: ungated / gated opacity inside the skin",
            "value": f"{ratio:.1f}x",
            "goal": ">= 5x",
            "ok": ratio >= 5,
        }
    )
    rows.append(
        {
            "benchmark": f"{name}: ungated / gated opacity deeper than eps under the skin",
            "value": (f"{deep_ratio:.1f}x" if rows[1]["deep"] > 0 else "none in either arm")
            + f" ({100 * rows[1]['deep']:.2f}% / {100 * rows[0]['deep']:.2f}%)",
            "goal": "reported",
        }
    )
    return rows


def _variant_tag(eps_mm, res, iterations) -> str:
    """File-name suffix of the options that change a case's capture or schedule."""
    tag = f"_eps{eps_mm:g}" if eps_mm is not None else ""
    tag += f"_{res}px" if res is not None else ""
    return tag + (f"_{iterations}it" if iterations is not None else "")


def _take(args: list[str], flag: str, kind):
    """Remove ``flag VALUE`` from ``args`` and return VALUE as ``kind`` (None if absent)."""
    if flag not in args:
        return None
    i = args.index(flag)
    value = kind(args[i + 1])
    del args[i : i + 2]
    return value


def main():
    args = sys.argv[1:]
    if "-h" in args or "--help" in args:
        print(__doc__)
        return
    subsurface = "--subsurface" in args
    loose = _take(args, "--loose-mattes", int) or 0
    subsurface_mm = _take(args, "--subsurface-mm", float)
    eps_mm = _take(args, "--eps", float)
    res = _take(args, "--res", int)
    iterations = _take(args, "--iterations", int)
    unknown = [a for a in args if a != "--subsurface" and a not in CASES]
    if unknown:
        cases = ", ".join(CASES)
        sys.exit(f"bench_stage1.py: unknown argument(s) {' '.join(unknown)}; cases: {cases} (--help)")
    names = [a for a in args if not a.startswith("--")] or list(CASES)
    rows = []
    for n in names:
        rows += run_case(n, CASES[n], subsurface, loose, subsurface_mm, eps_mm, res, iterations)
    rows.append({"benchmark": "peak RSS", "value": f"{peak_rss_mb():.0f} MB"})
    tag = ("_subsurface" if subsurface else "") + (f"_loose{loose}" if loose else "")
    tag += f"_deep{subsurface_mm:g}" if subsurface and subsurface_mm is not None else ""
    tag += _variant_tag(eps_mm, res, iterations)
    report("bench_stage1_" + "_".join(names) + tag, rows)


if __name__ == "__main__":
    main()
