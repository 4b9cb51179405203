"""A joint random search over one region's stage II preset, on grooms held out from the quality rows.

    .venv/bin/python benchmarks/bench_search.py eyebrow --trials 100 --seeds 5:10 --change-share 0.12
    .venv/bin/python benchmarks/bench_search.py eyebrow --seeds 10:22 --check 'CHANGES'
    .venv/bin/python benchmarks/bench_search.py long_beard --count 5000 --seeds 1:3 --trials 40
    .venv/bin/python benchmarks/bench_search.py eyebrow --noise dense --trials 40

``--noise dense`` searches on Gaussians as dense and faint as strandcap's stage I leaves
(``bench_tracing.DENSE``): on the default generator's the brow, lash and beard winners of the
fortieth session did not hold on real stage I output, and ``DENSE`` predicted each of those
verdicts (benchmarks/HISTORY.md, forty-first session).

Every earlier preset change was measured one lever at a time (``bench_tracing.py arms``). This
samples many levers at once: each trial changes each parameter of :data:`SPACE` with probability
``--change-share`` to another of its listed values, starting from the preset for the first half of
the trials and from the best trial so far for the rest (a (1+1) evolution). The grooms are seeds
``--seeds`` (default 5-9), not the quality rows' 0-4, so that a winner can be checked on grooms it
was not picked on: selecting the best of many noisy trials overstates it (the winner's curse), and
only ``--check`` on other seeds, ``bench_tracing.py arms`` on the subjects, the calibrated
generator and real stage I output (``bench_footprint.py``) says whether it holds.

The score is the mean SC at the region's loosest threshold, counted only where the strands do not
buy it with duplicates: a trial whose stacked share exceeds both the GT's and the presets' (by
more than :data:`STACKED_SLACK`), whose length exceeds both :data:`MAX_LENGTH_RATIO` times the
GT's and the presets', or whose F1 at the tightest threshold falls more than :data:`F1_SLACK`
below the preset's is marked and not ranked.
Workers run one thread each.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

# one thread a worker: the workers share the cores instead of each trace's numba pool
for var in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(var, "1")

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).parent))
from common import report  # noqa: E402

#: parameter (``--set`` path under ``tracing.``) -> the values a trial may take (the preset's among them)
SPACE = {
    "eyebrow": {
        "mean_shift.sigma_p_mm": [0.015, 0.02, 0.03, 0.04],
        "mean_shift.sigma_d_deg": [5.0, 8.0, 12.0, 20.0],
        "mean_shift.iterations": [2, 3, 4, 5],
        "trace.step_mm": [0.2, 0.25, 0.3],
        "trace.radius_mm": [0.15, 0.2, 0.25, 0.3],
        "trace.angle_deg": [15.0, 20.0, 25.0],
        "trace.cylinder_mm": [0.04, 0.05, 0.06, 0.08],
        "trace.lateral_sigma_mm": [0.0, 0.03, 0.05, 0.08],
        "trace.angular_sigma_deg": [0.0, 4.0, 6.0, 9.0],
        "trace.max_shift_mm": [0.05, 0.08, 0.1, 0.15],
        "trace.direction_inertia": [0.3, 0.5, 0.6, 0.7],
        "trace.min_strand_mm": [0.3, 0.6, 1.0],
        "stitch.link_mm": [2.0, 3.0, 4.0],
        "stitch.angle_deg": [20.0, 30.0, 40.0],
        "stitch.link_lateral_mm": [0.05, 0.1, 0.2],
        "stitch.tangent_mm": [0.4, 0.6, 0.9],
        "stitch.junction_gain_deg": [6.0, 8.0, 10.0],
        "stitch.junction_window_mm": [0.6, 1.0, 1.5],
        "stitch.junction_ahead_mm": [0.0, 2.5],
        "stitch.swap_mm": [0.06, 0.09, 0.12],
        "stitch.corner_deg": [0.0, 45.0],
        "smooth.sigma_mm": [0.3, 0.45, 0.6],
    },
    "eyelash": {
        "mean_shift.sigma_p_mm": [0.02, 0.03, 0.04],
        "mean_shift.sigma_d_deg": [8.0, 15.0, 30.0],
        "trace.radius_mm": [0.1, 0.12, 0.15, 0.2],
        "trace.angle_deg": [20.0, 25.0, 30.0, 35.0],
        "trace.cylinder_mm": [0.04, 0.06, 0.08],
        "trace.lateral_sigma_mm": [0.0, 0.03, 0.05, 0.08],
        "trace.angular_sigma_deg": [0.0, 4.0, 6.0, 9.0],
        "trace.direction_inertia": [0.0, 0.2, 0.4],
        "trace.min_strand_mm": [0.15, 0.25, 0.4],
        "stitch.link_mm": [1.0, 2.0, 3.0],
        "stitch.angle_deg": [25.0, 35.0, 45.0],
        "stitch.corner_deg": [0.0, 45.0, 60.0],
        "stitch.link_lateral_mm": [0.05, 0.1, 0.2],
        "stitch.tangent_mm": [0.4, 0.6, 0.9],
        "stitch.junction_mm": [0.1, 0.2, 0.3],
        "stitch.junction_window_mm": [0.6, 1.0],
        "stitch.junction_margin_mm": [0.3, 0.5, 1.0],
        "stitch.hook_mm": [0.0, 0.2, 0.3],
        "smooth.sigma_mm": [0.15, 0.25, 0.35],
    },
    "long_beard": {
        "mean_shift.sigma_p_mm": [0.03, 0.05, 0.08],
        "mean_shift.sigma_d_deg": [5.0, 8.0, 12.0],
        "trace.radius_mm": [0.15, 0.2, 0.25],
        "trace.angle_deg": [20.0, 25.0, 30.0],
        "trace.cylinder_mm": [0.045, 0.06, 0.08],
        "trace.parallel_deg": [10.0, 15.0, 20.0],
        "trace.lateral_sigma_mm": [0.03, 0.05, 0.08],
        "trace.angular_sigma_deg": [4.0, 6.0, 9.0],
        "trace.max_shift_mm": [0.0, 0.1],
        "trace.direction_inertia": [0.0, 0.3, 0.5],
        "trace.min_strand_mm": [0.3, 0.6],
        "stitch.link_mm": [2.0, 3.0, 4.0],
        "stitch.angle_deg": [25.0, 30.0, 40.0],
        "stitch.corner_deg": [0.0, 45.0],
        "stitch.link_lateral_mm": [0.05, 0.1, 0.2],
        "stitch.junction_gain_deg": [6.0, 8.0, 10.0],
        "stitch.junction_ahead_mm": [0.0, 2.5],
        "stitch.swap_mm": [0.06, 0.09],
        "smooth.sigma_mm": [0.3, 0.6, 0.9],
    },
}
#: a trial whose strands are longer than this times the GT's, and longer than the presets', is not ranked
MAX_LENGTH_RATIO = 1.10
#: ... nor one whose stacked share exceeds both the GT's and the presets' by more than this (a
#: share; the presets' may exceed the GT's, as on ``--noise dense``, and move by 0.001 by chance)
STACKED_SLACK = 0.002
#: ... nor one whose mean F1 at the tightest threshold is this far below the preset's
F1_SLACK = 0.002

_cases = None


def _setup(groom: str, seeds: list[int], count: int | None = None, noise: str = "default") -> None:
    """Worker initialiser: the grooms (``count`` hairs, default the style's) and their
    stage-I-like Gaussians (``bench_tracing.NOISES[noise]``), made once per worker."""
    global _cases
    from bench_tracing import NOISES, gaussians_from_strands, load_head, make_groom

    from strandcap.geometry import MeshQuery

    skin = load_head()
    grooms = [(make_groom(groom, skin, seed=s, count=count), s) for s in seeds]
    pairs = [(gt, gaussians_from_strands(gt, skin, NOISES[noise], seed=s)) for gt, s in grooms]
    _cases = (skin, MeshQuery(skin), pairs)


def _run(job: tuple[int, str, str]) -> dict:
    """One trial on every groom: per-groom SC and F1 at the three thresholds and the extras."""
    trial, hair, change = job
    from bench_tracing import _trace_config, scored_cases, shape_ratios

    skin, q, cases = _cases
    tracing, grounding = _trace_config(hair, [c for c in change.split(";") if c.strip()])
    sc, f1, extra = [], [], []
    t = time.perf_counter()
    for gt, s, ev in scored_cases(cases, skin, q, hair, tracing, grounding):
        sc.append([x.sc for x in ev.scores])
        f1.append([x.f1 for x in ev.scores])
        extra.append(shape_ratios(s, gt, ev))
    return {
        "trial": trial,
        "change": change,
        "sc": np.array(sc),
        "f1": np.array(f1),
        "extra": np.array(extra).mean(0),
        "seconds": time.perf_counter() - t,
    }


def _preset_values(hair: str, space: dict) -> dict:
    from strandcap.stages.tracing import TracingConfig

    cfg = TracingConfig(region=hair).with_presets()
    out = {}
    for key in space:
        group, name = key.split(".")
        out[key] = getattr(getattr(cfg, group), name)
    return out


def _change_text(values: dict, preset: dict) -> str:
    return ";".join(f"tracing.{k}={v}" for k, v in values.items() if v != preset[k])


def _mutate(rng, start: dict, space: dict, share: float) -> dict:
    out = dict(start)
    keys = list(space)
    picked = [k for k in keys if rng.random() < share] or [keys[rng.integers(len(keys))]]
    for k in picked:
        others = [v for v in space[k] if v != start[k]]
        out[k] = others[rng.integers(len(others))]
    return out


def _admissible(r: dict, base: dict) -> str:
    """Why a trial is not ranked ('' when it is)."""
    _, length, stacked, gt_stacked = r["extra"]
    if stacked > max(gt_stacked, base["extra"][2]) + STACKED_SLACK:
        return f"stacked {100 * stacked:.1f}% > GT {100 * gt_stacked:.1f}% and the presets'"
    if length > max(MAX_LENGTH_RATIO, base["extra"][1]):
        return f"length {length:.3f}x > {MAX_LENGTH_RATIO}x and the presets'"
    if r["f1"][:, 0].mean() < base["f1"][:, 0].mean() - F1_SLACK:
        return "F1 at the tightest threshold down"
    return ""


def _row(r: dict, base: dict) -> dict:
    d = r["sc"] - base["sc"]
    n = len(d)
    se = d.std(0, ddof=1) / np.sqrt(n) if n > 1 else np.zeros(d.shape[1])
    strands, length, stacked, gt_stacked = r["extra"]
    why = _admissible(r, base)
    return {
        "benchmark": f"trial {r['trial']} ({r['seconds']:.0f} s): {r['change'] or 'presets'}",
        "value": "mean F1, SC "
        + " / ".join(f"{a:.4f}, {b:.4f}" for a, b in zip(r["f1"].mean(0), r["sc"].mean(0), strict=True))
        + "; SC vs presets "
        + " / ".join(
            f"{m:+.4f} +- {e:.4f} (ahead {int((c > 0).sum())}/{n})"
            for m, e, c in zip(d.mean(0), se, d.T, strict=True)
        )
        + f"; {strands:.3f}x strands, {length:.3f}x length, "
        + f"stacked {100 * stacked:.1f}% (GT {100 * gt_stacked:.1f}%)"
        + (f"; not ranked: {why}" if why else ""),
        "sc": r["sc"].tolist(),
        "f1": r["f1"].tolist(),
    }


def main() -> None:
    ap = argparse.ArgumentParser(prog="bench_search.py")
    from bench_tracing import NOISES, noise_suffix

    from strandcap.synth.grooms import STYLES

    ap.add_argument("groom", choices=sorted(STYLES), help="a synthetic style; a search needs one of SPACE's")
    ap.add_argument("--trials", type=int, default=40)
    ap.add_argument("--seeds", default="5:10", help="groom seeds, START:STOP")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--change-share", type=float, default=0.12)
    ap.add_argument("--rng", type=int, default=0)
    ap.add_argument("--check", action="append", default=[], help="run these changes instead of searching")
    ap.add_argument("--top", type=int, default=8)
    ap.add_argument("--count", type=int, default=None, help="hairs per groom (default: the style's)")
    ap.add_argument(
        "--noise",
        default="default",
        choices=sorted(NOISES),
        help="the generator's defects (bench_tracing.NOISES); dense: stage I's needle density and opacity",
    )
    a = ap.parse_args()
    import multiprocessing as mp

    lo, hi = (int(x) for x in a.seeds.split(":"))
    seeds = list(range(lo, hi))
    if not a.check and a.groom not in SPACE:
        searchable = ", ".join(sorted(SPACE))
        ap.error(f"no search space for {a.groom!r} (searchable: {searchable}); --check runs on any style")
    hair = STYLES[a.groom].hair_type
    space = SPACE.get(a.groom, {})
    preset = _preset_values(hair, space)
    rng = np.random.default_rng(a.rng)
    t0 = time.perf_counter()
    setup = (a.groom, seeds, a.count, a.noise)
    with mp.get_context("fork").Pool(a.workers, initializer=_setup, initargs=setup) as pool:
        if a.check:
            results = pool.map(_run, [(i, hair, c) for i, c in enumerate([""] + a.check)])
        else:
            base = pool.apply(_run, ((0, hair, ""),))
            results = [base]
            best, best_sc = preset, base["sc"][:, -1].mean()
            trial = 1
            while trial < a.trials:
                # a batch per worker: random steps from the preset first, then from the best
                start = preset if trial < a.trials // 2 else best
                batch = []
                for _ in range(a.workers):
                    values = _mutate(rng, start, space, a.change_share)
                    batch.append(((trial, hair, _change_text(values, preset)), values))
                    trial += 1
                for (_job, values), r in zip(batch, pool.map(_run, [b[0] for b in batch]), strict=True):
                    results.append(r)
                    score = r["sc"][:, -1].mean()
                    why = _admissible(r, base)
                    if not why and score > best_sc:
                        best, best_sc = values, score
                    print(
                        f"[{time.perf_counter() - t0:5.0f} s] trial {r['trial']}: SC {score:.4f} "
                        f"(best {best_sc:.4f}) {why} {r['change']}",
                        flush=True,
                    )
    base = results[0]
    ranked = sorted(results[1:], key=lambda r: (bool(_admissible(r, base)), -r["sc"][:, -1].mean()))
    rows = [_row(base, base)] + [_row(r, base) for r in (ranked if a.check else ranked[: a.top])]
    wall = f"{time.perf_counter() - t0:.0f} s, seeds {lo}-{hi - 1}, {a.noise} generator"
    rows.append({"benchmark": "wall", "value": wall})
    suffix = noise_suffix(a.noise) + ("_check" if a.check else "")
    report(f"bench_search_{a.groom}{suffix}", rows)


if __name__ == "__main__":
    main()
