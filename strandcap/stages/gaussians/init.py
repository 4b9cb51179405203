"""Stage I initialisation: Gaussians inside the mattes' visual hull, outside the mesh, within a
region-dependent distance of it (DESIGN.md); optionally also under the skin (``subsurface``,
a plain 3DGS's initialisation, for the gate ablation)."""

from __future__ import annotations

import numpy as np

from strandcap.core import Capture
from strandcap.stages.gaussians.config import InitConfig


def visible_in_matte(
    points: np.ndarray, capture: Capture, mattes, depth_maps, threshold: float, slack_mm=1.0
):
    """Per point: how many views see it unoccluded, and in how many of those it falls outside
    the matte. ``points (N, 3)``; returns ``(seen (N,), outside (N,))`` int."""
    seen = np.zeros(len(points), np.int64)
    outside = np.zeros(len(points), np.int64)
    cams = capture.cameras
    for i in range(len(cams)):
        uv, z = cams.project(points, i)
        h, w = mattes[i].shape
        ok = np.isfinite(uv).all(1) & (z > 0)
        px = np.where(ok, np.floor(uv[:, 0]), -1).astype(np.int64)
        py = np.where(ok, np.floor(uv[:, 1]), -1).astype(np.int64)
        ok &= (px >= 0) & (px < w) & (py >= 0) & (py < h)
        idx = np.flatnonzero(ok)
        vis = z[idx] <= depth_maps[i][py[idx], px[idx]] + slack_mm
        idx = idx[vis]
        seen[idx] += 1
        outside[idx] += mattes[i][py[idx], px[idx]] < threshold
    return seen, outside


def init_gaussians(
    capture: Capture,
    mattes: list[np.ndarray],
    depth_maps: list[np.ndarray],
    cfg: InitConfig,
    rng: np.random.Generator,
    views: list[int] | None = None,
) -> dict[str, np.ndarray]:
    """Initial parameters as numpy arrays: means ``(N, 3)``, quats ``(N, 4)``, log_scales
    ``(N, 3)``, opacity_logits ``(N,)``, colors ``(N, 3)`` (linear in [0, 1]).

    Candidates are drawn on the mesh faces that fall inside some matte, lifted along the normal
    by U(min, max) distance; a candidate survives if at least two views see it and every view
    that sees it unoccluded finds it inside the matte (the visual hull).
    """
    mesh = capture.mesh
    views = list(range(len(capture.views))) if views is None else list(views)
    sub = _subset(capture, views)
    ms = [mattes[i] for i in views]
    ds = [depth_maps[i] for i in views]
    tri = mesh.triangles()
    centroids = tri.mean(1)
    seen, outside = visible_in_matte(centroids, sub, ms, ds, cfg.matte_threshold, slack_mm=2.0)
    in_matte = (seen - outside) > 0
    faces = np.flatnonzero(in_matte)
    if not faces.size:
        raise ValueError(
            "no part of the head mesh falls inside the mattes: are mattes and cameras consistent?"
        )
    area = mesh.face_areas()[faces]
    n_cand = cfg.count * cfg.candidates_factor
    budget = cfg.count * max(cfg.max_candidates_factor, cfg.candidates_factor)
    # a mesh-agnostic hull (no occlusion by the head) for the plain-3DGS initialisation
    hull_depth = [np.full_like(d, np.inf) for d in ds] if cfg.subsurface else ds
    depth = cfg.max_distance_mm if cfg.subsurface_mm is None else cfg.subsurface_mm
    low = -depth if cfg.subsurface else cfg.min_distance_mm
    kept, n_kept, drawn = [], 0, 0
    # batch after batch until ``count`` are kept: thin hair standing off the skin (lashes)
    # fills a far smaller share of the sampled shell than hair lying on it
    while n_kept < cfg.count and drawn < budget:
        f = faces[rng.choice(faces.size, n_cand, p=area / area.sum())]
        r1, r2 = rng.random(n_cand), rng.random(n_cand)
        s = np.sqrt(r1)
        bary = np.stack([1 - s, s * (1 - r2), s * r2], 1)
        pts = mesh.point_at(f, bary)
        nrm = mesh.normal_at(f, bary)
        lift = rng.uniform(low, cfg.max_distance_mm, n_cand)
        pts = pts + lift[:, None] * nrm
        seen, outside = visible_in_matte(pts, sub, ms, hull_depth, cfg.matte_threshold)
        kept.append(pts[(seen >= 2) & (outside == 0)])
        n_kept += len(kept[-1])
        drawn += n_cand
    means = np.concatenate(kept)
    if len(means) > cfg.count:
        means = means[rng.choice(len(means), cfg.count, replace=False)]
    if len(means) < 100:
        raise ValueError(
            f"only {len(means)} initial Gaussians fit inside the mattes' visual hull; check the mattes"
        )
    n = len(means)
    quats = rng.normal(size=(n, 4))
    quats /= np.linalg.norm(quats, axis=1, keepdims=True)
    log_scales = np.log(np.tile([cfg.scale_mm, cfg.scale_mm / 4, cfg.scale_mm / 4], (n, 1)))
    colors = _mean_colour(means, sub, ds)
    return {
        "means": means.astype(np.float32),
        "quats": quats.astype(np.float32),
        "log_scales": log_scales.astype(np.float32),
        "opacity_logits": np.full(n, np.log(0.1 / 0.9), np.float32),
        "colors": colors.astype(np.float32),
    }


def _subset(capture: Capture, views: list[int]):
    """A light object with the cameras of ``views`` (only ``cameras`` is used)."""
    from types import SimpleNamespace

    from strandcap.core import Cameras

    c = capture.cameras
    cams = Cameras(c.viewmats[views], c.Ks[views], c.widths[views], c.heights[views])
    return SimpleNamespace(cameras=cams, views=[capture.views[i] for i in views])


def _mean_colour(points, sub, depth_maps):
    acc = np.zeros((len(points), 3))
    cnt = np.zeros(len(points))
    for i, v in enumerate(sub.views):
        uv, z = sub.cameras.project(points, i)
        h, w = v.image.shape[:2]
        px = np.clip(np.nan_to_num(uv[:, 0], nan=-1).astype(np.int64), 0, w - 1)
        py = np.clip(np.nan_to_num(uv[:, 1], nan=-1).astype(np.int64), 0, h - 1)
        vis = np.isfinite(uv).all(1) & (z <= depth_maps[i][py, px] + 1.0)
        acc[vis] += v.image[py[vis], px[vis], :3]
        cnt[vis] += 1
    return np.where(cnt[:, None] > 0, acc / np.maximum(cnt, 1)[:, None], 0.3)
