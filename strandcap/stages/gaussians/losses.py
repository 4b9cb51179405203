"""Stage I losses (DESIGN.md): premultiplied-matte RGB (L1 + D-SSIM), confidence-weighted
orientation, and mask (gated accumulated opacity against the matte). Shapes are ``[H, W, C]``."""

from __future__ import annotations

import math

import torch
from torch import Tensor

from strandcap.render.projection import quat_to_rotmat

SSIM_SIZE = 11  # the D-SSIM window (3DGS)


def _window(size: int, sigma: float, channels: int, like: Tensor) -> Tensor:
    x = torch.arange(size, dtype=like.dtype, device=like.device) - size // 2
    g = torch.exp(-0.5 * (x / sigma) ** 2)
    g = g / g.sum()
    return (g[:, None] * g[None, :]).expand(channels, 1, size, size).contiguous()


def ssim(a: Tensor, b: Tensor, size: int = 11, sigma: float = 1.5) -> Tensor:
    """Mean structural similarity of images ``a, b [H, W, C]`` in [0, 1] (Gaussian window).

    The plain reference for :func:`d_ssim`, which the loss uses."""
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


def _nonzero_box(support: Tensor, grow: int) -> tuple[int, int, int, int] | None:
    """``(y0, y1, x0, x1)``, half-open, of the True pixels of ``support [H, W]`` grown by
    ``grow`` pixels and clipped to the image; None when there are none."""
    with torch.no_grad():
        rows = torch.nonzero(support.any(1)).flatten()
        cols = torch.nonzero(support.any(0)).flatten()
    if len(rows) == 0:
        return None
    h, w = support.shape
    return (
        max(int(rows[0]) - grow, 0),
        min(int(rows[-1]) + grow + 1, h),
        max(int(cols[0]) - grow, 0),
        min(int(cols[-1]) + grow + 1, w),
    )


def d_ssim(a: Tensor, b: Tensor, size: int = 11, sigma: float = 1.5) -> Tensor:
    """``1 - ssim(a, b)`` of images ``a, b [H, W, C]``, fast and exact.

    Where both images are zero over a whole window, SSIM is exactly 1 (``c1 c2 / c1 c2``), so
    only the bounding box of the non-zero pixels, grown by twice the window radius (so that the
    gradient at zero pixels next to the content is kept too), is computed; the sum of
    ``1 - ssim`` there is divided by every pixel. The window is applied as two 1D passes
    over the five stacked moment maps in one call each. Same value and gradient as
    :func:`ssim` (tested); a premultiplied eyebrow fills about a fifth of a frame.
    """
    h, w, c = a.shape
    r = size // 2
    box = _nonzero_box((a.detach() != 0).any(-1) | (b != 0).any(-1), 2 * r)
    if box is None:
        return a.sum() * 0.0
    y0, y1, x0, x1 = box
    x = a[y0:y1, x0:x1].permute(2, 0, 1)
    y = b[y0:y1, x0:x1].permute(2, 0, 1)
    stack = torch.cat([x, y, x * x, y * y, x * y])[None]  # [1, 5C, h, w]
    k = torch.arange(size, dtype=a.dtype, device=a.device) - r
    g = torch.exp(-0.5 * (k / sigma) ** 2)
    g = g / g.sum()
    n = stack.shape[1]
    f = torch.nn.functional.conv2d
    m = f(
        f(stack, g.view(1, 1, size, 1).expand(n, 1, size, 1), padding=(r, 0), groups=n),
        g.view(1, 1, 1, size).expand(n, 1, 1, size),
        padding=(0, r),
        groups=n,
    )[0]
    mx, my = m[:c], m[c : 2 * c]
    sxx, syy, sxy = m[2 * c : 3 * c] - mx * mx, m[3 * c : 4 * c] - my * my, m[4 * c :] - mx * my
    c1, c2 = 0.01**2, 0.03**2
    s = ((2 * mx * my + c1) * (2 * sxy + c2)) / ((mx * mx + my * my + c1) * (sxx + syy + c2))
    return (1.0 - s).sum() / (h * w * c)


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
    """The stage I loss terms and their weighted total (key ``"total"``).

    Every term is computed on the bounding box of the pixels where the render, the target or
    the matte is non-zero, grown by the D-SSIM window's reach, and normalised by the whole
    image: outside it each term is exactly zero, so this is the full-image loss (tested) at
    the cost of the region's pixels.
    """
    h, w = matte.shape
    n_pix = h * w
    support = (alpha.detach() > 0) | (matte > 0) | (target_rgb != 0).any(-1)
    y0, y1, x0, x1 = _nonzero_box(support, 2 * (SSIM_SIZE // 2)) or (0, 1, 0, 1)
    crop = lambda t: t[y0:y1, x0:x1]  # noqa: E731
    rendered_rgb, rendered_dir, alpha = crop(rendered_rgb), crop(rendered_dir), crop(alpha)
    target_rgb, matte, target_dir, dir_weight = (
        crop(target_rgb),
        crop(matte),
        crop(target_dir),
        crop(dir_weight),
    )
    l1 = torch.sum(torch.abs(rendered_rgb - target_rgb)) / (n_pix * rendered_rgb.shape[-1])
    area = rendered_rgb.shape[0] * rendered_rgb.shape[1]
    dssim = d_ssim(rendered_rgb, target_rgb, SSIM_SIZE) * (area / n_pix)
    rgb = (1 - ssim_weight) * l1 + ssim_weight * dssim
    norm = torch.sqrt((rendered_dir * rendered_dir).sum(-1) + 1e-8)
    cos = (rendered_dir * target_dir).sum(-1) / norm
    wsum = dir_weight.sum().clamp_min(1e-6)
    direction = torch.sum(dir_weight * 0.5 * (1.0 - cos)) / wsum
    mask = torch.sum(torch.abs(alpha - matte)) / n_pix
    total = rgb + direction_weight * direction + mask_weight * mask
    return {"total": total, "rgb": rgb, "direction": direction, "mask": mask}


def stage_losses_reference(
    rendered_rgb,
    rendered_dir,
    alpha,
    target_rgb,
    matte,
    target_dir,
    dir_weight,
    ssim_weight: float,
    direction_weight: float,
    mask_weight: float,
) -> dict[str, Tensor]:
    """Plain full-image form of :func:`stage_losses` (same arguments and result)."""
    l1 = torch.mean(torch.abs(rendered_rgb - target_rgb))
    rgb = (1 - ssim_weight) * l1 + ssim_weight * (1.0 - ssim(rendered_rgb, target_rgb, SSIM_SIZE))
    norm = torch.sqrt((rendered_dir * rendered_dir).sum(-1) + 1e-8)
    cos = (rendered_dir * target_dir).sum(-1) / norm
    direction = torch.sum(dir_weight * 0.5 * (1.0 - cos)) / dir_weight.sum().clamp_min(1e-6)
    mask = torch.mean(torch.abs(alpha - matte))
    total = rgb + direction_weight * direction + mask_weight * mask
    return {"total": total, "rgb": rgb, "direction": direction, "mask": mask}
