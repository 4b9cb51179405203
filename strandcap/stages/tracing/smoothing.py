"""Stage II.4: smoothing strands along their length (strandcap's addition).

At pixel footprints coarser than a hair's spacing, stage I places each Gaussian only to within
about a pixel, and a traced path follows that scatter: on the eyebrow demo (0.295 mm pixels)
the stitched strands zig-zag by a few tenths of a millimetre every millimetre or so, which
breaks the angle test of the evaluation and makes strands longer than the hair they trace. A
Gaussian along arc length, a few pixels wide, removes that scatter and keeps the shape a
pixel grid resolves. At footprints that resolve single hairs the presets smooth over about one
Euler step, which takes out the steps' own kinks (measured on the synthetic grooms, below);
stage IV's photometric refinement would take over from both.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from strandcap.core import Strands
from strandcap.geometry.curves import smooth_uniform


@dataclass
class SmoothConfig:
    """Gaussian smoothing of grounded strands along arc length.

    Attributes:
        sigma_mm: the Gaussian's standard deviation along the strand, mm; 0 turns the step off
            (the paper has no such step). The region presets (:data:`SMOOTH_PRESETS`) use one to
            two and a half Euler steps; ``adapt_to_footprint`` widens it at coarse pixel
            footprints.
        spacing_mm: the strands are resampled at this spacing before smoothing (and keep it);
            None takes the tracing step.
    """

    sigma_mm: float = 0.0
    spacing_mm: float | None = None


#: Region presets. On the synthetic grooms' stage-I-like Gaussians (bench_tracing quality),
#: F1, SC at the tightest threshold without -> with: eyebrow (0.3 mm) 0.865, 0.640 -> 0.887,
#: 0.660 (0.6 mm: 0.879, 0.663); eyelash (0.15 mm) 0.934, 0.916 -> 0.956, 0.925 (0.1 mm: 0.950,
#: 0.922); dense beard (0.3 mm) 0.990, 0.862 -> 0.992, 0.866. The looser thresholds move by at
#: most +0.007. The widths were then swept over the paper's subject counts (benchmarks/HISTORY.md,
#: 2026-12-22), F1 / SC at 0.1 mm and 10 deg by sigma: eyebrow, mean of 5 grooms, 0.3 mm 0.9279
#: / 0.8280, 0.45 mm 0.9283 / 0.8295, 0.6 mm 0.9268 / 0.8288 (the real-capture demo's eyebrow
#: 0.818 / 0.690, 0.824 / 0.696, 0.823 / 0.697; 1 mm 0.798 / 0.681); eyelash, mean of 4,
#: 0.15 mm 0.9643 / 0.9438, 0.2 mm 0.9659 / 0.9448, 0.25 mm 0.9662 / 0.9448. The synthetic
#: beards keep gaining up to 0.9 mm (dense beard seed 0, 0.3 -> 0.9 mm: F1 0.9963 -> 0.9968, SC
#: 0.9451 -> 0.9477 at 0.5 mm; long beard SC 0.8705 -> 0.8722), but their hairs bend gently
#: (curvature radius about 25 mm). Beards stay at 0.3 mm because smoothing by sigma damps a curl
#: of wavelength L by exp(-2 pi^2 sigma^2 / L^2): a tight 5 mm coil keeps 93% of its amplitude at
#: 0.3 mm, 75% at 0.6 mm and 53% at 0.9 mm.
SMOOTH_PRESETS = {
    "eyebrow": SmoothConfig(sigma_mm=0.45),
    "eyelash": SmoothConfig(sigma_mm=0.25),
    "beard": SmoothConfig(sigma_mm=0.3),
    "mustache": SmoothConfig(sigma_mm=0.3),
    "stubble": SmoothConfig(sigma_mm=0.3),
}


def smooth_strands(s: Strands, cfg: SmoothConfig, step_mm: float) -> Strands:
    """``s`` smoothed by ``cfg`` (unchanged when ``cfg.sigma_mm`` is 0): every strand resampled
    every ``cfg.spacing_mm`` (default ``step_mm``) and convolved with the Gaussian, its ends
    kept in place (point reflection past them). Per-strand attributes are carried over;
    per-point widths and colours are resampled along."""
    if cfg.sigma_mm < 0:
        raise ValueError(f"smooth.sigma_mm must be at least 0, got {cfg.sigma_mm}")
    if cfg.sigma_mm == 0 or s.n_strands == 0:
        return s
    spacing = float(cfg.spacing_mm or step_mm)
    if not spacing > 0:
        raise ValueError(f"smooth.spacing_mm must be positive, got {spacing}")
    base = s.resample(spacing=spacing)  # widths and colours interpolated along
    return base.replace(
        points=smooth_uniform(base.points, base.offsets, cfg.sigma_mm, spacing).astype(np.float32)
    )
