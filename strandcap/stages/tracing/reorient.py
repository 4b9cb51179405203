"""Stage II.0 (strandcap's addition): strand directions triangulated from the orientation maps.

Stage I aligns each Gaussian with the 2D orientation maps through its loss, but once a pixel
spans several hairs (a coarse footprint) the Gaussians are sub-pixel blobs whose long axis the
loss barely constrains: on the 512 px eyebrow demo the median angle between a kept Gaussian's
axis and the nearest ground-truth hair is 35 deg, and the tracer follows those axes faithfully.
The maps themselves stay accurate (about 10 deg median error), so each Gaussian's direction is
re-estimated from them by multi-view line triangulation, as multi-view hair capture does
(Nam et al., "Strand-accurate multi-view hair capture", CVPR 2019; LPMVS):

- in view v the Gaussian's centre projects to pixel x with map angle theta and confidence c;
  a 3D direction d seen there along theta lies in the plane through the camera centre spanned
  by the rays through x and x + (cos theta, sin theta); n_v is that plane's unit normal;
- views where the centre is hidden by the skin (depth gate, paper eq. 1), outside the image,
  outside the hair matte, or of low confidence are skipped;
- d minimises sum_v w_v (n_v . d)^2 plus an optional pull toward a, the Gaussian's own axis:
  the eigenvector of M = sum_v w_v n_v n_v^T / sum_v w_v + prior (I - a a^T) with the smallest
  eigenvalue; w_v = c_v / median confidence of the view's hair pixels;
- a Gaussian seen usefully by fewer than ``min_views`` views, or whose planes do not pin a
  direction (second-smallest eigenvalue below ``min_conditioning``), keeps its own axis.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from strandcap.core import Cameras


@dataclass
class OrientationEvidence:
    """What the views say about strand directions: the input of :func:`reorient_gaussians`.

    Attributes:
        cameras: the capture's cameras (V views).
        angles: V ``(H, W)`` stage 0 angle maps (undirected, radians in [0, pi)).
        confidences: V ``(H, W)`` stage 0 confidence maps.
        mattes: V ``(H, W)`` hair mattes of the region in [0, 1], or None (confidence only).
        mesh_depths: V ``(H, W)`` mesh z-depth maps (mm, inf = none) for the visibility test,
            or None (every view sees every point).
    """

    cameras: Cameras
    angles: list
    confidences: list
    mattes: list | None = None
    mesh_depths: list | None = None

    @classmethod
    def from_maps(cls, capture, maps, region: str | None, mesh_depths=None) -> OrientationEvidence:
        """From a capture and its stage 0 maps ``[(angle (H, W), confidence (H, W)), ...]``
        (one per view), with the views' mattes of ``region`` (None or "auto": no mattes,
        confidence only) and optional mesh depth maps for the visibility test."""
        mattes = [v.mattes.get(region) for v in capture.views] if region not in (None, "auto") else None
        return cls(capture.cameras, [a for a, _ in maps], [c for _, c in maps], mattes, mesh_depths)


@dataclass
class ReorientConfig:
    """Multi-view direction re-estimation of the filtered Gaussians.

    Attributes:
        enabled: re-estimate directions when orientation maps are given (the reconstruct
            pipeline gives them; ``strandcap trace`` on a bare PLY has none and skips this).
            Chosen on: the paper has no such step, but its captures resolve single hairs.
        min_footprint_mm: re-estimate only when a pixel covers more than this at the hair
            (mm; 0 = always). Finer captures resolve single hairs, and there stage I's own
            axes (aligned by its orientation loss) are at least as good as the maps' ~10 deg.
        min_views: fewest useful views for a re-estimate (two planes pin a line; 3 chosen so
            one wrong view cannot decide it).
        min_confidence: skip pixels whose confidence is below this fraction of the view's
            median hair-pixel confidence.
        min_matte: skip pixels whose hair matte is below this.
        depth_eps_mm: a centre more than this behind the skin is hidden (the gate's eps).
        prior: weight of the Gaussian's own axis against the normalised view planes. 0 (the
            maps alone) by default: on the eyebrow demo 0.05 changed F1 by 0.002, and a prior
            strong enough to matter biases narrow camera rings by several degrees.
        min_conditioning: the second-smallest eigenvalue of the normalised M must reach this
            (views nearly coplanar with the strand leave its direction undetermined).
    """

    enabled: bool = True
    min_footprint_mm: float = 0.15
    min_views: int = 3
    min_confidence: float = 0.25
    min_matte: float = 0.5
    depth_eps_mm: float = 3.0
    prior: float = 0.0
    min_conditioning: float = 0.05

    def applies(self, footprint_mm: float) -> bool:
        """Whether step II.0 runs for Gaussians whose pixel footprint is ``footprint_mm`` (NaN,
        nothing in view, counts as coarse)."""
        return self.enabled and not footprint_mm <= self.min_footprint_mm


def view_planes(
    points: np.ndarray,  # [N, 3] world, mm
    cameras: Cameras,
    cam: int,
    angle: np.ndarray,  # [H, W] undirected image angle in [0, pi), from +x toward +y
    weight: np.ndarray,  # [H, W] per-pixel weight (0 = unusable)
    mesh_depth: np.ndarray | None = None,  # [H, W] mesh z-depth, mm (inf = none)
    depth_eps_mm: float = 3.0,
) -> tuple[np.ndarray, np.ndarray]:
    """World-space unit normals ``(N, 3)`` of the planes that view ``cam`` confines each point's
    direction to, and their weights ``(N,)`` (0 where the view says nothing)."""
    h, w = angle.shape
    uv, z = cameras.project(points, cam)
    x = np.floor(np.nan_to_num(uv[:, 0], nan=-1.0)).astype(np.int64)
    y = np.floor(np.nan_to_num(uv[:, 1], nan=-1.0)).astype(np.int64)
    ok = (z > 0) & (x >= 0) & (x < w) & (y >= 0) & (y < h)
    wt = np.zeros(len(points))
    xi, yi = x[ok], y[ok]
    wt[ok] = weight[yi, xi]
    if mesh_depth is not None:
        hidden = z[ok] > mesh_depth[yi, xi] + depth_eps_mm
        wt[np.flatnonzero(ok)[hidden]] = 0.0
    th = np.zeros(len(points))
    th[ok] = angle[yi, xi]
    wt[~np.isfinite(th)] = 0.0
    th = np.nan_to_num(th)
    # rays through the pixel and one pixel along theta, in camera coordinates
    kinv = np.linalg.inv(cameras.Ks[cam])
    u = np.nan_to_num(uv)
    r1 = np.c_[u, np.ones(len(u))] @ kinv.T
    r2 = np.c_[u[:, 0] + np.cos(th), u[:, 1] + np.sin(th), np.ones(len(u))] @ kinv.T
    n_cam = np.cross(r1, r2)
    n = n_cam @ cameras.R[cam]  # camera -> world: R^T n, written row-wise
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    return n, wt


def pixel_weights(confidence: np.ndarray, matte: np.ndarray | None, cfg: ReorientConfig) -> np.ndarray:
    """``(H, W)`` weights: confidence over the view's median hair-pixel confidence, zero below
    ``cfg.min_confidence`` of it or outside the matte."""
    c = np.nan_to_num(np.asarray(confidence, np.float64))
    hair = c > 0 if matte is None else (np.asarray(matte) >= cfg.min_matte) & (c > 0)
    if not hair.any():
        return np.zeros_like(c)
    wt = c / float(np.median(c[hair]))
    wt[~hair | (wt < cfg.min_confidence)] = 0.0
    return wt


def solve_directions(
    planes: np.ndarray,  # [V, N, 3] unit plane normals
    weights: np.ndarray,  # [V, N]
    axes: np.ndarray,  # [N, 3] the Gaussians' own unit axes (prior and fallback)
    cfg: ReorientConfig,
) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares directions ``(N, 3)`` and whether each was re-estimated ``(N,)`` bool."""
    wsum = weights.sum(0)
    m = np.einsum("vn,vni,vnj->nij", weights, planes, planes) / np.maximum(wsum, 1e-12)[:, None, None]
    m += cfg.prior * (np.eye(3)[None] - axes[:, :, None] * axes[:, None, :])
    evals, evecs = np.linalg.eigh(m)  # ascending
    d = evecs[:, :, 0]
    used = ((weights > 0).sum(0) >= cfg.min_views) & (evals[:, 1] >= cfg.min_conditioning)
    out = np.where(used[:, None], d, axes)
    out /= np.maximum(np.linalg.norm(out, axis=1, keepdims=True), 1e-12)
    return out, used


