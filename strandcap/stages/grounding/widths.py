"""Strand widths for the delivered groom: each region's root diameter, tapering to the tip.

The paper gives no widths (its stage IV Gaussians take a fixed 10 um transverse radius), and
stage I cannot measure a hair's diameter: at the paper's 0.06 mm pixels a brow or beard hair
(0.05-0.12 mm) spans one or two pixels, and a needle's minor scale follows the pixel footprint
and the rasterizer's low-pass, not the hair. So the widths are a style a groomer starts from,
not a measurement: each region's typical root diameter, tapering linearly along the hair to a
share of it at the tip, as a real hair thins toward its end (and as strandcap's synthetic
grooms are made, :mod:`strandcap.synth.grooms`). Renderers (Blender, Houdini, Mitsuba, Unreal)
read them from USD's ``widths``, the ``.hair`` thickness array and the ``.ply`` ``width``
property. A strand without a known root (not grounded) has no known tip to taper toward and
keeps its region's root diameter along its length.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from strandcap.core import HAIR_REGIONS, Strands, polyline


@dataclass
class WidthConfig:
    """Widths of the grounded strands (strandcap's; the paper gives none).

    Attributes:
        enabled: write tapered widths (False leaves ``Strands.widths`` unset, so each writer
            uses its constant default, 0.08 mm in USD).
        eyelash_mm: eyelash root diameter. Lashes are the thickest facial hair, about 0.1 mm.
        eyebrow_mm: eyebrow root diameter, about 0.075 mm.
        mustache_mm: mustache root diameter, about 0.09 mm.
        stubble_mm: stubble diameter, about 0.08 mm.
        beard_mm: beard root diameter, about 0.09 mm (also strands of an unknown region).
        tip_share: the tip's diameter as a share of the root's (0.3: the synthetic grooms').
    """

    enabled: bool = True
    eyelash_mm: float = 0.1
    eyebrow_mm: float = 0.075
    mustache_mm: float = 0.09
    stubble_mm: float = 0.08
    beard_mm: float = 0.09
    tip_share: float = 0.3

    def root_widths(self) -> np.ndarray:
        """``(len(HAIR_REGIONS),)`` root diameter per region code, mm ("unknown": the beard's)."""
        by_name = {
            "eyelash": self.eyelash_mm,
            "eyebrow": self.eyebrow_mm,
            "mustache": self.mustache_mm,
            "stubble": self.stubble_mm,
            "beard": self.beard_mm,
        }
        return np.array([by_name.get(name, self.beard_mm) for name in HAIR_REGIONS], np.float64)


def taper_widths(s: Strands, cfg: WidthConfig | None = None) -> Strands:
    """``s`` with per-point widths ``(P,)`` mm: its region's root diameter at the root,
    falling linearly with arc length to ``tip_share`` of it at the tip on grounded
    (root-first) strands; the root diameter throughout on the others. Unchanged when
    ``cfg.enabled`` is False."""
    cfg = cfg or WidthConfig()
    if not cfg.enabled or s.n_points == 0:
        return s
    root = cfg.root_widths()[np.clip(s.region.astype(np.int64), 0, len(HAIR_REGIONS) - 1)]
    arc = polyline.cumulative_arc_length(s.points, s.offsets)
    length = polyline.strand_arc_lengths(s.points, s.offsets)
    along = arc / np.repeat(np.maximum(length, 1e-12), s.counts)  # 0 at the root, 1 at the tip
    along *= np.repeat(s.grounded, s.counts)  # no known root: no taper
    widths = np.repeat(root, s.counts) * (1.0 - (1.0 - cfg.tip_share) * along)
    return s.replace(widths=widths.astype(np.float32))


def taper_widths_reference(s: Strands, cfg: WidthConfig | None = None) -> np.ndarray:
    """Plain per-strand loop version of :func:`taper_widths`'s widths ``(P,)``, for tests."""
    cfg = cfg or WidthConfig()
    roots = cfg.root_widths()
    out = []
    for i in range(s.n_strands):
        p = s.points[s.offsets[i] : s.offsets[i + 1]].astype(np.float64)
        arc = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))]
        t = arc / max(arc[-1], 1e-12) if s.grounded[i] else np.zeros(len(p))
        out.append(roots[int(s.region[i])] * (1.0 - (1.0 - cfg.tip_share) * t))
    return np.concatenate(out) if out else np.zeros(0)
