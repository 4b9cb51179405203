"""How much of the ground truth stage I's Gaussians support, and the best score stage II could
reach from them.

Stage II (paper section 3.2) can only trace hair where Gaussians are. A GT hair sample is
*supported* where some Gaussian's needle (its principal axis, +-1 sigma: the span stage II
splits it over) passes within ``radius_mm`` with its axis within ``angle_deg`` of the hair.
Cutting each GT hair to the span from its first to its last supported sample gives the
prediction of a tracer that bridges every interior gap exactly and never extends a strand
past the Gaussians; its scores are the *support bound*. SC above the bound needs
extrapolation (tip continuation) or photometric evidence (stage IV); SC below it is lost in
stage II. Unsupported length splits into *gaps* (inside the span: a tracer must bridge them)
and *ends* (outside it: lost unless extrapolated).

The Gaussians passed in are the evidence as given: filter them first as stage II would (e.g.
``strandcap.stages.tracing.filter_mask``); this module does not import the stages.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from strandcap.core import GaussianSet, Strands
from strandcap.core.polyline import strand_index
from strandcap.eval.metrics import Evaluation, evaluate

#: the support test's reach (mm) where pixels are finer: stage-I-like centres scatter by ~0.02 mm
#: and a needle is up to 0.04 mm thick
SUPPORT_RADIUS_MM = 0.08


def support_radius(footprint_mm: float) -> float:
    """The support test's reach for Gaussians fitted at ``footprint_mm`` per pixel: stage I cannot
    place needles finer than its pixels, so the larger of :data:`SUPPORT_RADIUS_MM` and the
    footprint (the default where the footprint is unknown, NaN)."""
    return max(SUPPORT_RADIUS_MM, footprint_mm) if np.isfinite(footprint_mm) else SUPPORT_RADIUS_MM


@dataclass
class SupportBound:
    """What stage I's Gaussians support of a GT groom.

    Attributes:
        supported_share: fraction of the GT length with a needle within reach.
        gap_share: fraction unsupported inside a hair's supported span (interior gaps).
        end_share: fraction unsupported before the first or after the last supported sample
            of a hair (hairs with no support at all count whole).
        n_unsupported: GT strands with fewer than two supported samples.
        bound: scores of the GT cut to its supported spans, against the GT.
        radius_mm, angle_deg: the support test used.
    """

    supported_share: float
    gap_share: float
    end_share: float
    n_unsupported: int
    bound: Evaluation
    radius_mm: float = SUPPORT_RADIUS_MM
    angle_deg: float = 20.0

    def to_dict(self) -> dict:
        return {
            "supported_share": self.supported_share,
            "gap_share": self.gap_share,
            "end_share": self.end_share,
            "n_unsupported": self.n_unsupported,
            "bound": self.bound.to_dict(),
            "radius_mm": self.radius_mm,
            "angle_deg": self.angle_deg,
        }

    @classmethod
    def from_dict(cls, d: dict) -> SupportBound:
        """The inverse of :meth:`to_dict` (e.g. the ``support`` record of a run's metrics.json)."""
        return cls(
            supported_share=float(d["supported_share"]),
            gap_share=float(d["gap_share"]),
            end_share=float(d["end_share"]),
            n_unsupported=int(d["n_unsupported"]),
            bound=Evaluation.from_dict(d["bound"]),
            radius_mm=float(d.get("radius_mm", SUPPORT_RADIUS_MM)),
            angle_deg=float(d.get("angle_deg", 20.0)),
        )

    def summary(self) -> str:
        """One line: the bound's SC per threshold and where the unsupported length lies."""
        sc = " / ".join(f"{x.sc:.3f}" for x in self.bound.scores)
        return (
            f"support bound SC {sc} (GT cut to where the Gaussians are, within {self.radius_mm:.2f} mm "
            f"and {self.angle_deg:g} deg; unsupported: gaps {100 * self.gap_share:.1f}%, ends "
            f"{100 * self.end_share:.1f}% of the GT length)"
        )


def needle_samples(g: GaussianSet, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """Points along each Gaussian's principal axis from -1 to +1 sigma, at most ``spacing``
    (mm) apart: ``(points (M, 3), axes (M, 3))``, float32."""
    mu = g.means.astype(np.float64)
    axis = g.principal_axes().astype(np.float64)
    sigma = g.scales.max(axis=1).astype(np.float64)
    per = np.floor(2.0 * sigma / spacing).astype(np.int64) + 2  # ends included
    owner = np.repeat(np.arange(len(g)), per)
    first = np.cumsum(per) - per
    k = np.arange(owner.size) - first[owner]
    t = (k / (per[owner] - 1) * 2.0 - 1.0) * sigma[owner]
    return (mu[owner] + axis[owner] * t[:, None]).astype(np.float32), axis[owner].astype(np.float32)


def supported_samples(
    g: GaussianSet,
    gt: Strands,
    radius_mm: float = SUPPORT_RADIUS_MM,
    angle_deg: float = 20.0,
    spacing: float = 0.05,
    chunk: int = 500_000,
) -> tuple[Strands, np.ndarray]:
    """``gt`` resampled at ``spacing`` mm and ``(P,)`` bool: which samples a needle supports."""
    s = gt.resample(spacing=spacing)
    ok = np.zeros(s.n_points, bool)
    if len(g) == 0 or s.n_points == 0:
        return s, ok
    pts, axes = needle_samples(g, spacing)
    tree = cKDTree(pts)
    tan = s.tangents().astype(np.float32)
    cos_a = np.cos(np.radians(angle_deg))
    k = 16  # nearest needle samples per GT sample (64 gave the same shares on the brow and beard)
    for a in range(0, s.n_points, chunk):
        b = min(a + chunk, s.n_points)
        dist, idx = tree.query(s.points[a:b], k=k, distance_upper_bound=radius_mm, workers=-1)
        near = np.isfinite(dist)
        idx = np.where(near, idx, 0)
        cos = np.abs(np.einsum("pkc,pc->pk", axes[idx], tan[a:b]))
        ok[a:b] = np.any(near & (cos >= cos_a), axis=1)
    return s, ok


def supported_samples_reference(
    g: GaussianSet,
    gt: Strands,
    radius_mm: float = SUPPORT_RADIUS_MM,
    angle_deg: float = 20.0,
    spacing: float = 0.05,
) -> tuple[Strands, np.ndarray]:
    """Plain all-pairs version of :func:`supported_samples` for tests on small sets: exact
    distances from each GT sample to each needle's segment (centre +- sigma along its axis).
    The fast version tests sampled needles, so it finds support wherever this one does within
    ``radius_mm - spacing / 2`` and never where this one finds none within ``radius_mm``."""
    s = gt.resample(spacing=spacing)
    if len(g) == 0 or s.n_points == 0:
        return s, np.zeros(s.n_points, bool)
    mu = g.means.astype(np.float64)
    axis = g.principal_axes().astype(np.float64)
    sigma = g.scales.max(axis=1).astype(np.float64)
    rel = s.points.astype(np.float64)[:, None, :] - mu[None]  # (P, N, 3)
    t = np.clip(np.einsum("pnc,nc->pn", rel, axis), -sigma, sigma)
    dist = np.linalg.norm(rel - t[..., None] * axis[None], axis=2)
    cos = np.abs(s.tangents().astype(np.float64) @ axis.T)
    return s, np.any((dist <= radius_mm) & (cos >= np.cos(np.radians(angle_deg))), axis=1)


def support_bound(
    g: GaussianSet,
    gt: Strands,
    region: str | None = None,
    thresholds=None,
    radius_mm: float = SUPPORT_RADIUS_MM,
    angle_deg: float = 20.0,
    spacing: float = 0.05,
) -> SupportBound:
    """The support bound of ``gt`` given the Gaussians ``g`` (module docstring).

    Args:
        g: the Gaussians that count as evidence (already filtered).
        gt: ground-truth strands, mm.
        region, thresholds: the evaluation's thresholds, as :func:`strandcap.eval.evaluate`.
        radius_mm: a needle within this of a GT sample supports it (default 0.08: stage-I-like
            centres scatter by ~0.02 mm and a needle is up to 0.04 mm thick). Real stage I
            output cannot place needles finer than its pixels: ``reconstruct`` uses
            :func:`support_radius`, the larger of 0.08 and the pixel footprint (on the beard
            demo at 0.22 mm pixels the bound's SC at 1 mm was 0.959 with 0.08 mm and 0.980 with
            0.2 mm; at 0.11 mm pixels, 0.997 and 0.998).
        angle_deg: ... with its axis within this of the hair's tangent.
        spacing: GT and needle sampling step, mm.
    """
    s, ok = supported_samples(g, gt, radius_mm, angle_deg, spacing)
    sid = strand_index(s.offsets)
    idx = np.flatnonzero(ok)
    n = s.n_strands
    first = np.full(n, -1, np.int64)
    last = np.full(n, -1, np.int64)
    if idx.size:
        # idx is sorted, so the first / last supported sample of each strand are at its run ends
        owner = sid[idx]
        starts = np.r_[True, owner[1:] != owner[:-1]]
        ends = np.r_[owner[1:] != owner[:-1], True]
        first[owner[starts]] = idx[starts]
        last[owner[ends]] = idx[ends]
    keep = (first >= 0) & (last > first)
    at = np.arange(s.n_points)
    inside = keep[sid] & (at >= first[sid]) & (at <= last[sid])
    counts = np.bincount(sid[inside], minlength=n)[keep]
    cut = Strands(s.points[inside], np.r_[0, np.cumsum(counts)]) if keep.any() else Strands.empty()
    total = max(s.n_points, 1)
    return SupportBound(
        supported_share=float(ok.sum() / total),
        gap_share=float((inside & ~ok).sum() / total),
        end_share=float((~inside).sum() / total),
        n_unsupported=int((~keep).sum()),
        bound=evaluate(cut, gt, thresholds=thresholds, region=region),
        radius_mm=radius_mm,
        angle_deg=angle_deg,
    )
