"""Stage I: depth-gated Gaussian optimisation (paper section 3.1).

Gaussians are optimised with Adam against the premultiplied-matte photographs, the Gabor
orientation maps and the mattes, rendered through the depth-gated rasterizer, with 3DGS
adaptive density control. The device is taken from ``cfg.device`` ("auto": CUDA when present);
the rasterizer uses its numba kernel on CPU and the torch reference on CUDA.

:func:`prepare_views` turns a capture into per-view tensors once; :func:`train_gaussians` runs
the optimisation (resuming from a checkpoint in ``run_dir`` if one is there);
:func:`evaluate_views` scores held-out views.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from strandcap.core import Capture, GaussianSet
from strandcap.render.rasterize import rasterize
from strandcap.stages.gaussians.config import GaussianStageConfig
from strandcap.stages.gaussians.init import init_gaussians
from strandcap.stages.gaussians.losses import direction_features, psnr, stage_losses

log = logging.getLogger(__name__)
SH_C0 = 0.28209479177387814
PARAMS = ("means", "quats", "log_scales", "opacity_logits", "sh0")


@dataclass
class ViewTensors:
    """One view, ready for the loss. Tensors on the training device."""

    name: str
    viewmat: torch.Tensor  # [4, 4]
    K: torch.Tensor  # [3, 3]
    width: int
    height: int
    target: torch.Tensor  # [H, W, 3] photograph x matte
    matte: torch.Tensor  # [H, W]
    mesh_depth: torch.Tensor  # [H, W], inf where no skin
    target_dir: torch.Tensor  # [H, W, 2]
    dir_weight: torch.Tensor  # [H, W]


def pick_device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name == "cuda" and not torch.cuda.is_available():
        raise ValueError("device cuda was asked for but no CUDA GPU is available")
    return torch.device(name)


def prepare_views(capture: Capture, region: str, orientations, depth_maps, device) -> list[ViewTensors]:
    """Per-view tensors: premultiplied target, matte, mesh depth, Gabor direction and weight.

    ``orientations``: per view ``(angle (H, W), confidence (H, W))``; the weight is the
    confidence relative to its 99th percentile inside the matte, clipped to 1, times the matte.
    """
    out = []
    for i, v in enumerate(capture.views):
        if region not in v.mattes:
            raise ValueError(f"view {v.name} has no {region} matte")
        matte = np.clip(v.mattes[region], 0, 1).astype(np.float32)
        angle, conf = orientations[i]
        inside = matte > 0.5
        scale = np.percentile(conf[inside], 99) if inside.any() else 1.0
        weight = np.clip(conf / max(scale, 1e-12), 0, 1) * matte
        tdir = np.stack([np.cos(2 * angle), np.sin(2 * angle)], -1)
        f = lambda a: torch.as_tensor(np.ascontiguousarray(a), dtype=torch.float32, device=device)  # noqa: E731
        out.append(
            ViewTensors(
                v.name,
                f(capture.cameras.viewmats[i]),
                f(capture.cameras.Ks[i]),
                int(capture.cameras.widths[i]),
                int(capture.cameras.heights[i]),
                f(v.image[..., :3] * matte[..., None]),
                f(matte),
                f(depth_maps[i]),
                f(tdir),
                f(weight),
            )
        )
    return out


def render_view(params: dict, view: ViewTensors, cfg: GaussianStageConfig, gate: bool | None = None):
    """Rasterize ``params`` in ``view``: returns the :class:`~strandcap.render.rasterize.Render`
    with features (rgb 3, direction 2, hair 1)."""
    gate = cfg.gate if gate is None else gate
    colors = (0.5 + SH_C0 * params["sh0"]).clamp_min(0.0)
    dirs = direction_features(params["means"], params["quats"], params["log_scales"], view.viewmat, view.K)
    hair = torch.ones_like(colors[:, :1])
    feats = torch.cat([colors, dirs, hair], dim=1)
    return rasterize(
        params["means"],
        params["quats"],
        params["log_scales"],
        torch.sigmoid(params["opacity_logits"]),
        feats,
        view.viewmat,
        view.K,
        view.width,
        view.height,
        mesh_depth=view.mesh_depth if gate else None,
        eps=cfg.gate_eps_mm,
        gate=gate,
        blur=cfg.blur_px2,
    )


def _optimizer(params: dict, cfg: GaussianStageConfig, extent: float):
    o = cfg.optim
    groups = [
        {"params": [params["means"]], "lr": o.means_lr * extent, "name": "means"},
        {"params": [params["quats"]], "lr": o.quats_lr, "name": "quats"},
        {"params": [params["log_scales"]], "lr": o.log_scales_lr, "name": "log_scales"},
        {"params": [params["opacity_logits"]], "lr": o.opacity_lr, "name": "opacity_logits"},
        {"params": [params["sh0"]], "lr": o.color_lr, "name": "sh0"},
    ]
    return torch.optim.Adam(groups, eps=1e-15)


def _replace_params(params: dict, opt: torch.optim.Optimizer, keep: torch.Tensor, extra: dict | None):
    """Keep rows ``keep`` of every parameter, append ``extra`` rows; Adam moments follow (zeros
    for new rows)."""
    new = {}
    for group in opt.param_groups:
        name = group["name"]
        old = group["params"][0]
        state = opt.state.pop(old, None)
        data = old.detach()[keep]
        add = extra[name] if extra else data[:0]
        p = torch.nn.Parameter(torch.cat([data, add.to(data)], dim=0))
        if state:
            for k in ("exp_avg", "exp_avg_sq"):
                state[k] = torch.cat([state[k][keep], torch.zeros_like(add).to(state[k])], dim=0)
            opt.state[p] = state
        group["params"][0] = p
        new[name] = p
    params.update(new)


def _densify(params, opt, grad_acc, grad_cnt, cfg: GaussianStageConfig, extent: float, gen):
    d = cfg.densify
    n = params["means"].shape[0]
    grad = grad_acc / grad_cnt.clamp_min(1)
    big = params["log_scales"].detach().exp().max(dim=1).values > d.split_scale_fraction * extent
    hot = (grad > d.grad_threshold) & (grad_cnt > 0)
    room = max(d.max_gaussians - n, 0)
    clone = torch.nonzero(hot & ~big).flatten()[:room]
    split = torch.nonzero(hot & big).flatten()[: max(room - len(clone), 0) // 2]
    extra = {k: params[k].detach()[clone] for k in PARAMS}
    if len(split):
        # two samples from each split Gaussian, scales / 1.6 (3DGS)
        from strandcap.render.projection import quat_to_rotmat

        p = {k: params[k].detach()[split] for k in PARAMS}
        rot = quat_to_rotmat(p["quats"])
        s = p["log_scales"].exp()
        for _ in range(2):
            z = (
                torch.randn(s.shape, generator=gen, device=s.device, dtype=s.dtype)
                if gen
                else torch.randn_like(s)
            )
            off = (rot @ (z * s)[..., None])[..., 0]
            extra["means"] = torch.cat([extra["means"], p["means"] + off])
            extra["log_scales"] = torch.cat([extra["log_scales"], p["log_scales"] - math.log(1.6)])
            for k in ("quats", "opacity_logits", "sh0"):
                extra[k] = torch.cat([extra[k], p[k]])
    opac = torch.sigmoid(params["opacity_logits"].detach())
    huge = params["log_scales"].detach().exp().max(dim=1).values > 0.1 * extent
    keep = (opac >= d.prune_opacity) & ~huge
    keep[split] = False
    _replace_params(params, opt, torch.nonzero(keep).flatten(), extra)
    return len(clone), len(split), int((~keep).sum()) - len(split)


def hidden_everywhere(
    means: torch.Tensor,  # [N, 3]
    views: list[ViewTensors],
    eps: float,
) -> torch.Tensor:  # [N] bool
    """Gaussians whose centre is off screen, behind the camera, or more than ``eps`` behind the
    skin (the view's mesh depth at the centre's pixel) in every one of ``views``."""
    hidden = torch.ones(len(means), dtype=torch.bool, device=means.device)
    for v in views:
        cam = means @ v.viewmat[:3, :3].T + v.viewmat[:3, 3]
        z = cam[:, 2]
        uv = cam[:, :2] / z.clamp_min(1e-9)[:, None] @ v.K[:2, :2].T + v.K[:2, 2]
        px, py = torch.floor(uv[:, 0]).long(), torch.floor(uv[:, 1]).long()
        on = (z > 0) & (px >= 0) & (px < v.width) & (py >= 0) & (py < v.height)
        d = torch.full_like(z, -float("inf"))
        d[on] = v.mesh_depth[py[on], px[on]]
        hidden &= ~(on & (z <= d + eps))
    return hidden


def _prune(params, opt, drop: torch.Tensor) -> int:
    keep = torch.nonzero(~drop).flatten()
    _replace_params(params, opt, keep, None)
    return int(drop.sum())


def _reset_opacity(params, opt, value: float):
    with torch.no_grad():
        logit = math.log(value / (1 - value))
        params["opacity_logits"].clamp_(max=logit)
    for group in opt.param_groups:
        if group["name"] == "opacity_logits":
            st = opt.state.get(group["params"][0])
            if st:
                st["exp_avg"].zero_()
                st["exp_avg_sq"].zero_()


def to_gaussian_set(params: dict) -> GaussianSet:
    """The optimised Gaussians as a :class:`GaussianSet` (standard 3DGS fields)."""
    g = {k: params[k].detach().cpu().numpy() for k in PARAMS}
    return GaussianSet(g["means"], g["log_scales"], g["quats"], g["opacity_logits"], g["sh0"][:, None, :])


def _save_checkpoint(path: Path, params, opt, it, grad_acc, grad_cnt, cfg, extent):
    from strandcap.io.atomic import atomic_path

    state = {
        "iteration": it,
        "extent": extent,
        "params": {k: v.detach().cpu() for k, v in params.items()},
        "optimizer": opt.state_dict(),
        "grad_acc": grad_acc.cpu(),
        "grad_cnt": grad_cnt.cpu(),
        "config": dataclasses.asdict(cfg),
        "torch_rng": torch.get_rng_state(),
    }
    with atomic_path(path) as tmp:
        torch.save(state, tmp)


def train_gaussians(
    capture: Capture,
    views: list[ViewTensors],
    cfg: GaussianStageConfig,
    depth_maps: list[np.ndarray],
    run_dir: str | Path | None = None,
    on_iteration=None,
    stop_after: int | None = None,
) -> tuple[GaussianSet, dict]:
    """Optimise Gaussians for ``cfg.region``; returns the Gaussians and a history dict.

    ``views`` come from :func:`prepare_views`. Views with index % holdout_every == 0 are held
    out (not trained on). With ``run_dir``, a checkpoint ``run_dir/stage1.ckpt`` is written
    every ``checkpoint_every`` iterations and picked up again on the next call.
    ``on_iteration(it, stats)`` is called every iteration (stats: loss, psnr, count).
    ``stop_after`` ends the run early after that many iterations (the schedule stays the one
    of ``cfg.iterations``; a later call resumes from the checkpoint).
    """
    device = views[0].target.device
    rng = np.random.default_rng(cfg.seed)
    train_idx = [i for i in range(len(views)) if not (cfg.holdout_every and i % cfg.holdout_every == 0)]
    if not train_idx:
        raise ValueError("every view is held out; lower holdout_every")
    ckpt = Path(run_dir) / "stage1.ckpt" if run_dir else None
    if ckpt is not None:
        ckpt.parent.mkdir(parents=True, exist_ok=True)
    start = 0
    if ckpt is not None and ckpt.exists():
        state = torch.load(ckpt, map_location=device, weights_only=False)
        params = {k: torch.nn.Parameter(v.to(device)) for k, v in state["params"].items()}
        # the scene extent of the start, which scales the learning rate and densification: the
        # means have moved since, and an extent taken from them would change the schedule
        extent = float(state["extent"]) if "extent" in state else _extent(params["means"].detach())
        opt = _optimizer(params, cfg, extent)
        opt.load_state_dict(state["optimizer"])
        grad_acc, grad_cnt = state["grad_acc"].to(device), state["grad_cnt"].to(device)
        start = int(state["iteration"])
        torch.set_rng_state(state["torch_rng"])
        log.info("resuming stage I from iteration %d (%d Gaussians)", start, len(params["means"]))
    else:
        init = init_gaussians(
            capture, [v.matte.cpu().numpy() for v in views], depth_maps, cfg.init, rng, views=train_idx
        )
        params = {
            "means": init["means"],
            "quats": init["quats"],
            "log_scales": init["log_scales"],
            "opacity_logits": init["opacity_logits"],
            "sh0": (init["colors"] - 0.5) / SH_C0,
        }
        params = {k: torch.nn.Parameter(torch.as_tensor(v, device=device)) for k, v in params.items()}
        extent = _extent(params["means"].detach())
        opt = _optimizer(params, cfg, extent)
        grad_acc = torch.zeros(len(params["means"]), device=device)
        grad_cnt = torch.zeros(len(params["means"]), device=device)
        torch.manual_seed(cfg.seed)
    # the view order is a function of the iteration, so a resumed run sees the same sequence
    order = np.concatenate(
        [
            np.random.default_rng(cfg.seed + e).permutation(train_idx)
            for e in range(cfg.iterations // len(train_idx) + 2)
        ]
    )
    history = {"loss": [], "psnr": [], "count": [], "seconds": 0.0}
    t0 = time.perf_counter()
    o = cfg.optim
    end = cfg.iterations if stop_after is None else min(stop_after, cfg.iterations)
    densify_stop = cfg.densify_stop()
    reset_stop = min(densify_stop, 0.6 * cfg.iterations)
    for it in range(start, end):
        frac = it / max(cfg.iterations - 1, 1)
        lr = extent * math.exp(math.log(o.means_lr) * (1 - frac) + math.log(o.means_lr_final) * frac)
        opt.param_groups[0]["lr"] = lr
        view = views[int(order[it])]
        out = render_view(params, view, cfg)
        out.projected.means2d.retain_grad()
        rgb, dirs = out.features[..., :3], out.features[..., 3:5]
        terms = stage_losses(
            rgb,
            dirs,
            out.alpha,
            view.target,
            view.matte,
            view.target_dir,
            view.dir_weight,
            cfg.loss.ssim_weight,
            cfg.loss.direction_weight,
            cfg.loss.mask_weight,
        )
        opt.zero_grad(set_to_none=True)
        terms["total"].backward()
        d = cfg.densify
        if it < densify_stop:
            with torch.no_grad():
                g2 = out.projected.means2d.grad
                if g2 is not None:
                    gn = torch.sqrt((g2[:, 0] * 0.5 * view.width) ** 2 + (g2[:, 1] * 0.5 * view.height) ** 2)
                    seen = out.projected.radii > 0
                    grad_acc[seen] += gn[seen]
                    grad_cnt[seen] += 1
        opt.step()
        with torch.no_grad():
            params["quats"].data /= params["quats"].data.norm(dim=1, keepdim=True).clamp_min(1e-12)
        if d.start <= it < densify_stop and it % d.every == 0 and it > 0:
            gen = torch.Generator(device=device).manual_seed(cfg.seed + it)
            c, s, p = _densify(params, opt, grad_acc, grad_cnt, cfg, extent, gen)
            if cfg.gate and d.prune_hidden:
                with torch.no_grad():
                    drop = hidden_everywhere(
                        params["means"].detach(), [views[i] for i in train_idx], cfg.gate_eps_mm
                    )
                if bool(drop.any()) and not bool(drop.all()):
                    p += _prune(params, opt, drop)
            grad_acc = torch.zeros(len(params["means"]), device=device)
            grad_cnt = torch.zeros(len(params["means"]), device=device)
            log.debug("iteration %d: cloned %d, split %d, pruned %d -> %d", it, c, s, p, len(params["means"]))
        # no reset late in the run: opacities need time to recover before export
        if d.reset_every and it > 0 and it % d.reset_every == 0 and it < reset_stop:
            _reset_opacity(params, opt, d.reset_opacity)
        loss = float(terms["total"].detach())
        p_snr = psnr(rgb.detach(), view.target)
        history["loss"].append(loss)
        history["psnr"].append(p_snr)
        history["count"].append(len(params["means"]))
        if on_iteration is not None:
            on_iteration(it, {"loss": loss, "psnr": p_snr, "count": len(params["means"])})
        if ckpt is not None and cfg.checkpoint_every and (it + 1) % cfg.checkpoint_every == 0:
            _save_checkpoint(ckpt, params, opt, it + 1, grad_acc, grad_cnt, cfg, extent)
    history["seconds"] = time.perf_counter() - t0
    history["params"] = params
    return to_gaussian_set(params), history


def _extent(means: torch.Tensor) -> float:
    """Half the bounding-box diagonal of the Gaussians (the 'scene' of this region), mm."""
    lo, hi = means.min(dim=0).values, means.max(dim=0).values
    return max(float(torch.linalg.norm(hi - lo)) * 0.5, 1.0)


@torch.no_grad()
def evaluate_views(params: dict, views: list[ViewTensors], cfg: GaussianStageConfig, which: list[int]):
    """Matte IoU (alpha > 0.5 vs matte > 0.5) and PSNR of the premultiplied RGB per view."""
    rows = []
    for i in which:
        v = views[i]
        out = render_view(params, v, cfg)
        a, m = out.alpha > 0.5, v.matte > 0.5
        union = int((a | m).sum())
        iou = int((a & m).sum()) / union if union else 1.0
        rows.append({"view": v.name, "iou": iou, "psnr": psnr(out.features[..., :3], v.target)})
    return rows
