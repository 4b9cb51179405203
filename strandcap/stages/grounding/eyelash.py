"""Eyelash grounding (paper section 3.3, "Eyelashes").

Eyelashes leave the lid margin close to its normal and stay near it, so proximity decides: a
strand whose nearer end lies within ``surface_mm`` of the mesh is rooted at that end and
snapped (on a mesh with region labels, the nearer of the ends on the lids' faces). The rest
(flying strands) are decided by the trusted neighbours' vote of step III.2 (fallback: the
nearer end) and completed by step III.3.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np

from strandcap.core import HeadMesh, Strands
from strandcap.core.conventions import region_code
from strandcap.geometry import MeshQuery
from strandcap.geometry.hair_regions import face_hair_codes
from strandcap.stages.grounding.common import CompletionConfig, complete_flying, snap_roots, vote_roots
from strandcap.stages.grounding.tips import TipConfig, continue_tips

log = logging.getLogger(__name__)


@dataclass
class EyelashGroundingConfig:
    """Proximity grounding for eyelashes.

    Attributes:
        surface_mm: an end this close to the mesh is a root (the paper gives none; 0.8 mm:
            traced lashes start within a few tracing steps of the lid margin).
        direction_mm: leaving directions are measured over this much of the strand.
        vote_radius_mm: trusted lashes within this radius vote for the flying ones (2 mm,
            a few lash spacings along the lid).
        vote_fraction: share of votes that decides (paper: 0.6, as for beards).
        completion: step III.3 (search 2 mm, d_max 6 mm: lash pieces broken off their base sit
            up to a lash length from the lid; measured on the synthetic lashes, F1 at 0.2 mm
            0.959 with 1.5 / 3 mm, 0.965 with 2 / 6 mm; snap 0.8 mm, the proximity radius:
            paths copied from a lash rooted on the lid margin's edge can pass beside it; and
            a lash that still misses is rooted along its own direction within 2 mm,
            ``CompletionConfig.own_direction_mm``).
        tips: tip continuation (``tips.py``), reaching 0.2 mm (twice the lashes' Euler step).
            On the synthetic lashes' stage-I-like input, SC at 0.1 / 0.2 / 0.5 mm 0.941 / 0.971
            / 0.988 -> 0.944 / 0.973 / 0.990 with F1 unchanged; with the beards' 0.3 mm F1 fell
            by 0.001 and with 0.5 mm by 0.004.
    """

    surface_mm: float = 0.8
    direction_mm: float = 0.5
    vote_radius_mm: float = 2.0
    vote_fraction: float = 0.6
    completion: CompletionConfig = field(
        default_factory=lambda: CompletionConfig(
            search_mm=2.0, max_grow_mm=6.0, snap_mm=0.8, own_direction_mm=2.0
        )
    )
    tips: TipConfig = field(default_factory=lambda: TipConfig(reach_mm=0.2))


def eyelash_root_ends(
    s: Strands, query: MeshQuery, cfg: EyelashGroundingConfig, mesh: HeadMesh | None = None
):
    """``(tail_root (S,), trusted (S,))`` by proximity, then the vote for the flying strands.

    Where ``mesh`` labels its faces by hair region and has lash faces (the lids), an end whose
    nearest face is not a lash face is no root while the other end's is: a long upper lash
    that curls back can land its tip on the skin under the brow, nearer the mesh than the
    root end a trace stops short of (three of the 150 lashes of the eyelash demo, thirty-sixth
    session)."""
    n = s.n_strands
    hit = query.closest(np.concatenate([s.roots, s.tips]))
    d_h, d_t = hit.distance[:n], hit.distance[n:]
    lash = face_hair_codes(mesh) == region_code("eyelash") if mesh is not None else None
    if lash is not None and lash.any():  # unlabelled meshes have no lash faces
        on_h, on_t = lash[hit.faces[:n]], lash[hit.faces[n:]]
        d_h = np.where(on_t & ~on_h, np.inf, d_h)
        d_t = np.where(on_h & ~on_t, np.inf, d_t)
    tail_root = d_t < d_h
    trusted = np.minimum(d_h, d_t) <= cfg.surface_mm
    undecided = np.flatnonzero(~trusted)
    tail_root[undecided] = vote_roots(
        s, trusted, tail_root, undecided, cfg.vote_radius_mm, cfg.vote_fraction, tail_root[undecided]
    )
    return tail_root, trusted


def ground_eyelash(
    s: Strands,
    mesh: HeadMesh,
    cfg: EyelashGroundingConfig | None = None,
    query: MeshQuery | None = None,
) -> Strands:
    """Root-first, grounded eyelash strands; strands of one point are dropped.

    Args:
        s: traced strands, any point order.
        mesh: the tracked head mesh (mm).
        cfg: parameters.
        query: a prebuilt MeshQuery of ``mesh`` (built if None).
    """
    cfg = cfg or EyelashGroundingConfig()
    s = s[s.counts >= 2]
    if s.n_strands == 0:
        return s
    q = query or MeshQuery(mesh)
    tail_root, _ = eyelash_root_ends(s, q, cfg, mesh)
    s = s.reverse(tail_root).replace(region=np.full(s.n_strands, region_code("eyelash"), np.int8))
    s = snap_roots(s, mesh, q, cfg.surface_mm, cfg.direction_mm)
    out, dropped = complete_flying(s, mesh, q, cfg.completion, cfg.direction_mm)
    out, continued = continue_tips(out, cfg.tips)
    log.info(
        "eyelash grounding: %d strands, %d dropped, %d tips continued", out.n_strands, dropped, continued
    )
    return out
