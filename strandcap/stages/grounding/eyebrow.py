"""Eyebrow grounding (paper section 3.3, "Eyebrows"): a side-aware rule in mirrored frontal view.

Strands are projected onto the frontal plane (axes: lateral and up = -gravity) and mirrored
about the face's midline, so both brows read the same way: ``a`` grows from the glabella toward
the temple, ``v`` upward. Each strand's *inner* end is the one nearer the glabella (smaller
``a``). Each brow is cut into four strips of equal width along ``a``. Away from the glabella the
inner end is the root: brow hair grows outward. Near the glabella (``quadrant_strips``) the
strand is translated so its inner end sits at the origin: a tip in quadrant II (outer end above)
keeps the inner root; in quadrant III (outer end below) the root moves to the outer end only if
the strand deviates from the horizontal axis by more than 30 deg, which is a strand rising from
below toward the glabella. Roots are then snapped to the nearest skin.

The paper names the second strip as the ambiguous one and shows the rule on the inner half of
each brow; strandcap applies it to both inner strips (``quadrant_strips=(0, 1)``, 0 = innermost),
which agrees with the paper on the second strip and keeps upward glabella hairs right on the
first. ``method="proximity"`` is the ablation (root = the end nearer the mesh, as in 3D
proximity grounding).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np

from strandcap.core import HeadMesh, Strands
from strandcap.core.conventions import region_code
from strandcap.geometry import MeshQuery
from strandcap.stages.grounding.common import CompletionConfig, complete_flying, snap_roots
from strandcap.stages.grounding.tips import TipConfig, continue_tips

log = logging.getLogger(__name__)


@dataclass
class EyebrowGroundingConfig:
    """Projection grounding for eyebrows.

    Attributes:
        angle_deg: in the quadrant-III case, the root switches to the outer end only beyond
            this angle from the horizontal axis (paper: 30).
        strips: number of equal strips per brow along the glabella -> temple axis (paper: 4).
        quadrant_strips: strips (0 = innermost) where the quadrant rule applies; elsewhere the
            inner end is the root.
        front: ``(3,)`` direction the face looks toward, in the mesh frame (+Z for the usual
            head-mesh convention and the synthetic head).
        midline: ``(3,)`` a point on the face's symmetry plane; None takes the centre of the
            mesh's bounding box.
        snap_mm: roots this close to the mesh are snapped (brow hair lies on the skin; 2 mm).
        method: "projection" (the paper) or "proximity" (ablation: root = end nearer the mesh).
        completion: step III.3 for roots farther than snap_mm (d_max 3 mm).
        tips: tip continuation (``tips.py``), off (``max_mm`` 0): on the synthetic brow's
            stage-I-like input, whose strands already hold 1.27x the hair's length, half of
            what it added lay on other hairs (SC at 0.5 mm +0.003, length 1.27x -> 1.38x).
    """

    angle_deg: float = 30.0
    strips: int = 4
    quadrant_strips: tuple[int, ...] = (0, 1)
    front: tuple[float, float, float] = (0.0, 0.0, 1.0)
    midline: tuple[float, float, float] | None = None
    snap_mm: float = 2.0
    method: str = "projection"
    completion: CompletionConfig = field(
        default_factory=lambda: CompletionConfig(search_mm=2.0, max_grow_mm=3.0)
    )
    tips: TipConfig = field(default_factory=lambda: TipConfig(max_mm=0.0))


def frontal_coordinates(points: np.ndarray, mesh: HeadMesh, gravity, cfg: EyebrowGroundingConfig):
    """Mirrored frontal coordinates of ``points (N, 3)``: ``(a (N,), v (N,), side (N,))``.

    ``a`` is the distance from the midline (mm, toward the temple), ``v`` the height along
    -gravity, ``side`` +1 / -1 for the two halves of the face.
    """
    up = -np.asarray(gravity, np.float64)
    up /= np.linalg.norm(up)
    front = np.asarray(cfg.front, np.float64)
    front = front - (front @ up) * up
    if np.linalg.norm(front) < 1e-6:
        raise ValueError("EyebrowGroundingConfig.front must not be parallel to gravity")
    front /= np.linalg.norm(front)
    lateral = np.cross(up, front)
    centre = np.asarray(cfg.midline if cfg.midline is not None else mesh.bounds().mean(axis=0), np.float64)
    rel = np.asarray(points, np.float64) - centre
    u = rel @ lateral
    return np.abs(u), rel @ up, np.where(u >= 0, 1, -1)


def eyebrow_strips(s: Strands, mesh: HeadMesh, gravity, cfg: EyebrowGroundingConfig | None = None):
    """Strip index per strand ``(S,)`` (0 = innermost) and side ``(S,)``; strips span each
    brow's extent (1st-99th percentile of its strands' ends) in equal widths."""
    cfg = cfg or EyebrowGroundingConfig()
    n = s.n_strands
    mid_a, _, side = frontal_coordinates(0.5 * (s.roots + s.tips), mesh, gravity, cfg)
    ends_a, _, _ = frontal_coordinates(np.concatenate([s.roots, s.tips]), mesh, gravity, cfg)
    strip = np.zeros(n, np.int64)
    for sd in (-1, 1):
        on = side == sd
        if not on.any():
            continue
        a = np.concatenate([ends_a[:n][on], ends_a[n:][on]])
        lo, hi = np.percentile(a, [1, 99])
        width = max(hi - lo, 1e-6) / cfg.strips
        strip[on] = np.clip(np.floor((mid_a[on] - lo) / width), 0, cfg.strips - 1).astype(np.int64)
    return strip, side


def eyebrow_root_ends(s: Strands, mesh: HeadMesh, query: MeshQuery, gravity, cfg: EyebrowGroundingConfig):
    """``tail_root (S,)``: True where the strand's last point is its root."""
    n = s.n_strands
    if cfg.method == "proximity":
        d = query.closest(np.concatenate([s.roots, s.tips])).distance
        return d[n:] < d[:n]
    if cfg.method != "projection":
        raise ValueError(f"unknown eyebrow grounding method {cfg.method!r}; use projection or proximity")
    # mirror both ends with the side of the strand's midpoint, so a strand never straddles
    _, _, side = frontal_coordinates(0.5 * (s.roots + s.tips), mesh, gravity, cfg)
    a_h, v_h, sd_h = frontal_coordinates(s.roots, mesh, gravity, cfg)
    a_t, v_t, sd_t = frontal_coordinates(s.tips, mesh, gravity, cfg)
    a_h = np.where(sd_h == side, a_h, -a_h)
    a_t = np.where(sd_t == side, a_t, -a_t)
    tail_inner = a_t < a_h
    a_in, v_in = np.where(tail_inner, a_t, a_h), np.where(tail_inner, v_t, v_h)
    a_out, v_out = np.where(tail_inner, a_h, a_t), np.where(tail_inner, v_h, v_t)
    du, dv = a_out - a_in, v_out - v_in
    strip, _ = eyebrow_strips(s, mesh, gravity, cfg)
    steep = np.degrees(np.arctan2(-dv, np.maximum(du, 0.0))) > cfg.angle_deg
    outer_root = np.isin(strip, cfg.quadrant_strips) & (dv < 0) & steep
    # root = inner end unless the quadrant rule moved it outward
    return np.where(outer_root, ~tail_inner, tail_inner)