def reorient(
    points: np.ndarray,  # [N, 3]
    axes: np.ndarray,  # [N, 3]
    cameras: Cameras,
    angles: list[np.ndarray],  # V x [H, W]
    weights: list[np.ndarray],  # V x [H, W], from pixel_weights
    mesh_depths: list[np.ndarray] | None,  # V x [H, W] or None
    cfg: ReorientConfig,
    chunk: int = 1 << 18,
) -> tuple[np.ndarray, np.ndarray]:
    """Directions of ``points`` re-estimated from all views (module docstring), in chunks so
    millions of Gaussians stay within a few hundred MB: ``(dirs (N, 3), used (N,) bool)``."""
    n = len(points)
    dirs = np.empty((n, 3))
    used = np.zeros(n, bool)
    for lo in range(0, n, chunk):
        p = np.asarray(points[lo : lo + chunk], np.float64)
        a = np.asarray(axes[lo : lo + chunk], np.float64)
        planes = np.empty((len(cameras), len(p), 3))
        wts = np.empty((len(cameras), len(p)))
        for v in range(len(cameras)):
            planes[v], wts[v] = view_planes(
                p,
                cameras,
                v,
                angles[v],
                weights[v],
                None if mesh_depths is None else mesh_depths[v],
                cfg.depth_eps_mm,
            )
        dirs[lo : lo + chunk], used[lo : lo + chunk] = solve_directions(planes, wts, a, cfg)
    return dirs, used


