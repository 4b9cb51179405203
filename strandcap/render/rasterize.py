"""Differentiable, depth-gated Gaussian rasterizer (paper section 3.1, eq. 1).

Front-to-back alpha compositing of arbitrary per-Gaussian feature channels, plus accumulated
opacity and (alpha-weighted) depth, after EWA projection (:mod:`strandcap.render.projection`)
and tile binning. The **depth gate** multiplies alpha_i(p) by 1[d_i <= D_mesh(p) + eps]: a
Gaussian behind the tracked skin cannot colour a pixel, so the optimiser cannot explain skin with
hair (the gate is a mask, not differentiated). Tiles may also drop Gaussians deeper than the
tile's farthest mesh depth + eps, which changes nothing but saves work.

Two compositing back ends behind :func:`rasterize`, identical in what they compute:

- ``"torch"``: the plain reference, autograd through torch ops, per tile; CPU or CUDA.
- ``"numba"``: the fast CPU kernel, parallel over tiles, with a hand-written backward
  (per-pixel reverse traversal as in 3DGS); gradients are written per tile entry (no races)
  and summed per Gaussian.

Per pixel the rules are those of 3DGS: alpha = min(0.99, o exp(power)) with power <= 0, a
Gaussian with alpha < 1/255 is skipped, and compositing stops before the transmittance would
fall below 1e-4. Pixel centres are at (x + 0.5, y + 0.5).
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np
import torch
from torch import Tensor

from strandcap.render.projection import Projected, project

ALPHA_MIN = 1.0 / 255.0
ALPHA_MAX = 0.99
T_MIN = 1e-4


class Render(NamedTuple):
    """Rasterizer output for one view.

    Attributes:
        features: ``[H, W, C]`` composited feature channels.
        alpha: ``[H, W]`` accumulated opacity 1 - prod(1 - alpha_i) (gated).
        depth: ``[H, W]`` alpha-weighted depth sum_i d_i alpha_i T_i, mm (divide by alpha for the
            mean depth of what was hit).
        projected: the screen-space Gaussians (for density control: means2d gradients, radii).
    """

    features: Tensor
    alpha: Tensor
    depth: Tensor
    projected: Projected


class Bins(NamedTuple):
    """Tile lists: entries ``tile_start[t]:tile_start[t+1]`` of ``ids`` are tile t's Gaussians,
    front to back."""

    tile_start: Tensor  # [n_tiles + 1] int64
    ids: Tensor  # [M] int64
    tiles_x: int
    tiles_y: int
    tile: int


def bin_gaussians(
    proj: Projected,
    width: int,
    height: int,
    tile: int = 16,
    mesh_depth: Tensor | None = None,
    eps: float = 3.0,
) -> Bins:
    """Assign every visible Gaussian to the tiles its 3-sigma square touches, sorted by depth.

    With ``mesh_depth [H, W]`` (inf where no skin), a tile drops Gaussians deeper than its
    farthest mesh depth + ``eps`` (they would be gated at every pixel of the tile).
    """
    dev = proj.means2d.device
    tx, ty = (width + tile - 1) // tile, (height + tile - 1) // tile
    with torch.no_grad():
        m = proj.means2d.detach()
        r = proj.radii
        vis = torch.nonzero(r > 0).flatten()
        x0 = ((m[vis, 0] - r[vis]) / tile).floor().clamp(0, tx).to(torch.int64)
        x1 = ((m[vis, 0] + r[vis]) / tile).floor().clamp(-1, tx - 1).to(torch.int64) + 1
        y0 = ((m[vis, 1] - r[vis]) / tile).floor().clamp(0, ty).to(torch.int64)
        y1 = ((m[vis, 1] + r[vis]) / tile).floor().clamp(-1, ty - 1).to(torch.int64) + 1
        nx, ny = (x1 - x0).clamp_min(0), (y1 - y0).clamp_min(0)
        counts = nx * ny
        gid = torch.repeat_interleave(vis, counts)
        first = torch.cumsum(counts, 0) - counts
        k = torch.arange(int(counts.sum()), device=dev) - torch.repeat_interleave(first, counts)
        nx_e = torch.repeat_interleave(nx, counts)
        tile_x = torch.repeat_interleave(x0, counts) + k % nx_e.clamp_min(1)
        tile_y = torch.repeat_interleave(y0, counts) + k // nx_e.clamp_min(1)
        tid = tile_y * tx + tile_x
        if mesh_depth is not None:
            md = torch.as_tensor(mesh_depth, device=dev, dtype=proj.depths.dtype)
            pad = torch.full((ty * tile, tx * tile), float("-inf"), dtype=md.dtype, device=dev)
            pad[:height, :width] = md
            tile_far = pad.reshape(ty, tile, tx, tile).amax(dim=(1, 3)).reshape(-1)
            keep = proj.depths.detach()[gid] <= tile_far[tid] + eps
            gid, tid = gid[keep], tid[keep]
        rank = torch.empty_like(proj.depths, dtype=torch.int64)
        rank[torch.argsort(proj.depths.detach(), stable=True)] = torch.arange(len(rank), device=dev)
        order = torch.argsort(tid * max(len(rank), 1) + rank[gid], stable=True)
        ids = gid[order]
        tile_start = torch.searchsorted(tid[order], torch.arange(tx * ty + 1, device=dev))
    return Bins(tile_start, ids, tx, ty, tile)


# ---------------------------------------------------------------------------- torch reference
def composite_torch(
    means2d: Tensor,  # [N, 2]
    conics: Tensor,  # [N, 3]
    opacities: Tensor,  # [N]
    features: Tensor,  # [N, C]
    depths: Tensor,  # [N]
    bins: Bins,
    width: int,
    height: int,
    mesh_depth: Tensor | None = None,  # [H, W]
    eps: float = 3.0,
) -> tuple[Tensor, Tensor]:
    """Reference compositing: ``(features [H, W, C], transmittance [H, W])``, autograd."""
    dev, dtype = means2d.device, means2d.dtype
    c = features.shape[1]
    tile = bins.tile
    out = torch.zeros((bins.tiles_y * tile, bins.tiles_x * tile, c), dtype=dtype, device=dev)
    trans = torch.ones((bins.tiles_y * tile, bins.tiles_x * tile), dtype=dtype, device=dev)
    md = None
    if mesh_depth is not None:
        md = torch.full((bins.tiles_y * tile, bins.tiles_x * tile), float("inf"), dtype=dtype, device=dev)
        md[:height, :width] = torch.as_tensor(mesh_depth, dtype=dtype, device=dev)
    ly, lx = torch.meshgrid(torch.arange(tile, device=dev), torch.arange(tile, device=dev), indexing="ij")
    starts = bins.tile_start.tolist()
    for t in range(bins.tiles_x * bins.tiles_y):
        a, b = starts[t], starts[t + 1]
        if a == b:
            continue
        ty, tx = divmod(t, bins.tiles_x)
        ids = bins.ids[a:b]
        px = (tx * tile + lx).reshape(-1).to(dtype) + 0.5
        py = (ty * tile + ly).reshape(-1).to(dtype) + 0.5
        dx = px[None] - means2d[ids, 0, None]
        dy = py[None] - means2d[ids, 1, None]
        q = conics[ids]
        power = -0.5 * (q[:, 0, None] * dx * dx + q[:, 2, None] * dy * dy) - q[:, 1, None] * dx * dy
        alpha = torch.clamp(opacities[ids, None] * torch.exp(power), max=ALPHA_MAX)
        live = (power <= 0) & (alpha >= ALPHA_MIN)
        if md is not None:
            d_tile = md[ty * tile : (ty + 1) * tile, tx * tile : (tx + 1) * tile].reshape(-1)
            live &= depths.detach()[ids, None] <= d_tile[None] + eps
        alpha = torch.where(live, alpha, torch.zeros_like(alpha))
        with torch.no_grad():  # stop before transmittance would drop below T_MIN
            t_incl = torch.cumprod(1 - alpha, dim=0)
            alpha_keep = t_incl >= T_MIN
        alpha = torch.where(alpha_keep, alpha, torch.zeros_like(alpha))
        one_minus = 1 - alpha
        t_excl = torch.cat([torch.ones_like(one_minus[:1]), torch.cumprod(one_minus, dim=0)[:-1]], dim=0)
        w = alpha * t_excl  # [n, P]
        val = w.T @ features[ids]  # [P, C]
        rows = slice(ty * tile, (ty + 1) * tile)
        cols = slice(tx * tile, (tx + 1) * tile)
        out[rows, cols] = val.reshape(tile, tile, c)
        trans[rows, cols] = torch.prod(one_minus, dim=0).reshape(tile, tile)
    return out[:height, :width], trans[:height, :width]


# ---------------------------------------------------------------------------- numba fast path
@numba.njit(cache=True, inline="always")
def _alpha(px, py, g, means2d, conics, opac):
    dx = px - means2d[g, 0]
    dy = py - means2d[g, 1]
    power = -0.5 * (conics[g, 0] * dx * dx + conics[g, 2] * dy * dy) - conics[g, 1] * dx * dy
    if power > 0.0:
        return 0.0, dx, dy, 0.0
    gauss = np.exp(power)
    return min(ALPHA_MAX, opac[g] * gauss), dx, dy, gauss


@numba.njit(cache=True, inline="always")
def _footprint(g, means2d, conics, opac, x0, y0, tile, w, h):
    """Pixel box (inclusive) of the tile where Gaussian g can reach alpha >= 1/255; empty if
    none. alpha = o exp(-d^T C d / 2) >= 1/255 inside the ellipse d^T C d <= k = 2 ln(255 o)
    (C the conic), whose axis-aligned box has half-sides sqrt(k Sxx), sqrt(k Syy) (S = C^-1,
    the 2D covariance): tight for needles at any angle, where the circle of the major radius
    would visit several times the pixels. A 0.01 px margin covers rounding."""
    o = opac[g]
    if o * 255.0 < 1.0:
        return 1, 0, 1, 0
    a, b, c = conics[g, 0], conics[g, 1], conics[g, 2]
    det = a * c - b * b
    if det <= 0.0 or a <= 0.0 or c <= 0.0:
        return x0, min(x0 + tile, w) - 1, y0, min(y0 + tile, h) - 1
    k = 2.0 * np.log(255.0 * o)
    rx = np.sqrt(k * c / det) + 0.01
    ry = np.sqrt(k * a / det) + 0.01
    mx, my = means2d[g, 0] - 0.5, means2d[g, 1] - 0.5  # pixel centres at +0.5
    bx0 = max(int(np.floor(mx - rx)), x0)
    bx1 = min(int(np.ceil(mx + rx)), min(x0 + tile, w) - 1)
    by0 = max(int(np.floor(my - ry)), y0)
    by1 = min(int(np.ceil(my + ry)), min(y0 + tile, h) - 1)
    return bx0, bx1, by0, by1


# Both kernels walk each tile Gaussian by Gaussian (front to back, or back to front), touching
# only the pixels of its footprint, with the per-pixel state (transmittance, done, ...) kept in
# tile-sized arrays: per pixel the order and the arithmetic are exactly those of the per-pixel
# formulation, at a fraction of the work.
@numba.njit(parallel=True, cache=True)
def _forward(
    means2d,
    conics,
    opac,
    feats,
    depths,
    tile_start,
    ids,
    tiles_x,
    tile,
    w,
    h,
    md,
    eps,
    gated,
    out,
    trans,
    last,
):
    n_tiles = tile_start.shape[0] - 1
    c = feats.shape[1]
    for t in numba.prange(n_tiles):
        a, b = tile_start[t], tile_start[t + 1]
        if a == b:
            continue
        ty, tx = t // tiles_x, t % tiles_x
        x0, y0 = tx * tile, ty * tile
        T = np.ones((tile, tile))
        done = np.zeros((tile, tile), np.bool_)
        stop = np.full((tile, tile), a, np.int64)
        n_done = 0
        n_pix = (min(x0 + tile, w) - x0) * (min(y0 + tile, h) - y0)
        for e in range(a, b):
            if n_done == n_pix:
                break
            g = ids[e]
            bx0, bx1, by0, by1 = _footprint(g, means2d, conics, opac, x0, y0, tile, w, h)
            for y in range(by0, by1 + 1):
                for x in range(bx0, bx1 + 1):
                    ly, lx = y - y0, x - x0
                    if done[ly, lx]:
                        continue
                    if gated and depths[g] > md[y, x] + eps:
                        continue
                    al, dx, dy, gauss = _alpha(x + 0.5, y + 0.5, g, means2d, conics, opac)
                    if al < ALPHA_MIN:
                        continue
                    test = T[ly, lx] * (1.0 - al)
                    if test < T_MIN:
                        done[ly, lx] = True
                        n_done += 1
                        continue
                    wgt = al * T[ly, lx]
                    for k in range(c):
                        out[y, x, k] += feats[g, k] * wgt
                    T[ly, lx] = test
                    stop[ly, lx] = e + 1
        for y in range(y0, min(y0 + tile, h)):
            for x in range(x0, min(x0 + tile, w)):
                trans[y, x] = T[y - y0, x - x0]
                last[y, x] = stop[y - y0, x - x0]


@numba.njit(parallel=True, cache=True)
def _backward(
    means2d,
    conics,
    opac,
    feats,
    depths,
    tile_start,
    ids,
    tiles_x,
    tile,
    w,
    h,
    md,
    eps,
    gated,
    trans,
    last,
    g_out,
    g_trans,
    e_mean,
    e_conic,
    e_opac,
    e_feat,
):
    n_tiles = tile_start.shape[0] - 1
    c = feats.shape[1]
    for t in numba.prange(n_tiles):
        a, b = tile_start[t], tile_start[t + 1]
        if a == b:
            continue
        ty, tx = t // tiles_x, t % tiles_x
        x0, y0 = tx * tile, ty * tile
        T = np.empty((tile, tile))  # transmittance behind the current Gaussian, walking back
        acc = np.zeros((tile, tile, c))  # sum over the Gaussians behind of f_j alpha_j T_j
        for y in range(y0, min(y0 + tile, h)):
            for x in range(x0, min(x0 + tile, w)):
                T[y - y0, x - x0] = trans[y, x]
        for e in range(b - 1, a - 1, -1):
            g = ids[e]
            bx0, bx1, by0, by1 = _footprint(g, means2d, conics, opac, x0, y0, tile, w, h)
            for y in range(by0, by1 + 1):
                for x in range(bx0, bx1 + 1):
                    if e >= last[y, x]:
                        continue
                    ly, lx = y - y0, x - x0
                    if gated and depths[g] > md[y, x] + eps:
                        continue
                    al, dx, dy, gauss = _alpha(x + 0.5, y + 0.5, g, means2d, conics, opac)
                    if al < ALPHA_MIN:
                        continue
                    T_i = T[ly, lx] / (1.0 - al)
                    wgt = al * T_i
                    d_alpha = 0.0
                    for k in range(c):
                        go = g_out[y, x, k]
                        e_feat[e, k] += wgt * go
                        d_alpha += go * (T_i * feats[g, k] - acc[ly, lx, k] / (1.0 - al))
                        acc[ly, lx, k] += feats[g, k] * wgt
                    # transmittance output: T_final = prod (1 - alpha_j)
                    d_alpha += g_trans[y, x] * (-trans[y, x] / (1.0 - al))
                    T[ly, lx] = T_i
                    if opac[g] * gauss > ALPHA_MAX:
                        continue  # clamped: no gradient through alpha
                    e_opac[e] += d_alpha * gauss
                    d_power = d_alpha * al
                    e_conic[e, 0] += -0.5 * dx * dx * d_power
                    e_conic[e, 1] += -dx * dy * d_power
                    e_conic[e, 2] += -0.5 * dy * dy * d_power
                    e_mean[e, 0] += (conics[g, 0] * dx + conics[g, 1] * dy) * d_power
                    e_mean[e, 1] += (conics[g, 1] * dx + conics[g, 2] * dy) * d_power


def _np(x: Tensor) -> np.ndarray:
    return np.ascontiguousarray(x.detach().cpu().numpy())


class _CompositeNumba(torch.autograd.Function):
    @staticmethod
    def forward(ctx, means2d, conics, opacities, features, depths, bins, width, height, mesh_depth, eps):
        dtype = means2d.dtype
        npd = np.float64 if dtype == torch.float64 else np.float32
        arrs = [_np(x).astype(npd, copy=False) for x in (means2d, conics, opacities, features, depths)]
        gated = mesh_depth is not None
        md = _np(torch.as_tensor(mesh_depth)).astype(npd) if gated else np.zeros((1, 1), npd)
        ts, ids = _np(bins.tile_start), _np(bins.ids)
        out = np.zeros((height, width, features.shape[1]), npd)
        trans = np.ones((height, width), npd)
        last = np.zeros((height, width), np.int64)
        _forward(
            *arrs, ts, ids, bins.tiles_x, bins.tile, width, height, md, npd(eps), gated, out, trans, last
        )
        ctx.state = (arrs, ts, ids, bins, width, height, md, eps, gated, trans, last)
        ctx.n_feat = features.shape[1]
        dev = means2d.device
        return torch.from_numpy(out).to(dev), torch.from_numpy(trans).to(dev)

    @staticmethod
    def backward(ctx, g_out, g_trans):
        arrs, ts, ids, bins, width, height, md, eps, gated, trans, last = ctx.state
        npd = arrs[0].dtype.type
        m = len(ids)
        e_mean = np.zeros((m, 2), npd)
        e_conic = np.zeros((m, 3), npd)
        e_opac = np.zeros(m, npd)
        e_feat = np.zeros((m, ctx.n_feat), npd)
        go = np.zeros((height, width, ctx.n_feat), npd) if g_out is None else _np(g_out).astype(npd)
        gt = np.zeros((height, width), npd) if g_trans is None else _np(g_trans).astype(npd)
        _backward(
            *arrs,
            ts,
            ids,
            bins.tiles_x,
            bins.tile,
            width,
            height,
            md,
            npd(eps),
            gated,
            trans,
            last,
            go,
            gt,
            e_mean,
            e_conic,
            e_opac,
            e_feat,
        )
        n = arrs[0].shape[0]
        dev = g_out.device if g_out is not None else g_trans.device

        def per_gaussian(v):
            # sum of the per-(tile, Gaussian) entries; bincount per column is ~10x np.add.at
            cols = v.reshape(len(v), -1)
            out = np.stack(
                [np.bincount(ids, weights=cols[:, j], minlength=n) for j in range(cols.shape[1])], 1
            )
            return torch.from_numpy(out.astype(npd, copy=False).reshape((n, *v.shape[1:]))).to(dev)

        return (
            per_gaussian(e_mean),
            per_gaussian(e_conic),
            per_gaussian(e_opac),
            per_gaussian(e_feat),
            None,
            None,
            None,
            None,
            None,
            None,
        )


def composite_numba(
    means2d, conics, opacities, features, depths, bins, width, height, mesh_depth=None, eps=3.0
):
    """Fast CPU compositing, same contract as :func:`composite_torch`."""
    return _CompositeNumba.apply(
        means2d, conics, opacities, features, depths, bins, width, height, mesh_depth, eps
    )


# ---------------------------------------------------------------------------- public entry
def rasterize(
    means: Tensor,  # [N, 3] mm
    quats: Tensor,  # [N, 4] wxyz
    log_scales: Tensor,  # [N, 3]
    opacities: Tensor,  # [N] in (0, 1)
    features: Tensor,  # [N, C]
    viewmat,  # [4, 4] world -> camera (OpenCV)
    K,  # [3, 3]
    width: int,
    height: int,
    mesh_depth: Tensor | None = None,  # [H, W] z-depth of the skin, inf where none
    eps: float = 3.0,
    gate: bool = True,
    tile_cull: bool = True,
    backend: str = "auto",
    tile: int = 16,
    blur: float = 0.3,
) -> Render:
    """Render one view of Gaussians with depth gating; differentiable in every tensor input.

    ``gate=False`` (or no ``mesh_depth``) is plain 3DGS compositing, the paper's DGR ablation.
    ``blur``: px^2 added to every projected covariance (3DGS: 0.3; Mip-Splatting's 2D filter,
    about a pixel's box filter: 0.1).
    ``backend``: "numba" (fast CPU), "torch" (reference, CPU/CUDA) or "auto" (numba on CPU).
    """
    if backend == "auto":
        backend = "numba" if means.device.type == "cpu" else "torch"
    if backend not in ("numba", "torch"):
        raise ValueError(f"unknown rasterizer backend {backend!r}; use auto, numba or torch")
    proj = project(means, quats, log_scales, viewmat, K, width, height, blur=blur)
    md = None
    if gate and mesh_depth is not None:
        md = torch.as_tensor(mesh_depth, device=means.device, dtype=means.dtype)
    bins = bin_gaussians(proj, width, height, tile, md if tile_cull else None, eps)
    feats = torch.cat([features, proj.depths[:, None]], dim=1)  # depth rides along as a channel
    fn = composite_numba if backend == "numba" else composite_torch
    out, trans = fn(proj.means2d, proj.conics, opacities, feats, proj.depths, bins, width, height, md, eps)
    return Render(out[..., :-1], 1.0 - trans, out[..., -1], proj)