def ground_eyebrow(
    s: Strands,
    mesh: HeadMesh,
    gravity=(0.0, -1.0, 0.0),
    cfg: EyebrowGroundingConfig | None = None,
    query: MeshQuery | None = None,
) -> Strands:
    """Root-first, grounded eyebrow strands; strands of one point are dropped.

    Args:
        s: traced strands, any point order.
        mesh: the tracked head mesh (mm).
        gravity: ``(3,)`` gravity in the mesh frame; up for the frontal view is its opposite.
        cfg: parameters.
        query: a prebuilt MeshQuery of ``mesh`` (built if None).
    """
    cfg = cfg or EyebrowGroundingConfig()
    s = s[s.counts >= 2]
    if s.n_strands == 0:
        return s
    q = query or MeshQuery(mesh)
    tail_root = eyebrow_root_ends(s, mesh, q, gravity, cfg)
    s = s.reverse(tail_root).replace(region=np.full(s.n_strands, region_code("eyebrow"), np.int8))
    s = snap_roots(s, mesh, q, cfg.snap_mm)
    out, dropped = complete_flying(s, mesh, q, cfg.completion)
    out, continued = continue_tips(out, cfg.tips)
    log.info(
        "eyebrow grounding (%s): %d strands, %d dropped, %d tips continued",
        cfg.method,
        out.n_strands,
        dropped,
        continued,
    )
    return out
