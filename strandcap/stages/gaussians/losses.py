"""Stage I losses (DESIGN.md): premultiplied-matte RGB (L1 + D-SSIM), confidence-weighted
orientation, and mask (gated accumulated opacity against the matte). Shapes are ``[H, W, C]``."""

from __future__ import annotations

import math

import torch
from torch import Tensor

from strandcap.render.projection import quat_to_rotmat


def _window(size: int, sigma: float, channels: int, like: Tensor) -> Tensor:
    x = torch.arange(size, dtype=like.dtype, device=like.device) - size // 2
    g = torch.exp(-0.5 * (x / sigma) ** 2)
    g = g / g.sum()
    return (g[:, None] * g[None, :]).expand(channels, 1, size, size).contiguous()


def ssim(a: Tensor, b: Tensor, size: int = 11, sigma: float = 1.5) -> Tensor:
    """Mean structural similarity of images ``a, b [H, W, C]`` in [0, 1] (Gaussian window)."""
    c = a.shape[-1]
    x, y = a.permute(2, 0, 1)[None], b.permute(2, 0, 1)[None]
    w = _window(size, sigma, c, a)
    conv = lambda t: torch.nn.functional.conv2d(t, w, padding=size // 2, groups=c)  # noqa: E731
    mx, my = conv(x), conv(y)
    sxx = conv(x * x) - mx * mx
    syy = conv(y * y) - my * my
    sxy = conv(x * y) - mx * my
    c1, c2 = 0.01**2, 0.03**2
    s = ((2 * mx * my + c1) * (2 * sxy + c2)) / ((mx * mx + my * my + c1) * (sxx + syy + c2))
    return s.mean()


def psnr(a: Tensor, b: Tensor) -> float:
    mse = float(torch.mean((a - b) ** 2))
    return 10.0 * math.log10(1.0 / max(mse, 1e-12))


def direction_features(
    means: Tensor,  # [N, 3]
    quats: Tensor,  # [N, 4]
    log_scales: Tensor,  # [N, 3]
    viewmat: Tensor,  # [4, 4]
    K: Tensor,  # [3, 3]
) -> Tensor:
    """Sign-invariant projected principal axis ``[N, 2]`` = (cos 2 theta, sin 2 theta), theta
    the image angle (x toward y) of the longest axis projected through the camera at the centre."""
    rot = quat_to_rotmat(quats)
    axis = torch.gather(rot, 2, log_scales.argmax(dim=1)[:, None, None].expand(-1, 3, 1))[..., 0]
    r, t = viewmat[:3, :3], viewmat[:3, 3]
    pc = means @ r.T + t
    ac = axis @ r.T
    z = pc[:, 2:3].clamp_min(1e-3)
    fx, fy, skew = K[0, 0], K[1, 1], K[0, 1]
    dx = fx * (ac[:, 0:1] * z - pc[:, 0:1] * ac[:, 2:3]) + skew * (ac[:, 1:2] * z - pc[:, 1:2] * ac[:, 2:3])
    dy = fy * (ac[:, 1:2] * z - pc[:, 1:2] * ac[:, 2:3])
    n2 = (dx * dx + dy * dy).clamp_min(1e-12)
    return torch.cat([(dx * dx - dy * dy) / n2, 2 * dx * dy / n2], dim=1)


def stage_losses(
    rendered_rgb: Tensor,  # [H, W, 3]
    rendered_dir: Tensor,  # [H, W, 2] alpha-weighted (cos 2t, sin 2t)
    alpha: Tensor,  # [H, W] gated accumulated opacity
    target_rgb: Tensor,  # [H, W, 3] photograph times matte
    matte: Tensor,  # [H, W]
    target_dir: Tensor,  # [H, W, 2] (cos 2t, sin 2t) of the Gabor angle
    dir_weight: Tensor,  # [H, W] confidence weight inside the matte, in [0, 1]
    ssim_weight: float,
    direction_weight: float,
    mask_weight: float,
) -> dict[str, Tensor]:
    """The stage I loss terms and their weighted total (key ``"total"``)."""
    l1 = torch.mean(torch.abs(rendered_rgb - target_rgb))
    d_ssim = 1.0 - ssim(rendered_rgb, target_rgb)
    rgb = (1 - ssim_weight) * l1 + ssim_weight * d_ssim
    norm = torch.sqrt((rendered_dir * rendered_dir).sum(-1) + 1e-8)
    cos = (rendered_dir * target_dir).sum(-1) / norm
    wsum = dir_weight.sum().clamp_min(1e-6)
    direction = torch.sum(dir_weight * 0.5 * (1.0 - cos)) / wsum
    mask = torch.mean(torch.abs(alpha - matte))
    total = rgb + direction_weight * direction + mask_weight * mask
    return {"total": total, "rgb": rgb, "direction": direction, "mask": mask}
