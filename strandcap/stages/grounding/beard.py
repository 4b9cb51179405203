"""Beard and mustache grounding (paper section 3.3, steps III.1-III.3).

The reference direction at a mesh point is r = norm((1 - lambda) n + lambda g) with lambda 0.7:
beard hair grows down and out of the skin, not along the normal. An endpoint is
*surface-consistent* if it lies within tau_c of the mesh and the strand leaves it within 30 deg
of r; a strand with one such end is rooted there (both: the better aligned, then the nearer).
Those strands are trusted. Every other strand is decided by the trusted strands near it: each
votes by the sign of the cosine between its root-to-tip direction and the candidate's; more than
60% decides, else a geometric fallback picks the end whose leaving direction agrees best with
its own r. Roots within tau_c are snapped onto the mesh (the skin point becomes the first
vertex; root_face, root_bary, root_uv set, grounded); roots farther away are completed by
following a trusted neighbour backwards (step III.3) or dropped. Last, strandcap's tip
continuation (``tips.py``) carries a tip that ends on another strand's middle on along it.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np

from strandcap.core import HeadMesh, Strands
from strandcap.core.conventions import region_code
from strandcap.geometry import MeshQuery
from strandcap.stages.grounding.common import (
    CompletionConfig,
    complete_flying,
    leaving_directions,
    snap_roots,
    vote_roots,
)
from strandcap.stages.grounding.tips import TipConfig, continue_tips

log = logging.getLogger(__name__)


@dataclass
class BeardGroundingConfig:
    """Steps III.1-III.2 for beards and mustaches.

    Attributes:
        gravity_weight: lambda in r = norm((1 - lambda) n + lambda g) (paper: 0.7).
        surface_mm: tau_c, largest root distance to the mesh (the paper gives none; 1 mm).
        angle_deg: largest angle between a root's leaving direction and r (paper: 30).
        direction_mm: the leaving direction is measured over this much of the strand.
        vote_radius_mm: trusted strands within this radius vote (chosen 3 mm).
        vote_fraction: share of votes that decides (paper: 0.6).
        use_gravity: False is the ablation (r = n: normal-only grounding).
        region: region stored on the strands (beard or mustache).
        completion: step III.3 for strands whose root is still off the skin.
        tips: tip continuation (strandcap's, after step III.3): a strand whose tip ends on
            another strand's middle, running into it, goes on along it (``tips.py``).
    """

    gravity_weight: float = 0.7
    surface_mm: float = 1.0
    angle_deg: float = 30.0
    direction_mm: float = 1.0
    vote_radius_mm: float = 3.0
    vote_fraction: float = 0.6
    use_gravity: bool = True
    region: str = "beard"
    completion: CompletionConfig = field(default_factory=CompletionConfig)
    tips: TipConfig = field(default_factory=TipConfig)


def beard_root_ends(s: Strands, query: MeshQuery, gravity, cfg: BeardGroundingConfig):
    """Steps III.1-III.2: ``(tail_root (S,), trusted (S,))``; tail_root marks strands whose
    last point is the root."""
    g = np.asarray(gravity, np.float64)
    g = g / np.linalg.norm(g)
    n = s.n_strands
    ends = np.concatenate([s.roots, s.tips]).astype(np.float64)
    hit = query.closest(ends)
    lam = cfg.gravity_weight if cfg.use_gravity else 0.0
    r = (1 - lam) * hit.normals + lam * g
    r /= np.linalg.norm(r, axis=1, keepdims=True)
    leave = np.concatenate(leaving_directions(s, cfg.direction_mm))
    cos = np.sum(leave * r, axis=1)
    ok = (hit.distance <= cfg.surface_mm) & (cos > np.cos(np.radians(cfg.angle_deg)))
    ok_h, ok_t = ok[:n], ok[n:]
    cos_h, cos_t = cos[:n], cos[n:]
    d_h, d_t = hit.distance[:n], hit.distance[n:]
    # step III.1: one consistent end decides; both: better aligned, then nearer
    tail_root = ok_t & (~ok_h | (cos_t > cos_h) | ((cos_t == cos_h) & (d_t < d_h)))
    trusted = ok_h | ok_t
    # step III.2: trusted neighbours vote on the rest; fallback: the end leaving closer to r
    undecided = np.flatnonzero(~trusted)
    tail_root[undecided] = vote_roots(
        s,
        trusted,
        tail_root,
        undecided,
        cfg.vote_radius_mm,
        cfg.vote_fraction,
        cos_t[undecided] > cos_h[undecided],
    )
    return tail_root, trusted


def ground_beard(
    s: Strands,
    mesh: HeadMesh,
    gravity,
    cfg: BeardGroundingConfig | None = None,
    query: MeshQuery | None = None,
) -> Strands:
    """Root-first, grounded strands (see the module docstring); strands of one point are dropped.

    Args:
        s: traced strands, any point order.
        mesh: the tracked head mesh (mm).
        gravity: ``(3,)`` gravity direction in the mesh frame (need not be unit).
        cfg: parameters; ``cfg.completion`` controls step III.3.
        query: a prebuilt MeshQuery of ``mesh`` (built if None).
    """
    cfg = cfg or BeardGroundingConfig()
    n_in = s.n_strands
    s = s[s.counts >= 2]
    if s.n_strands == 0:
        return s
    q = query or MeshQuery(mesh)
    tail_root, _ = beard_root_ends(s, q, gravity, cfg)
    s = s.reverse(tail_root).replace(region=np.full(s.n_strands, region_code(cfg.region), np.int8))
    s = snap_roots(s, mesh, q, cfg.surface_mm, cfg.direction_mm)
    out, dropped = complete_flying(s, mesh, q, cfg.completion, cfg.direction_mm)
    out, continued = continue_tips(out, cfg.tips)
    single = n_in - s.n_strands
    log.info(
        "%s grounding: %d of %d strands kept (%d dropped without a root, %d joined to another, "
        "%d of one point), %d tips continued",
        cfg.region,
        out.n_strands,
        n_in,
        dropped,
        s.n_strands - dropped - out.n_strands,
        single,
        continued,
    )
    return out
