"""Metric speed (issue 3): a 60k-strand long beard against a perturbed copy (goal < 60 s).

The copy has every point moved by ~0.2 mm noise, 10% of strands cut in two, 5% dropped and 5%
reversed, so every code path (matching, SC pairs, root direction) does real work.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from common import peak_rss_mb, report  # noqa: E402

from strandcap.core import Strands  # noqa: E402
from strandcap.eval import evaluate, format_table  # noqa: E402
from strandcap.synth.grooms import make_groom  # noqa: E402
from strandcap.synth.head import load_head  # noqa: E402


def perturbed(gt: Strands, rng) -> Strands:
    n = gt.n_strands
    keep = rng.random(n) > 0.05
    s = gt[keep]
    s = s.replace(points=s.points + rng.normal(0, 0.12, s.points.shape))
    s = s.reverse(rng.random(s.n_strands) < 0.05)
    cut = np.flatnonzero((rng.random(s.n_strands) < 0.10) & (s.counts >= 6))
    pieces = []
    for i in cut.tolist():
        p = s.strand(i)
        m = len(p) // 2
        pieces += [p[: m + 1], p[m:]]
    whole = s[np.setdiff1d(np.arange(s.n_strands), cut)]
    return Strands.concatenate([whole.replace(widths=None, colors=None), Strands.from_list(pieces)])


def main(count: int = 60_000):
    rng = np.random.default_rng(0)
    skin = load_head()
    t = time.perf_counter()
    gt = make_groom("long_beard", skin, seed=0, count=count)
    t_groom = time.perf_counter() - t
    pred = perturbed(gt, rng)
    t = time.perf_counter()
    ev = evaluate(pred, gt, region="beard")
    t_eval = time.perf_counter() - t
    print(format_table(ev, f"long beard {gt.n_strands} GT strands vs {pred.n_strands} perturbed"))
    rows = [
        {
            "benchmark": f"grow long beard ({gt.n_strands} strands, {gt.n_points} points)",
            "value": f"{t_groom:.1f} s",
            "seconds": t_groom,
        },
        {
            "benchmark": f"evaluate vs perturbed copy (3 beard thresholds, spacing {ev.spacing_mm} mm)",
            "value": f"{t_eval:.1f} s",
            "goal": "< 60 s",
            "ok": t_eval < 60,
            "seconds": t_eval,
        },
        {"benchmark": "peak RSS", "value": f"{peak_rss_mb():.0f} MB"},
    ]
    report("bench_eval", rows, {"evaluation": ev.to_dict()})


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 60_000)
