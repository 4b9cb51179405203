"""Pieces every grounding rule shares (paper section 3.3): leaving directions at the ends,
trusted-neighbour voting (step III.2), snapping roots onto the mesh, and completion of flying
strands by parallel translation along a trusted neighbour (step III.3).

Every function is vectorised over strands: one batched KD-tree query, one batched closest-point
or ray query, and numpy index arithmetic for the ragged results.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from scipy.spatial import cKDTree

from strandcap.core import HeadMesh, Strands, polyline
from strandcap.geometry import MeshQuery


@dataclass
class CompletionConfig:
    """Step III.3: completion of flying strands.

    Attributes:
        search_mm: trusted strand points within this radius of a flying root are candidates
            (the paper gives none; chosen 3 mm, a few strand spacings in a dense beard).
        neighbours: at most this many nearest trusted points are compared (batched query).
        max_grow_mm: d_max, the longest path grown toward the skin (paper gives none; 8 mm,
            about the depth of a dense beard over the skin). A strand that needs more is dropped.
        reconnect_mm: before growing, a flying strand whose root continues a grounded
            strand's tip (gap up to this, bends within reconnect_deg) is joined onto it: the
            "reconnect to a root-connected set" the paper uses in stage IV, applied here too
            (beyond the paper; 0 turns it off). Tracing breaks strands at crossings and gaps
            wider than TipLink bridges, and the outer piece is then a flying strand.
        reconnect_deg: largest bend across a reconnection.
        snap_mm: a grown path that does not cross the mesh but ends within this of it is
            rooted at the mesh point closest to its end (beyond the paper, which drops it; 0,
            the default, drops it). The followed neighbour's root runs along a thin edge such
            as the lid margin, so its translated copy can pass beside the skin instead of into
            it; the eyelash preset uses 0.8 mm, its proximity radius.
        retry_reversed: a flying strand that finds no aligned trusted neighbour at its root,
            or whose grown path does not reach the skin, is grown once more from its other end
            before it is dropped (beyond the paper, which drops it). Where every trusted
            neighbour runs against the root chosen by step III.2, that choice is what failed:
            the vote had few voters (a lash piece whose midpoint lies among the lashes' tips)
            and the nearer-end fallback picked the tip, which curls back toward the lid. On the
            four stage-I-like eyelash grooms of ``bench_tracing.py subjects`` the mean SC at
            0.5 mm rose 0.9894 -> 0.9900 (F1 up at every threshold, root accuracy unchanged);
            on the three dense beards 0.9913 -> 0.9915 at 1 mm, F1 up; eyebrows and the
            5,000-hair long beard unchanged (twenty-eighth session). False: the paper's drop.
        own_direction_mm: a flying strand that neither end could complete, with its root
            within this distance of the mesh, is snapped as :func:`snap_roots` snaps: where its
            own leaving direction, continued backwards, meets the mesh (0: off, the default,
            and the paper's drop). The eyelash preset uses
            2 mm: a lash traced from 1-1.5 mm above the lid margin, where its root stretch had
            no Gaussians, has neighbours whose translated copies pass beside the thin margin;
            the lash itself points at it. Eyelash SC at 0.5 mm 0.9900 -> 0.9905 with
            retry_reversed (seed 1: 0.9871 -> 0.9893, one 5.9 mm lash kept); on the dense
            beards it added stray strands (F1 at 0.5 mm -0.0003), so beards keep it off.
        enabled: False keeps flying strands ungrounded instead of completing or dropping them.
    """

    search_mm: float = 3.0
    neighbours: int = 24
    max_grow_mm: float = 8.0
    reconnect_mm: float = 3.0
    reconnect_deg: float = 30.0
    snap_mm: float = 0.0
    retry_reversed: bool = True
    own_direction_mm: float = 0.0
    enabled: bool = True


def leaving_directions(s: Strands, length_mm: float) -> tuple[np.ndarray, np.ndarray]:
    """Unit direction in which each strand leaves its head and its tail, into the strand,
    measured over ``length_mm``: ``(head (S, 3), tail (S, 3))``. (Root -> tip when that end is
    the root.)"""
    from strandcap.stages.tracing.stitching import end_tangents

    head_out, tail_out = end_tangents(s, length_mm)
    return -head_out, -tail_out


def vote_roots(
    s: Strands,
    trusted: np.ndarray,
    tail_root: np.ndarray,
    undecided: np.ndarray,
    radius_mm: float,
    fraction: float,
    fallback: np.ndarray,
) -> np.ndarray:
    """Step III.2: root end (True = tail) of the ``undecided (U,)`` strands.

    Args:
        s: the strands, in their traced order.
        trusted: ``(S,)`` bool, strands whose root is already known.
        tail_root: ``(S,)`` bool, the known root end of the trusted strands.
        undecided: ``(U,)`` indices to decide.
        radius_mm: trusted strands with their midpoint this close vote.
        fraction: share of the votes that decides (paper: 0.6).
        fallback: ``(U,)`` bool, the answer where the vote is not decisive or nobody votes.

    Each trusted neighbour votes by the sign of the cosine between its root -> tip axis and the
    candidate's head -> tail axis.
    """
    out = np.asarray(fallback, bool).copy()
    t_idx = np.flatnonzero(trusted)
    if not t_idx.size or not undecided.size:
        return out
    mid = 0.5 * (s.roots + s.tips).astype(np.float64)
    axis = (s.tips - s.roots).astype(np.float64)
    axis /= np.maximum(np.linalg.norm(axis, axis=1, keepdims=True), 1e-12)
    t_dir = np.where(tail_root[t_idx, None], -axis[t_idx], axis[t_idx])
    tree = cKDTree(mid[t_idx])
    pairs = tree.query_ball_point(mid[undecided], radius_mm, workers=-1)
    # flatten the ragged neighbour lists to tally every candidate's votes at once
    lens = np.fromiter((len(p) for p in pairs), np.int64, len(pairs))
    if not lens.sum():
        return out
    nb = np.fromiter((j for p in pairs for j in p), np.int64, int(lens.sum()))
    cand = np.repeat(np.arange(undecided.size), lens)
    agree = np.einsum("nd,nd->n", t_dir[nb], axis[undecided[cand]]) > 0
    n_head = np.bincount(cand, weights=agree, minlength=undecided.size)
    share_head = n_head / np.maximum(lens, 1)
    voted = lens > 0
    out[voted & (share_head > fraction)] = False
    out[voted & (1.0 - share_head > fraction)] = True
    return out


def prepend_points(s: Strands, extra: np.ndarray, extra_counts: np.ndarray) -> Strands:
    """Put ``extra_counts[i]`` points of ``extra (E, 3)`` (in order, strand after strand) before
    strand ``i``'s first point. Prepended points copy the old root's width and colour."""
    extra_counts = np.asarray(extra_counts, np.int64)
    counts = s.counts + extra_counts
    offsets = np.zeros(s.n_strands + 1, np.int64)
    np.cumsum(counts, out=offsets[1:])
    e_off = np.zeros(s.n_strands + 1, np.int64)
    np.cumsum(extra_counts, out=e_off[1:])
    dst = np.arange(s.n_points) + np.repeat(offsets[:-1] + extra_counts - s.offsets[:-1], s.counts)
    e_dst = np.arange(e_off[-1]) + np.repeat(offsets[:-1] - e_off[:-1], extra_counts)
    pts = np.empty((offsets[-1], 3), np.float32)
    pts[dst] = s.points
    pts[e_dst] = extra
    kw = {}
    src_root = np.repeat(s.offsets[:-1], extra_counts)
    for k in ("widths", "colors"):
        v = getattr(s, k)
        if v is not None:
            out = np.empty((offsets[-1], *v.shape[1:]), v.dtype)
            out[dst] = v
            out[e_dst] = v[src_root]
            kw[k] = out
    return s.replace(points=pts, offsets=offsets, **kw)


def snap_roots(
    s: Strands,
    mesh: HeadMesh,
    query: MeshQuery,
    max_mm: float,
    direction_mm: float = 1.0,
    along_factor: float = 8.0,
) -> Strands:
    """Snap root-first strands whose root lies within ``max_mm`` of the mesh onto it.

    The skin point is where the strand, continued backwards from its root along its leaving
    direction, meets the mesh (if that is at most ``along_factor`` times the distance to the
    closest mesh point and the way there never rises from the skin, ``CONTINUATION_SLACK_MM``),
    else the closest mesh point: a strand then meets the skin at its own angle instead of
    dropping along the normal. The skin point becomes the new first vertex
    (the old root stays, unless it is within 0.05 mm of the skin, where it is replaced).
    Snapped strands get root_face, root_bary, root_uv and ``grounded``; the others keep what
    they had.
    """
    n = s.n_strands
    if n == 0:
        return s
    roots = s.roots.astype(np.float64)
    hit = query.closest(roots)
    snapped = hit.distance <= max_mm
    skin = hit.points.astype(np.float64)
    face, bary = hit.faces.copy(), hit.bary.astype(np.float64)
    back = -leaving_directions(s, direction_mm)[0]
    t_hit, f_hit, b_hit = query.cast(roots, back)
    # a strand lying along the skin would run far before meeting it: the continuation is taken
    # while it is at most along_factor times the straight drop to the closest point (8: strands
    # leaving the skin at 7 deg or more; measured on the synthetic eyebrow, F1 at 0.5 mm 0.963
    # with 2, 0.974 with 8, where a flat drop adds a segment across the hair)
    reach = along_factor * np.maximum(hit.distance, 0.05)
    along = snapped & np.isfinite(t_hit) & (t_hit <= reach)
    along[along] = _stays_by_the_skin(roots[along], back[along], t_hit[along], hit.distance[along], query)
    skin[along] = roots[along] + t_hit[along, None] * back[along]
    face[along] = f_hit[along]
    bary[along] = b_hit[along]
    gap = np.where(along, t_hit, hit.distance)
    prepend = snapped & (gap > 0.05)
    on_skin = snapped & ~prepend
    pts = s.points.copy()
    pts[s.offsets[:-1][on_skin]] = skin[on_skin]
    out = prepend_points(s.replace(points=pts), skin[prepend], prepend.astype(np.int64))
    return _set_roots(out, snapped, face, bary, mesh)


#: a root's continuation to the skin (``snap_roots``) is taken only while it stays within the
#: root's distance of the mesh plus this (mm), checked at ``CONTINUATION_SAMPLES`` points along it
CONTINUATION_SLACK_MM = 0.25
CONTINUATION_SAMPLES = 16


def _stays_by_the_skin(start, direction, length, start_distance, query: MeshQuery) -> np.ndarray:
    """``(K,)`` whether each straight continuation (``start (K, 3)`` + t ``direction (K, 3)``,
    t in [0, ``length (K,)``] mm) stays within its start's distance of the mesh
    (``start_distance (K,)``) plus ``CONTINUATION_SLACK_MM``. Toward flat or convex skin the
    distance only falls; a continuation that rises from it crosses a hollow or a gap. On the
    synthetic full face a lash piece 1.7 mm under the brow, continued backwards, met the lower
    lid 13 mm away, across the open eye, 4.1 mm over the eyeball at its middle (thirty-seventh
    session); the closest skin point is the root there."""
    if not len(start):
        return np.zeros(0, bool)
    t = np.linspace(0.0, 1.0, CONTINUATION_SAMPLES + 2)[1:-1]
    pts = start[:, None, :] + (t[None, :, None] * length[:, None, None]) * direction[:, None, :]
    d = query.closest(pts.reshape(-1, 3)).distance.reshape(len(start), -1)
    return np.all(d <= start_distance[:, None] + CONTINUATION_SLACK_MM, axis=1)


def _set_roots(s: Strands, mask: np.ndarray, face: np.ndarray, bary: np.ndarray, mesh: HeadMesh) -> Strands:
    root_face = s.root_face.copy()
    root_bary = s.root_bary.copy()
    root_uv = s.root_uv.copy()
    grounded = s.grounded.copy()
    root_face[mask] = face[mask]
    root_bary[mask] = bary[mask]
    if mesh.has_uvs and mask.any():
        root_uv[mask] = mesh.uv_at(face[mask], bary[mask])
    grounded[mask] = True
    return s.replace(root_face=root_face, root_bary=root_bary, root_uv=root_uv, grounded=grounded)


def reconnect_flying(
    s: Strands, cfg: CompletionConfig, direction_mm: float = 1.0, rounds: int = 4
) -> Strands:
    """Join flying (ungrounded) strands onto grounded strands whose tip they continue.

    Candidate pairs (grounded tip, flying root) lie within ``reconnect_mm``; the tip's outward
    direction, the flying strand's leaving direction and the gap between them must agree within
    ``reconnect_deg``. Pairs are accepted when each is the other's best (gap plus bend), in
    ``rounds`` vectorised rounds (a joined strand's new tip can take another piece next round).
    """
    from strandcap.stages.tracing.stitching import end_tangents

    if cfg.reconnect_mm <= 0:
        return s
    cos_max = np.cos(np.radians(cfg.reconnect_deg))
    for _ in range(rounds):
        gi, fi = np.flatnonzero(s.grounded), np.flatnonzero(~s.grounded)
        if not gi.size or not fi.size:
            return s
        _, tail_out = end_tangents(s, direction_mm)
        into = leaving_directions(s, direction_mm)[0]
        tips, roots = s.tips[gi].astype(np.float64), s.roots[fi].astype(np.float64)
        pairs = cKDTree(roots).query_ball_point(tips, cfg.reconnect_mm, workers=-1)
        lens = np.fromiter((len(p) for p in pairs), np.int64, len(pairs))
        if not lens.sum():
            return s
        a = np.repeat(np.arange(gi.size), lens)  # index into gi
        b = np.fromiter((j for p in pairs for j in p), np.int64, int(lens.sum()))  # into fi
        gap = roots[b] - tips[a]
        dist = np.linalg.norm(gap, axis=1)
        unit = gap / np.maximum(dist, 1e-12)[:, None]
        t_out, f_in = tail_out[gi[a]], into[fi[b]]
        bend = np.sum(t_out * f_in, 1)
        ok = bend > cos_max
        ok &= (dist < 1e-6) | ((np.sum(unit * t_out, 1) > cos_max) & (np.sum(unit * f_in, 1) > cos_max))
        a, b, dist, bend = a[ok], b[ok], dist[ok], bend[ok]
        if not a.size:
            return s
        score = dist / cfg.reconnect_mm + (1.0 - bend)
        best_a = np.full(gi.size, np.inf)
        best_b = np.full(fi.size, np.inf)
        np.minimum.at(best_a, a, score)
        np.minimum.at(best_b, b, score)
        take = (score == best_a[a]) & (score == best_b[b])
        a, b = a[take], b[take]
        _, first = np.unique(a, return_index=True)  # ties: one partner each
        a, b = a[first], b[first]
        _, first = np.unique(b, return_index=True)
        a, b = a[first], b[first]
        if not a.size:
            return s
        s = _join(s, gi[a], fi[b])
    return s


def _join(s: Strands, head: np.ndarray, tail: np.ndarray) -> Strands:
    """Strand ``head[i]`` followed by strand ``tail[i]``, keeping ``head[i]``'s root attributes;
    the other strands unchanged (joined strands take the heads' places)."""
    order = np.arange(s.n_strands)
    gone = np.zeros(s.n_strands, bool)
    gone[tail] = True
    keep = order[~gone]
    partner = np.full(s.n_strands, -1)
    partner[head] = tail
    counts = s.counts[keep] + np.where(partner[keep] >= 0, s.counts[np.maximum(partner[keep], 0)], 0)
    offsets = np.zeros(keep.size + 1, np.int64)
    np.cumsum(counts, out=offsets[1:])
    pidx_a, _ = polyline.gather_index(s.offsets, keep)
    dst_a = np.arange(pidx_a.size) + np.repeat(
        offsets[:-1] - np.cumsum(np.r_[0, s.counts[keep][:-1]]), s.counts[keep]
    )
    joined = keep[partner[keep] >= 0]
    pidx_b, _ = polyline.gather_index(s.offsets, partner[joined])
    slot = np.searchsorted(keep, joined)
    base_b = offsets[slot] + s.counts[joined]
    dst_b = np.arange(pidx_b.size) + np.repeat(
        base_b - np.cumsum(np.r_[0, s.counts[partner[joined]][:-1]]), s.counts[partner[joined]]
    )
    src = np.empty(offsets[-1], np.int64)
    src[dst_a] = pidx_a
    src[dst_b] = pidx_b
    kw = {k: getattr(s, k)[keep] for k in ("root_uv", "root_face", "root_bary", "region", "grounded")}
    for k in ("widths", "colors"):
        v = getattr(s, k)
        kw[k] = None if v is None else v[src]
    return Strands(s.points[src], offsets, **kw)


def _reconnect_and_split(s: Strands, cfg: CompletionConfig, direction_mm: float):
    """Shared start of completion: ``(result, None, None)`` when nothing is left to grow,
    else ``(None, trusted strands, flying strands)`` after reconnection."""
    if not cfg.enabled or s.grounded.all():
        return (s, 0), None, None
    s = reconnect_flying(s, cfg, direction_mm)
    flying = ~s.grounded
    if not flying.any():
        return (s, 0), None, None
    trusted, fly = s[~flying], s[flying]
    if trusted.n_strands == 0:
        return (trusted, fly.n_strands), None, None
    return None, trusted, fly


def complete_flying(
    s: Strands,
    mesh: HeadMesh,
    query: MeshQuery,
    cfg: CompletionConfig | None = None,
    direction_mm: float = 1.0,
) -> tuple[Strands, int]:
    """Step III.3 on root-first strands: ``(strands, number dropped)``.

    For every ungrounded strand, among the grounded (trusted) strands' points within
    ``search_mm`` of its root, take the one whose root -> tip tangent is best aligned with the
    strand's leaving direction (cosine > 0, i.e. within 90 deg). From there follow that
    trusted strand's step vectors in reverse, translated to the flying root, for at most
    ``max_grow_mm`` of arc, then continue along the trusted root's direction with what is left
    of the budget; the first crossing of the mesh becomes the new root. Strands with no valid
    neighbour, or that do not reach the skin within d_max, are tried again from their other end
    (``cfg.retry_reversed``), then rooted along their own direction (``cfg.own_direction_mm``);
    the rest are dropped. Grounded strands come first in the result, then the completed ones.
    """
    return _complete(s, mesh, query, cfg or CompletionConfig(), direction_mm, _grow_fast)


def _complete(s: Strands, mesh: HeadMesh, query: MeshQuery, cfg: CompletionConfig, direction_mm: float, grow):
    """Reconnection, then ``grow(trusted, fly, mesh, query, cfg, direction_mm) -> (completed,
    done (F,) bool)`` on the flying strands, their reversed retry and the own-direction roots."""
    done, trusted, fly = _reconnect_and_split(s, cfg, direction_mm)
    if done is not None:
        return done
    index = _Trusted(trusted)  # built once for both growing passes
    out, ok = grow(index, fly, mesh, query, cfg, direction_mm)
    parts, left = [trusted, out], fly[~ok]
    if cfg.retry_reversed and left.n_strands:
        out, ok = grow(index, left.reverse(), mesh, query, cfg, direction_mm)
        parts.append(out)
        left = left[~ok]
    if cfg.own_direction_mm > 0 and left.n_strands:  # step III.1's snap, reaching further
        out = snap_roots(left, mesh, query, cfg.own_direction_mm, direction_mm)
        parts.append(out[out.grounded])
        left = left[~out.grounded]
    return Strands.concatenate(parts), int(left.n_strands)


class _Trusted:
    """The trusted strands as completion reads them: ``points (P, 3)`` and ``tangents (P, 3)``
    float64, per point its ``strand``, its strand's first point ``start`` and its arc length
    ``arc`` (mm), and a KD-tree of the points, each computed on first use."""

    def __init__(self, strands: Strands):
        self.strands = strands

    @cached_property
    def points(self) -> np.ndarray:
        return self.strands.points.astype(np.float64)

    @cached_property
    def tangents(self) -> np.ndarray:
        return self.strands.tangents().astype(np.float64)

    @cached_property
    def strand(self) -> np.ndarray:
        return polyline.strand_index(self.strands.offsets)

    @cached_property
    def start(self) -> np.ndarray:
        return self.strands.offsets[:-1][self.strand]

    @cached_property
    def arc(self) -> np.ndarray:
        return polyline.cumulative_arc_length(self.strands.points, self.strands.offsets)

    @cached_property
    def tree(self) -> cKDTree:
        return cKDTree(self.points)


def _grow_fast(
    trusted: _Trusted,
    fly: Strands,
    mesh: HeadMesh,
    query: MeshQuery,
    cfg: CompletionConfig,
    direction_mm: float,
):
    """The vectorised growing of :func:`complete_flying`: ``(completed strands, done (F,))``."""
    tp, tt, t_arc = trusted.points, trusted.tangents, trusted.arc
    t_strand, t_start = trusted.strand, trusted.start
    p0 = fly.roots.astype(np.float64)
    d0 = leaving_directions(fly, direction_mm)[0]
    k = min(cfg.neighbours, len(tp))
    dist, idx = trusted.tree.query(p0, k=k, distance_upper_bound=cfg.search_mm, workers=-1)
    dist, idx = dist.reshape(len(p0), k), idx.reshape(len(p0), k)
    valid = np.isfinite(dist)
    idx_c = np.where(valid, idx, 0)
    cos = np.einsum("nkd,nd->nk", tt[idx_c], d0)
    cos[~valid] = -np.inf
    best = np.argmax(cos, axis=1)
    has = cos[np.arange(len(p0)), best] > 0.0
    kp = idx_c[np.arange(len(p0)), best]  # the followed point on the trusted strand
    # reverse steps available within d_max: points m = kp-1 ... m_min of the trusted strand
    start = t_start[kp]
    lo = np.searchsorted(
        t_arc + t_strand * 1e9, (t_arc[kp] - cfg.max_grow_mm) + t_strand[kp] * 1e9, side="left"
    )
    m_min = np.maximum(lo, start)
    n_path = np.where(has, kp - m_min, 0)
    cand = np.repeat(np.arange(len(p0)), n_path)
    within = np.arange(n_path.sum()) - np.repeat(np.cumsum(n_path) - n_path, n_path)
    m = kp[cand] - 1 - within
    path = p0[cand] + tp[m] - tp[kp[cand]]
    # segments: p0 -> path[0] -> ... -> path[-1] -> extrapolation along the trusted root direction
    seg_from = np.where((within == 0)[:, None], p0[cand], np.roll(path, 1, axis=0))
    used = np.where(has, t_arc[kp] - t_arc[m_min], 0.0)
    last = np.where((n_path > 0)[:, None], p0 + tp[m_min] - tp[kp], p0)
    ext_dir = -tt[np.where(has, m_min, 0)]
    ext_len = np.where(has, np.maximum(cfg.max_grow_mm - used, 0.0), 0.0)
    seg_o = np.concatenate([seg_from, last])
    seg_d = np.concatenate([path - seg_from, ext_dir * ext_len[:, None]])
    seg_cand = np.concatenate([cand, np.arange(len(p0))])
    seg_rank = np.concatenate([within, n_path])  # order along the grown path
    seg_len = np.linalg.norm(seg_d, axis=1)
    live = seg_len > 1e-9
    t_hit = np.full(len(seg_o), np.inf)
    f_hit = np.full(len(seg_o), -1, np.int64)
    b_hit = np.zeros((len(seg_o), 3))
    if live.any():
        unit = seg_d[live] / seg_len[live, None]
        t_hit[live], f_hit[live], b_hit[live] = query.cast(seg_o[live], unit)
    hits = np.flatnonzero(live & (t_hit <= seg_len))
    first = np.full(len(p0), np.iinfo(np.int64).max)
    np.minimum.at(first, seg_cand[hits], seg_rank[hits])
    done = has & (first < np.iinfo(np.int64).max)
    snapped = np.zeros(len(p0), bool)
    if cfg.snap_mm > 0 and (has & ~done).any():
        miss = np.flatnonzero(has & ~done)
        near = query.closest(last[miss])
        ok = near.distance <= cfg.snap_mm
        snapped[miss[ok]] = True
        first[miss[ok]] = n_path[miss[ok]]  # the whole path, then the snapped root
        snap_root, snap_face, snap_bary = near.points[ok], near.faces[ok], near.bary[ok]
    # the winning segment of each completed strand (snapped ones: their extension, unused)
    done |= snapped
    order = np.lexsort((seg_rank, seg_cand))
    seg_start = np.searchsorted(seg_cand[order], np.arange(len(p0)))
    win = order[seg_start[done] + first[done]]
    t_win = np.where(np.isfinite(t_hit[win]), t_hit[win], 0.0)  # inf only where snapped
    root = seg_o[win] + (t_win / np.maximum(seg_len[win], 1e-12))[:, None] * seg_d[win]
    f_root, b_root = f_hit[win], b_hit[win]
    if snapped.any():
        at = snapped[done]
        root[at], f_root[at], b_root[at] = snap_root, snap_face, snap_bary
    # new points per completed strand: root, then path[first-1], ..., path[0]
    n_new = np.zeros(len(p0), np.int64)
    n_new[done] = first[done] + 1
    c_idx = np.flatnonzero(done)
    fly = fly[c_idx]
    n_new = n_new[c_idx]
    path_start = np.cumsum(n_path) - n_path
    rel = np.arange(n_new.sum()) - np.repeat(np.cumsum(n_new) - n_new, n_new)  # 0 = new root
    src = np.repeat(path_start[c_idx] + first[c_idx], n_new) - rel  # path index, rel >= 1
    padded = np.concatenate([path, np.zeros((1, 3))])  # src of rel == 0 may point past the end
    extra = np.where((rel == 0)[:, None], np.repeat(root, n_new, axis=0), padded[np.clip(src, 0, len(path))])
    out = prepend_points(fly, extra, n_new)
    out = _set_roots(out, np.ones(out.n_strands, bool), f_root, b_root, mesh)
    return out, done


def complete_flying_reference(
    s: Strands,
    mesh: HeadMesh,
    query: MeshQuery,
    cfg: CompletionConfig | None = None,
    direction_mm: float = 1.0,
) -> tuple[Strands, int]:
    """Plain per-strand, per-step version of :func:`complete_flying`'s growing (for tests;
    reconnection, the reversed retry and the own-direction roots run as there)."""
    return _complete(s, mesh, query, cfg or CompletionConfig(), direction_mm, _grow_reference)


def _grow_reference(
    trusted: _Trusted,
    fly: Strands,
    mesh: HeadMesh,
    query: MeshQuery,
    cfg: CompletionConfig,
    direction_mm: float,
):
    """Per strand, per step: ``(completed strands, done (F,) bool)`` as :func:`_grow_fast`."""
    tp, tt, offsets = trusted.points, trusted.tangents, trusted.strands.offsets
    d0_all = leaving_directions(fly, direction_mm)[0]
    done = []
    for i in range(fly.n_strands):
        p0, d0 = fly.roots[i].astype(np.float64), d0_all[i]
        dist = np.linalg.norm(tp - p0, axis=1)
        near = np.argsort(dist, kind="stable")[: cfg.neighbours]
        near = near[dist[near] <= cfg.search_mm]
        if not near.size:
            continue
        cos = tt[near] @ d0
        if cos.max() <= 0:
            continue
        kp = int(near[np.argmax(cos)])
        j = int(np.searchsorted(offsets, kp, side="right") - 1)
        start = int(offsets[j])
        grown, p, budget, m, hit = [], p0, cfg.max_grow_mm, kp, None
        while m > start:  # reverse steps of the trusted strand, translated to p0
            step = tp[m - 1] - tp[m]
            length = float(np.linalg.norm(step))
            if length > budget + 1e-9:
                break
            budget -= length
            t, f, b = query.cast(p[None], (step / max(length, 1e-12))[None])
            if t[0] <= length:
                hit = (p + t[0] * step / max(length, 1e-12), f[0], b[0])
                break
            p = p + step
            grown.append(p)
            m -= 1
        if hit is None and budget > 1e-9:  # on along the trusted strand's direction
            d = -tt[m]
            t, f, b = query.cast(p[None], d[None])
            if t[0] <= budget:
                hit = (p + t[0] * d, f[0], b[0])
        if hit is None and cfg.snap_mm > 0:  # ends beside the skin: root at its closest point
            near = query.closest(p[None])
            if near.distance[0] <= cfg.snap_mm:
                hit = (near.points[0], near.faces[0], near.bary[0])
        if hit is None:
            continue
        pts = np.concatenate([[hit[0]], grown[::-1], fly.strand(i)])
        done.append((i, pts, hit[1], hit[2]))
    ok = np.zeros(fly.n_strands, bool)
    if not done:
        return fly[np.flatnonzero(ok)], ok
    idx = np.array([d[0] for d in done])
    ok[idx] = True
    out = fly[idx]
    n_new = np.array([len(d[1]) for d in done]) - out.counts
    extra = np.concatenate([d[1][:n] for d, n in zip(done, n_new, strict=True)])
    out = prepend_points(out, extra, n_new)
    face = np.array([d[2] for d in done], np.int64)
    bary = np.array([d[3] for d in done], np.float64)
    out = _set_roots(out, np.ones(out.n_strands, bool), face, bary, mesh)
    return out, ok
