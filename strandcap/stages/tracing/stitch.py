"""Stage II.3 stitching (paper section 3.2): TipLink joins compatible strand ends under a
one-to-one matching, repeated until nothing changes (at most ``rounds`` times).

Two ends link when they are within ``link_mm``, their outward tangents are nearly opposite
(< ``angle_deg`` from anti-parallel) and the gap continues both strands (the gap direction is
within ``angle_deg`` of each outward tangent). Pairs are taken greedily by a score mixing gap
length and bending, each end at most once (one-to-one), so a crossing cannot be bridged twice.
EnclosedPrune and OverlapMerge follow in a later step.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from strandcap.core import Strands


@dataclass
class StitchConfig:
    """TipLink parameters (mm, degrees).

    Attributes:
        link_mm: largest gap bridged between two ends (chosen: a few Euler steps).
        angle_deg: largest bend allowed across a link.
        tangent_mm: how far back from an end its outward tangent is measured.
        rounds: repeat until no link is made, at most this often (paper: 30).
    """

    link_mm: float = 1.2
    angle_deg: float = 30.0
    tangent_mm: float = 0.6
    rounds: int = 30


def _end_tangents(s: Strands, tangent_mm: float):
    """Outward unit tangents at both ends: ``(head (S, 3), tail (S, 3))``."""
    heads, tails = [], []
    p = s.points.astype(np.float64)
    o = s.offsets
    # index of the point ~tangent_mm in from each end (vectorised via cumulative arc length)
    from strandcap.core import polyline

    c = polyline.cumulative_arc_length(s.points, o)
    L = c[o[1:] - 1]
    base = np.zeros(s.n_strands)
    np.cumsum(L[:-1] + 1.0, out=base[1:])
    key = c + np.repeat(base, s.counts)
    ih = np.searchsorted(key, base + np.minimum(tangent_mm, L), side="left")
    it = np.searchsorted(key, base + np.maximum(L - tangent_mm, 0.0), side="right") - 1
    ih = np.clip(ih, o[:-1] + 1, o[1:] - 1)
    it = np.clip(it, o[:-1], o[1:] - 2)
    heads = p[o[:-1]] - p[ih]
    tails = p[o[1:] - 1] - p[it]
    for t in (heads, tails):
        t /= np.maximum(np.linalg.norm(t, axis=1, keepdims=True), 1e-12)
    return heads, tails


def tip_link_round(s: Strands, cfg: StitchConfig) -> tuple[Strands, int]:
    """One TipLink round: ``(stitched strands, number of links made)``."""
    multi = s.counts >= 2
    if multi.sum() < 2:
        return s, 0
    n = s.n_strands
    head_t, tail_t = _end_tangents(s, cfg.tangent_mm)
    # end e = 2 * strand + (0 head, 1 tail)
    pos = np.empty((2 * n, 3))
    out = np.empty((2 * n, 3))
    pos[0::2], pos[1::2] = s.roots, s.tips
    out[0::2], out[1::2] = head_t, tail_t
    valid = np.repeat(multi, 2)
    idx = np.flatnonzero(valid)
    tree = cKDTree(pos[idx])
    pairs = tree.query_pairs(cfg.link_mm, output_type="ndarray")
    if not len(pairs):
        return s, 0
    a, b = idx[pairs[:, 0]], idx[pairs[:, 1]]
    keep = (a // 2) != (b // 2)
    a, b = a[keep], b[keep]
    cos_max = np.cos(np.radians(cfg.angle_deg))
    gap = pos[b] - pos[a]
    dist = np.linalg.norm(gap, axis=1)
    g = gap / np.maximum(dist, 1e-12)[:, None]
    anti = -np.sum(out[a] * out[b], 1)  # 1 when the strands continue each other
    along_a = np.where(dist > 1e-9, np.sum(g * out[a], 1), 1.0)
    along_b = np.where(dist > 1e-9, -np.sum(g * out[b], 1), 1.0)
    ok = (anti > cos_max) & (along_a > cos_max) & (along_b > cos_max)
    a, b, dist, anti = a[ok], b[ok], dist[ok], anti[ok]
    if not len(a):
        return s, 0
    score = dist / cfg.link_mm + (1.0 - anti)
    order = np.argsort(score, kind="stable")
    partner = np.full(2 * n, -1)
    for k in order.tolist():  # greedy one-to-one matching over candidate pairs
        ea, eb = a[k], b[k]
        if partner[ea] < 0 and partner[eb] < 0:
            partner[ea], partner[eb] = eb, ea
    links = int((partner >= 0).sum() // 2)
    return _assemble(s, partner), links


def _assemble(s: Strands, partner: np.ndarray) -> Strands:
    """Join strands along end links into chains (cycles are cut at one link)."""
    n = s.n_strands
    used = np.zeros(n, bool)
    chains = []
    ends_free = [i for i in range(n) if partner[2 * i] < 0 or partner[2 * i + 1] < 0]
    for start in ends_free + list(range(n)):
        if used[start]:
            continue
        # walk from the free end (or any end for a cycle)
        enter = 0 if partner[2 * start] < 0 else (1 if partner[2 * start + 1] < 0 else 0)
        chain, cur, end_in = [], start, enter
        while cur >= 0 and not used[cur]:
            used[cur] = True
            forward = end_in == 0  # entered at the head: keep order
            chain.append((cur, forward))
            exit_end = 2 * cur + (1 if forward else 0)
            nxt = partner[exit_end]
            if nxt < 0:
                break
            cur, end_in = nxt // 2, nxt % 2
        chains.append(chain)
    polys = []
    for chain in chains:
        parts = [s.strand(i) if fwd else s.strand(i)[::-1] for i, fwd in chain]
        polys.append(np.concatenate(parts))
    return Strands.from_list(polys)


def stitch(s: Strands, cfg: StitchConfig | None = None) -> Strands:
    """Repeat TipLink until no link is made or ``cfg.rounds`` rounds have run."""
    cfg = cfg or StitchConfig()
    for _ in range(cfg.rounds):
        s, links = tip_link_round(s, cfg)
        if links == 0:
            break
    return s
