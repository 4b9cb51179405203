"""How good is a Gaussian, as a function of its opacity? Real stage I output against the
stage-I-like generator (`strandcap.synth.gaussians`), side by side on the same ground truth.

    .venv/bin/python benchmarks/bench_stage1_noise.py RUN CAPTURE [--region eyebrow]

RUN is a finished `strandcap reconstruct`/`demo` run (its gaussians.ply), CAPTURE its synthetic
capture (gt_strands.npz, mesh). Per opacity band, for the Gaussians that pass stage II's needle
filter: their count, the share whose centre lies within 0.1 mm of a ground-truth hair, and for
those the median and 90th-percentile angle between the principal axis and the hair's tangent.
The paper's opacity weighting (appendix "Stage II: Tracing") rests on low-opacity Gaussians
being the unreliable ones; the generator only tests that claim if it reproduces this relation.

The same per quintile of two shape measures, which the paper names as the cause of an
unreliable direction ("ill-conditioned anisotropy, a weak principal axis"): the axis ratio
(largest over middle scale) and the needle's length (2 x its largest scale, mm).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

sys.path.insert(0, str(Path(__file__).parent))
from common import report  # noqa: E402

from strandcap.geometry import MeshQuery  # noqa: E402
from strandcap.io import CaptureOptions, load_capture, read_gaussians, read_strands  # noqa: E402
from strandcap.stages.tracing import FilterConfig, filter_mask  # noqa: E402
from strandcap.stages.tracing.filtering import needle_span_mm  # noqa: E402
from strandcap.synth.gaussians import StageILikeConfig, gaussians_from_strands  # noqa: E402

BANDS = (0.05, 0.2, 0.4, 0.7, 0.9, 1.01)
NEAR_MM = 0.1


def axis_errors(g, gt) -> tuple[np.ndarray, np.ndarray]:
    """``(N,)`` distance (mm) from each Gaussian's centre to the nearest GT hair sample, and
    ``(N,)`` angle (deg) between its principal axis and that sample's tangent."""
    s = gt.resample(spacing=0.02)
    tangent = s.tangents()
    dist, idx = cKDTree(s.points).query(g.means, k=1)
    cos = np.abs(np.sum(g.principal_axes() * tangent[idx], axis=1))
    return dist, np.degrees(np.arccos(np.clip(cos, 0, 1)))


def quality_by_opacity(g, dist: np.ndarray, err: np.ndarray) -> list[dict]:
    """Per opacity band: count, share near a GT hair, median / p90 axis error (deg) of those
    (``dist``, ``err``: :func:`axis_errors` of ``g``)."""
    op = g.opacities
    rows = []
    for lo, hi in zip(BANDS[:-1], BANDS[1:], strict=True):
        band = (op >= lo) & (op < hi)
        near = band & (dist < NEAR_MM)
        e = err[near]
        rows.append(
            {
                "band": f"{lo:.2f}-{min(hi, 1):.2f}",
                "count": int(band.sum()),
                "near": float(near.sum() / max(band.sum(), 1)),
                "median_deg": float(np.median(e)) if len(e) else float("nan"),
                "p90_deg": float(np.percentile(e, 90)) if len(e) else float("nan"),
            }
        )
    return rows


def shape_measures(g, fcfg: FilterConfig) -> dict[str, np.ndarray]:
    """``(N,)`` axis ratio (largest / middle scale) and length (the span splitting spreads a
    needle's points over, mm: 2 x its largest scale at the default extent)."""
    s = np.sort(np.exp(g.log_scales.astype(np.float64)), axis=1)[:, ::-1]
    return {"axis ratio": s[:, 0] / s[:, 1], "length mm": needle_span_mm(g, fcfg)}


def quality_by_quintile(values: np.ndarray, dist: np.ndarray, err: np.ndarray) -> list[dict]:
    """Per quintile of ``values (N,)``: its range, and for the Gaussians within
    :data:`NEAR_MM` of a hair the median / p90 axis error (deg)."""
    edges = np.quantile(values, np.linspace(0, 1, 6))
    rows = []
    for k, (lo, hi) in enumerate(zip(edges[:-1], edges[1:], strict=True)):
        band = (values >= lo) & ((values < hi) if k < 4 else (values <= hi))
        e = err[band & (dist < NEAR_MM)]
        rows.append(
            {
                "band": f"{lo:.3g}-{hi:.3g}",
                "count": int(band.sum()),
                "median_deg": float(np.median(e)) if len(e) else float("nan"),
                "p90_deg": float(np.percentile(e, 90)) if len(e) else float("nan"),
            }
        )
    return rows


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("run", type=Path)
    ap.add_argument("capture", type=Path)
    ap.add_argument("--region", default="eyebrow")
    a = ap.parse_args()
    cap = load_capture(a.capture, CaptureOptions(regions=(a.region,)))
    gt = read_strands(a.capture / "gt_strands.npz")
    fcfg, q = FilterConfig(), MeshQuery(cap.mesh)
    real = read_gaussians(a.run / "gaussians.ply")
    gen = gaussians_from_strands(gt, cap.mesh, StageILikeConfig(), seed=0)
    rows, tables = [], {}
    for name, g in (("stage I", real), ("generator", gen)):
        g = g.subset(filter_mask(g, fcfg, q))
        dist, err = axis_errors(g, gt)
        t = quality_by_opacity(g, dist, err)
        tables[name] = t
        for measure, values in shape_measures(g, fcfg).items():
            qt = quality_by_quintile(values, dist, err)
            tables[f"{name}, {measure}"] = qt
            rows.extend(
                {
                    "benchmark": f"{name}, {measure} {r['band']}",
                    "value": f"{r['count']:,} Gaussians, axis error median {r['median_deg']:.1f} / "
                    f"p90 {r['p90_deg']:.1f} deg",
                }
                for r in qt
            )
        for r in t:
            rows.append(
                {
                    "benchmark": f"{name}, opacity {r['band']}",
                    "value": f"{r['count']:,} Gaussians, {100 * r['near']:.0f}% within {NEAR_MM} mm, "
                    f"axis error median {r['median_deg']:.1f} / p90 {r['p90_deg']:.1f} deg",
                }
            )
    report("bench_stage1_noise", rows, {"tables": tables, "run": str(a.run)})


if __name__ == "__main__":
    main()
