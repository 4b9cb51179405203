"""Synthetic capture speed (issue 3): ``strandcap synth --region eyebrow --views 20 --res 512``
(goal < 10 min on 2 cores), plus groom growth and stage-I-like Gaussians at full scale.

    .venv/bin/python benchmarks/bench_synth.py [--views 20] [--res 512] [--spp 16]
    .venv/bin/python benchmarks/bench_synth.py --physics   # the grooms' geometry, per generator

``--physics`` grows each groom three ways, side by side: the default generator, with hairs that
slide along the skin (``slide=True``), and with hair-hair contact too (``contact=1``). Per groom
it prints the bend per growth step (median / p90 / p99, deg) where the hair lies on the skin
(within 0.2 mm) and elsewhere, straight jumps longer than 1 mm, the share of the length stacked
on another hair (``strandcap.eval.stacking``: within 0.03 mm, tangents within 20 deg, which
touching hairs 0.03-0.1 mm wide cannot be) and the growth time.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from common import peak_rss_mb, report  # noqa: E402

from strandcap.core.polyline import bend_angles, segment_lengths  # noqa: E402
from strandcap.eval.stacking import stacked_share  # noqa: E402
from strandcap.geometry import MeshQuery  # noqa: E402
from strandcap.io import load_capture  # noqa: E402
from strandcap.synth.capture import SynthConfig, synthesize, write_synth_capture  # noqa: E402
from strandcap.synth.gaussians import gaussians_from_strands  # noqa: E402
from strandcap.synth.grooms import make_groom  # noqa: E402
from strandcap.synth.head import load_head  # noqa: E402
from strandcap.synth.render import RenderConfig  # noqa: E402

PHYSICS_GROOMS = (
    ("eyebrow", None),
    ("eyelash", None),
    ("mustache", None),
    ("beard", None),
    ("long_beard", 5000),
)
PHYSICS_VARIANTS = (
    ("default", {}),
    ("slide=True", {"slide": True}),
    ("slide=True, contact=1", {"slide": True, "contact": 1.0}),
)


def bends(strands, query) -> tuple[np.ndarray, np.ndarray]:
    """Bend at each interior point (deg) and whether the point lies within 0.2 mm of the skin."""
    ang = bend_angles(strands.points, strands.offsets)
    ok = np.isfinite(ang)
    on_skin = query.closest(strands.points[ok]).signed_distance < 0.2
    return ang[ok], on_skin


def physics_rows(skin) -> list[dict]:
    query = MeshQuery(skin)
    rows = []
    for name, count in PHYSICS_GROOMS:
        for label, kw in PHYSICS_VARIANTS:
            t = time.perf_counter()
            s = make_groom(name, skin, seed=0, count=count, **kw)
            sec = time.perf_counter() - t
            ang, on_skin = bends(s, query)
            seg = segment_lengths(s.points, s.offsets)

            def q3(a):
                return " / ".join(f"{x:.1f}" for x in np.quantile(a, [0.5, 0.9, 0.99])) if len(a) else "-"

            rows.append(
                {
                    "benchmark": f"{name} ({s.n_strands} hairs), {label}",
                    "value": f"bend on the skin {q3(ang[on_skin])} deg ({100 * on_skin.mean():.0f}% of the "
                    f"points), elsewhere {q3(ang[~on_skin])}; jumps > 1 mm {int((seg > 1.0).sum())}; "
                    f"stacked {100 * stacked_share(s):.1f}%; {s.arc_lengths().sum() / 1e3:.1f} m; "
                    f"{sec:.1f} s",
                }
            )
    return rows


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--views", type=int, default=20)
    ap.add_argument("--res", type=int, default=512)
    ap.add_argument("--spp", type=int, default=16)
    ap.add_argument("--physics", action="store_true", help="only the grooms' geometry, per generator")
    args = ap.parse_args()
    skin = load_head()
    if args.physics:
        report("bench_synth_physics", physics_rows(skin))
        return
    rows = []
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
