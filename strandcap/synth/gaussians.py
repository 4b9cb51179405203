"""Stage-I-like Gaussians from ground-truth strands (issue 3): the input for benchmarking
stages II and III at full scale without running stage I.

A converged stage I (paper section 3.1, appendix "Stage II: Gaussian Filtering") looks like
needle Gaussians along the strands with position and direction noise, varied lengths and
opacities, stretches where nothing was reconstructed, low-opacity near-parallel duplicates,
blobs under the skin and floaters in the air, and - in dense regions - a bias toward the outer
shell of the hair volume (tomography: the outer layer is what the cameras see).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from strandcap.core import GaussianSet, HeadMesh, Strands, polyline
from strandcap.core.gaussians import matrix_to_quat


@dataclass
class StageILikeConfig:
    """Noise model of a converged stage I. Lengths in mm, angles in degrees.

    Attributes:
        spacing_mm: distance between needle centres along a strand.
        length_mm: (min, max) needle length (2 sigma along the axis).
        radius_mm: (min, max) needle radius (sigma across).
        position_noise_mm: std of the centre offset.
        direction_noise_deg: std of the axis perturbation.
        opacity: (min, max) opacity of true needles.
        missing_fraction: fraction of strand length lost in missing stretches.
        missing_stretch_mm: mean length of a missing stretch.
        duplicate_fraction: fraction of needles with a low-opacity near-parallel duplicate.
        duplicate_offset_mm: offset of duplicates across the strand.
        subsurface_fraction, floater_fraction: outliers under the skin / in the air, as a
            fraction of the needle count.
        shell_bias: 0..1; drop needles deep inside the hair volume with this probability
            scaled by their depth rank (0 = no bias).
        unreliable_fraction: extra faint Gaussians on the hairs with badly wrong axes, as a
            fraction of the needle count: the paper's "unreliable directions caused by
            ill-conditioned anisotropy" (appendix "Stage II: Tracing"), the population its
            opacity weighting is for. 0 (the default) leaves it out: strandcap's own stage I on
            the synthetic captures shows the relation only at 3DGS's 0.3 px^2 low-pass
            (benchmarks/bench_stage1_noise.py).
        unreliable_opacity: (min, max) opacity of those.
        unreliable_direction_deg: std of their axis error.
        opacity_reliability: gamma >= 0: a true needle's position and axis errors scale with
            opacity^-gamma, normalised so their RMS stays position_noise_mm and
            direction_noise_deg: the paper's observation that fainter needles lie further off
            the centreline with larger axis errors (appendix "Stage II: Gaussian Filtering").
            0 (the default): errors independent of opacity. Strandcap's own stage I shows a
            weak position relation (benchmarks/HISTORY.md, sixteenth session).
    """

    spacing_mm: float = 0.3
    length_mm: tuple[float, float] = (0.25, 0.6)
    radius_mm: tuple[float, float] = (0.015, 0.04)
    position_noise_mm: float = 0.02
    direction_noise_deg: float = 4.0
    opacity: tuple[float, float] = (0.35, 0.95)
    missing_fraction: float = 0.08
    missing_stretch_mm: float = 1.0
    duplicate_fraction: float = 0.15
    duplicate_offset_mm: float = 0.06
    subsurface_fraction: float = 0.03
    floater_fraction: float = 0.02
    shell_bias: float = 0.0
    unreliable_fraction: float = 0.0
    unreliable_opacity: tuple[float, float] = (0.05, 0.3)
    unreliable_direction_deg: float = 30.0
    opacity_reliability: float = 0.0


#: needles exactly on the hairs: no position or axis noise, nothing missing, no duplicates,
#: sub-surface Gaussians or floaters (what stages II+III lose on a groom's geometry alone)
NOISE_FREE = StageILikeConfig(
    position_noise_mm=0.0,
    direction_noise_deg=0.0,
    missing_fraction=0.0,
    duplicate_fraction=0.0,
    subsurface_fraction=0.0,
    floater_fraction=0.0,
)


def gaussians_from_strands(
    strands: Strands, mesh: HeadMesh | None = None, config: StageILikeConfig | None = None, seed: int = 0
) -> GaussianSet:
    """Needle Gaussians along ``strands`` (mm) with stage-I-like defects.

    ``labels`` mark each Gaussian: 0 true needle, 1 duplicate, 2 sub-surface, 3 floater,
    4 unreliable (``unreliable_fraction``).
    """
    cfg = config or StageILikeConfig()
    rng = np.random.default_rng(seed)
    s = strands.resample(spacing=cfg.spacing_mm)
    a = polyline.segment_starts(s.offsets)
    p0, p1 = s.points[a].astype(np.float64), s.points[a + 1].astype(np.float64)
    centres = 0.5 * (p0 + p1)
    axis = p1 - p0
    axis /= np.maximum(np.linalg.norm(axis, axis=1, keepdims=True), 1e-12)
    sid = np.repeat(np.arange(s.n_strands), s.counts)[a]
    # missing stretches: a per-strand random phase and period decide which needles vanish
    arc = (a - s.offsets[:-1][sid]) * cfg.spacing_mm
    period = cfg.missing_stretch_mm / max(cfg.missing_fraction, 1e-6)
    phase = rng.uniform(0, period, s.n_strands)[sid]
    keep = (
        ((arc + phase) % period) >= cfg.missing_stretch_mm
        if cfg.missing_fraction > 0
        else np.ones(len(a), bool)
    )
    if cfg.shell_bias > 0 and mesh is not None:
        from strandcap.geometry import MeshQuery

        dist = MeshQuery(mesh).closest(centres).distance
        # depth in the hair volume: distance from the skin relative to the strand's farthest
        new_strand = np.r_[True, np.diff(sid) != 0]
        strand_max = np.maximum.reduceat(dist, np.flatnonzero(new_strand))
        rank = dist / np.maximum(strand_max[np.cumsum(new_strand) - 1], 1e-6)
        keep &= rng.random(len(a)) > cfg.shell_bias * (1.0 - rank)
    centres, axis = centres[keep], axis[keep]
    n = len(centres)
    offset = rng.normal(0, cfg.position_noise_mm, (n, 3))
    tilt = _tilt(axis.shape, np.radians(cfg.direction_noise_deg), rng)
    length = rng.uniform(*cfg.length_mm, n)
    radius = rng.uniform(*cfg.radius_mm, (n, 2))
    opacity = rng.uniform(*cfg.opacity, n)
    # fainter needles err more (``opacity_reliability``); the RMS error is unchanged
    w = opacity**-cfg.opacity_reliability
    w = (w / np.sqrt(np.mean(w**2)))[:, None] if n else w[:, None]
    centres = centres + offset * w
    axis = _normalize(axis + tilt * w)
    labels = np.zeros(n, np.int32)
    parts = [(centres, axis, length, radius, opacity, labels)]
    # duplicates: near-parallel, offset across the strand, low opacity
    k = int(cfg.duplicate_fraction * n)
    if k:
        idx = rng.choice(n, k, replace=False)
        side = _normalize(np.cross(axis[idx], rng.normal(size=(k, 3))))
        parts.append(
            (
                centres[idx] + side * cfg.duplicate_offset_mm * rng.uniform(0.5, 1.5, (k, 1)),
                _perturb(axis[idx], np.radians(6), rng),
                length[idx],
                radius[idx],
                rng.uniform(0.05, 0.25, k),
                np.ones(k, np.int32),
            )
        )
    # unreliable: on the hair, faint, with a badly conditioned axis
    k = int(cfg.unreliable_fraction * n)
    if k:
        idx = rng.choice(n, k, replace=k > n)
        parts.append(
            (
                centres[idx] + rng.normal(0, cfg.position_noise_mm, (k, 3)),
                _perturb(axis[idx], np.radians(cfg.unreliable_direction_deg), rng),
                length[idx],
                radius[idx],
                rng.uniform(*cfg.unreliable_opacity, k),
                np.full(k, 4, np.int32),
            )
        )
    lo, hi = s.points.min(0) - 3.0, s.points.max(0) + 3.0
    if mesh is not None and cfg.subsurface_fraction > 0:
        from strandcap.geometry import MeshQuery

        k = int(cfg.subsurface_fraction * n)
        f = rng.integers(0, mesh.n_faces, k * 20)
        pts = mesh.point_at(f, rng.dirichlet([1, 1, 1], len(f)))
        inside_box = np.all((pts > lo) & (pts < hi), 1)
        f = f[inside_box][:k]
        if len(f):
            b = rng.dirichlet([1, 1, 1], len(f))
            depth = rng.uniform(0.2, 2.0, (len(f), 1))
            pts = mesh.point_at(f, b) - mesh.normal_at(f, b) * depth
            pts = pts[MeshQuery(mesh).contains(pts)]  # thin parts (lids, ears) can be crossed
            m = len(pts)
            parts.append(
                (
                    pts,
                    _normalize(rng.normal(size=(m, 3))),
                    rng.uniform(0.2, 1.0, m),
                    rng.uniform(0.05, 0.3, (m, 2)),
                    rng.uniform(0.2, 0.9, m),
                    np.full(m, 2, np.int32),
                )
            )
    k = int(cfg.floater_fraction * n)
    if k:
        parts.append(
            (
                rng.uniform(lo, hi, (k, 3)),
                _normalize(rng.normal(size=(k, 3))),
                rng.uniform(0.1, 0.8, k),
                rng.uniform(0.02, 0.2, (k, 2)),
                rng.uniform(0.05, 0.6, k),
                np.full(k, 3, np.int32),
            )
        )
    c, ax, ln, rad, op, lab = (np.concatenate(x) for x in zip(*parts, strict=True))
    # a Gaussian's axis has no direction: random signs, so no root/tip hint leaks downstream
    ax = ax * rng.choice([-1.0, 1.0], size=(len(ax), 1))
    rot = _frames_from_axis(ax, rng)
    scales = np.c_[0.5 * ln, rad]  # sigma along the axis = half the needle length
    colors = np.tile([0.08, 0.05, 0.03], (len(c), 1))
    return GaussianSet.from_activated(c, scales, matrix_to_quat(rot), op, colors, lab)


def _normalize(v):
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def _tilt(shape, sigma, rng):
    """Noise ``shape`` that tilts a unit axis by about ``sigma`` (radians) when added to it."""
    return rng.normal(0, np.tan(sigma) / np.sqrt(2), shape)


def _perturb(d, sigma, rng):
    return _normalize(d + _tilt(d.shape, sigma, rng))


def _frames_from_axis(axis, rng):
    """Rotations ``(N, 3, 3)`` whose first column is ``axis`` (random roll)."""
    r = _normalize(rng.normal(size=axis.shape))
    y = _normalize(np.cross(axis, r))
    z = np.cross(axis, y)
    return np.stack([axis, y, z], axis=2)
