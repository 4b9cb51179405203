"""Synthetic capture speed (issue 3): ``strandcap synth --region eyebrow --views 20 --res 512``
(goal < 10 min on 2 cores), plus groom growth and stage-I-like Gaussians at full scale.

    .venv/bin/python benchmarks/bench_synth.py [--views 20] [--res 512] [--spp 16]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from common import peak_rss_mb, report  # noqa: E402

from strandcap.io import load_capture  # noqa: E402
from strandcap.synth.capture import SynthConfig, synthesize, write_synth_capture  # noqa: E402
from strandcap.synth.gaussians import gaussians_from_strands  # noqa: E402
from strandcap.synth.grooms import make_groom  # noqa: E402
from strandcap.synth.head import load_head  # noqa: E402
from strandcap.synth.render import RenderConfig  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--views", type=int, default=20)
    ap.add_argument("--res", type=int, default=512)
    ap.add_argument("--spp", type=int, default=16)
    args = ap.parse_args()
    rows = []
    skin = load_head()
    for name in ("eyebrow", "eyelash", "stubble", "beard", "long_beard"):
        t = time.perf_counter()
        s = make_groom(name, skin, seed=0)
        rows.append(
            {
                "benchmark": f"grow {name} ({s.n_strands} strands, {s.n_points} points)",
                "value": f"{time.perf_counter() - t:.2f} s",
            }
        )
    s = make_groom("long_beard", skin, seed=0, count=60_000)
    t = time.perf_counter()
    g = gaussians_from_strands(s, skin, seed=0)
    rows.append(
        {
            "benchmark": f"stage-I-like Gaussians from a 60k long beard ({len(g)} Gaussians)",
            "value": f"{time.perf_counter() - t:.1f} s",
        }
    )

    cfg = SynthConfig(
        groom="eyebrow", views=args.views, resolution=args.res, render=RenderConfig(spp=args.spp)
    )
    t = time.perf_counter()
    sc = synthesize(cfg)
    with tempfile.TemporaryDirectory() as tmp:
        out = write_synth_capture(sc, Path(tmp) / "cap")
        total = time.perf_counter() - t
        load_capture(out)  # it is a valid capture
    rows.append(
        {
            "benchmark": f"synth eyebrow: {args.views} views {args.res}x{args.res}, {args.spp} spp "
            f"(render {sc.timings['render_s']:.0f} s, maps {sc.timings['maps_s']:.1f} s)",
            "value": f"{total:.0f} s",
            "goal": "< 600 s",
            "ok": total < 600,
            "seconds": total,
        }
    )
    rows.append({"benchmark": "peak RSS", "value": f"{peak_rss_mb():.0f} MB"})
    report("bench_synth", rows)


if __name__ == "__main__":
    main()
