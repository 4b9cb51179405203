"""Stage 0 orientation maps (issue 5): speed on a 1024x1024 image with 180 orientations, and
accuracy against the ground-truth orientation of synthetic captures.

    .venv/bin/python benchmarks/bench_orientation.py

Accuracy: median undirected angle error between the Gabor angle and the ground-truth strand
direction, on matte pixels (matte > 0.5, ground truth present) whose confidence is above the
median confidence of those pixels.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from common import best_of, report  # noqa: E402

from strandcap.stages.orientation import OrientationConfig, orientation_map, orientation_preview  # noqa: E402

DOCS = Path(__file__).parent.parent / "docs" / "orientation"


def undirected_deg(a, b):
    d = np.abs(a - b) % np.pi
    return np.degrees(np.minimum(d, np.pi - d))


def accuracy(groom: str, res: int, views=(0, 5, 10, 15)):
    from strandcap.io.images import write_image
    from strandcap.synth.capture import SynthConfig, synthesize
    from strandcap.synth.render import RenderConfig

    # 64 samples per pixel: Monte Carlo noise is not something real photographs have
    sc = synthesize(SynthConfig(groom=groom, resolution=res, only_views=views, render=RenderConfig(spp=64)))
    errs, errs_all = [], []
    for i, (v, gt) in enumerate(zip(sc.capture.views, sc.orientation, strict=True)):
        angle, conf, _ = orientation_map(v.image, OrientationConfig())
        matte = np.max(np.stack(list(v.mattes.values())), axis=0)
        on = (matte > 0.5) & np.isfinite(gt)
        if not on.any():
            continue
        c = conf[on]
        e = undirected_deg(angle[on], gt[on])
        errs.append(e[c > np.median(c)])
        errs_all.append(e)
        if i < 2:
            DOCS.mkdir(parents=True, exist_ok=True)
            strip = np.concatenate(
                [
                    v.image,
                    orientation_preview(angle, conf, matte),
                    orientation_preview(np.nan_to_num(gt), on * 1.0),
                ],
                axis=1,
            )
            write_image(DOCS / f"{groom}_{v.name}.png", strip)
    e, e_all = np.concatenate(errs), np.concatenate(errs_all)
    return float(np.median(e)), float(np.median(e_all)), len(e_all)


def main():
    rows = []
    img = np.random.default_rng(0).random((1024, 1024)).astype(np.float32)
    orientation_map(img[:256, :256])  # warm up
    t, _ = best_of(lambda: orientation_map(img), repeat=2)
    rows.append(
        {"benchmark": "1024x1024, 180 orientations", "value": f"{t:.2f} s", "goal": "< 10 s", "ok": t < 10}
    )
    for groom in ("eyebrow", "beard"):
        t0 = time.perf_counter()
        med, med_all, n = accuracy(groom, 512)
        rows.append(
            {
                "benchmark": f"{groom}, 4 synthetic views at 512x512 ({n} matte pixels)",
                "value": f"median error {med:.1f} deg above median confidence ({med_all:.1f} deg on all "
                f"matte pixels); {time.perf_counter() - t0:.0f} s incl. rendering",
                "goal": "<= 10 deg",
                "ok": med <= 10,
            }
        )
    report("bench_orientation", rows)


if __name__ == "__main__":
    main()