def reorient_reference(
    points, axes, cameras, angles, weights, mesh_depths, cfg
) -> tuple[np.ndarray, np.ndarray]:
    """Plain per-point loop of :func:`reorient` (small inputs; the tests compare the two)."""
    n = len(points)
    dirs, used = np.empty((n, 3)), np.zeros(n, bool)
    kinv = [np.linalg.inv(k) for k in cameras.Ks]
    for i in range(n):
        m = np.zeros((3, 3))
        wsum, views = 0.0, 0
        for v in range(len(cameras)):
            (u, vv), z = (x[0] for x in cameras.project(points[i : i + 1], v))
            h, w = angles[v].shape
            if not (z > 0 and 0 <= u < w and 0 <= vv < h):
                continue
            yi, xi = int(np.floor(vv)), int(np.floor(u))
            if mesh_depths is not None and z > mesh_depths[v][yi, xi] + cfg.depth_eps_mm:
                continue
            th, wt = angles[v][yi, xi], weights[v][yi, xi]
            if not np.isfinite(th) or wt <= 0:
                continue
            r1 = kinv[v] @ np.array([u, vv, 1.0])
            r2 = kinv[v] @ np.array([u + np.cos(th), vv + np.sin(th), 1.0])
            nrm = cameras.R[v].T @ np.cross(r1, r2)
            nrm /= np.linalg.norm(nrm)
            m += wt * np.outer(nrm, nrm)
            wsum += wt
            views += 1
        a = axes[i] / np.linalg.norm(axes[i])
        m = m / max(wsum, 1e-12) + cfg.prior * (np.eye(3) - np.outer(a, a))
        ev, evec = np.linalg.eigh(m)
        if views >= cfg.min_views and ev[1] >= cfg.min_conditioning:
            dirs[i], used[i] = evec[:, 0], True
        else:
            dirs[i] = a
    return dirs, used


def reorient_gaussians(
    g, evidence: OrientationEvidence, cfg: ReorientConfig
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`reorient` for a :class:`~strandcap.core.GaussianSet`: directions ``(N, 3)`` for
    its centres (its own principal axes as prior and fallback) and which were re-estimated."""
    mattes = evidence.mattes or [None] * len(evidence.cameras)
    weights = [pixel_weights(c, m, cfg) for c, m in zip(evidence.confidences, mattes, strict=True)]
    return reorient(
        g.means, g.principal_axes(), evidence.cameras, evidence.angles, weights, evidence.mesh_depths, cfg
    )
