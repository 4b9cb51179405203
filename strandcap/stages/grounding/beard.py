"""Beard and mustache grounding (paper section 3.3, steps III.1-III.2).

The reference direction at a mesh point is r = norm((1 - lambda) n + lambda g) with lambda 0.7:
beard hair grows down and out of the skin, not along the normal. An endpoint is
*surface-consistent* if it lies within tau_c of the mesh and the strand leaves it within 30 deg
of r; a strand with one such end is rooted there (both: the better aligned, then the nearer).
Those strands are trusted. Every other strand is decided by the trusted strands near it: each
votes by the sign of the cosine between its root-to-tip direction and the candidate's; more than
60% decides, else a geometric fallback picks the end whose leaving direction agrees best with
its own r. Roots within tau_c are snapped onto the mesh (the skin point becomes the first
vertex; root_face, root_bary, root_uv set, grounded); roots farther away stay ungrounded until
completion (step III.3) exists.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from strandcap.core import HeadMesh, Strands
from strandcap.core.conventions import region_code
from strandcap.geometry import MeshQuery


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
    """

    gravity_weight: float = 0.7
    surface_mm: float = 1.0
    angle_deg: float = 30.0
    direction_mm: float = 1.0
    vote_radius_mm: float = 3.0
    vote_fraction: float = 0.6
    use_gravity: bool = True
    region: str = "beard"


def _leaving_directions(s: Strands, length_mm: float):
    """Unit directions leaving each strand from its head and from its tail: ``(S, 3)`` twice."""
    from strandcap.stages.tracing.stitching import end_tangents

    head_out, tail_out = end_tangents(s, length_mm)
    return -head_out, -tail_out  # outward at an end = opposite of leaving it into the strand


def ground_beard(
    s: Strands,
    mesh: HeadMesh,
    gravity,
    cfg: BeardGroundingConfig | None = None,
    query: MeshQuery | None = None,
) -> Strands:
    """Root-first, grounded strands (see the module docstring); strands of one point are dropped."""
    cfg = cfg or BeardGroundingConfig()
    s = s[s.counts >= 2]
    if s.n_strands == 0:
        return s
    q = query or MeshQuery(mesh)
    g = np.asarray(gravity, np.float64)
    g = g / np.linalg.norm(g)
    ends = np.concatenate([s.roots, s.tips]).astype(np.float64)
    hit = q.closest(ends)
    lam = cfg.gravity_weight if cfg.use_gravity else 0.0
    r = (1 - lam) * hit.normals + lam * g
    r /= np.linalg.norm(r, axis=1, keepdims=True)
    n = s.n_strands
    leave = np.concatenate(_leaving_directions(s, cfg.direction_mm))
    cos = np.sum(leave * r, axis=1)
    ok = (hit.distance <= cfg.surface_mm) & (cos > np.cos(np.radians(cfg.angle_deg)))
    ok_h, ok_t = ok[:n], ok[n:]
    cos_h, cos_t = cos[:n], cos[n:]
    d_h, d_t = hit.distance[:n], hit.distance[n:]
    # step III.1: one consistent end decides; both: better aligned, then nearer
    tail_root = ok_t & (~ok_h | (cos_t > cos_h) | ((cos_t == cos_h) & (d_t < d_h)))
    trusted = ok_h | ok_t
    # step III.2: trusted neighbours vote on the rest
    undecided = np.flatnonzero(~trusted)
    if undecided.size:
        tail_root[undecided] = _vote(s, trusted, tail_root, undecided, cfg, cos_h, cos_t)
    s = s.reverse(tail_root)
    root_hit_idx = np.where(tail_root, np.arange(n) + n, np.arange(n))
    face, bary = hit.faces[root_hit_idx], hit.bary[root_hit_idx]
    dist = hit.distance[root_hit_idx]
    snapped = dist <= cfg.surface_mm
    # snap: a root within tau_c gets the skin point prepended (moving the first vertex instead
    # would bend the strand's first segment by up to tau_c)
    skin_pts = hit.points[root_hit_idx].astype(np.float64)
    # continue the strand backwards to the skin when that is short: the strand then meets the
    # skin at its own angle instead of dropping along the normal to the closest point
    back = -np.where(tail_root[:, None], leave[n:], leave[:n])
    t_hit, f_hit, b_hit = q.cast(s.roots.astype(np.float64), back)
    along = snapped & np.isfinite(t_hit) & (t_hit <= 2.0 * cfg.surface_mm)
    skin_pts[along] = s.roots[along] + t_hit[along, None] * back[along]
    face = np.where(along, f_hit, face)
    bary = np.where(along[:, None], b_hit, bary)
    prepend = snapped & (dist > 0.05)
    counts = s.counts + prepend
    offsets = np.zeros(n + 1, np.int64)
    np.cumsum(counts, out=offsets[1:])
    pts = np.empty((offsets[-1], 3))
    dst = np.arange(s.n_points) + np.repeat(offsets[:-1] + prepend - s.offsets[:-1], s.counts)
    pts[dst] = s.points
    pts[offsets[:-1][prepend]] = skin_pts[prepend]
    on_skin = snapped & ~prepend
    pts[offsets[:-1][on_skin]] = skin_pts[on_skin]
    widths = colors = None
    if s.widths is not None:
        widths = np.empty(offsets[-1], np.float32)
        widths[dst] = s.widths
        widths[offsets[:-1][prepend]] = s.widths[s.offsets[:-1][prepend]]
    if s.colors is not None:
        colors = np.empty((offsets[-1], 3), np.float32)
        colors[dst] = s.colors
        colors[offsets[:-1][prepend]] = s.colors[s.offsets[:-1][prepend]]
    uv = mesh.uv_at(face, bary) if mesh.has_uvs else np.full((n, 2), np.nan)
    nan2, nan3 = np.full((n, 2), np.nan), np.full((n, 3), np.nan)
    return Strands(
        pts,
        offsets,
        root_uv=np.where(snapped[:, None], uv, nan2),
        root_face=np.where(snapped, face, -1),
        root_bary=np.where(snapped[:, None], bary, nan3),
        region=np.full(n, region_code(cfg.region)),
        grounded=snapped,
        widths=widths,
        colors=colors,
    )


def _vote(s, trusted, tail_root, undecided, cfg, cos_h, cos_t):
    """Root end (True = tail) for the undecided strands by trusted neighbours' votes."""
    mid = 0.5 * (s.roots + s.tips).astype(np.float64)
    axis = (s.tips - s.roots).astype(np.float64)
    axis /= np.maximum(np.linalg.norm(axis, axis=1, keepdims=True), 1e-12)
    t_idx = np.flatnonzero(trusted)
    fallback = cos_t[undecided] > cos_h[undecided]  # geometric fallback: normal and gravity
    if not t_idx.size:
        return fallback
    t_dir = np.where(tail_root[t_idx, None], -axis[t_idx], axis[t_idx])  # root -> tip
    tree = cKDTree(mid[t_idx])
    neigh = tree.query_ball_point(mid[undecided], cfg.vote_radius_mm, workers=-1)
    out = fallback.copy()
    for j, nb in enumerate(neigh):  # one vote tally per undecided strand
        if not nb:
            continue
        votes = t_dir[nb] @ axis[undecided[j]]
        head = np.mean(votes > 0)  # candidates agreeing with head -> tail
        if head > cfg.vote_fraction:
            out[j] = False
        elif 1 - head > cfg.vote_fraction:
            out[j] = True
    return out
