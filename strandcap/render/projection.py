"""EWA projection of 3D Gaussians into one camera (Zwicker et al. 2002, as in 3DGS), in torch.

Differentiable with autograd and device-agnostic: everything runs on the device of ``means``.
Shapes follow gsplat: ``N`` Gaussians, one camera.
"""

from __future__ import annotations

from typing import NamedTuple

import torch
from torch import Tensor


class Projected(NamedTuple):
    """Screen-space Gaussians of one view.

    Attributes:
        means2d: ``[N, 2]`` pixel coordinates of the centres (pixel centres at +0.5).
        conics: ``[N, 3]`` inverse 2D covariance (a, b, c) of [[a, b], [b, c]], 1/px^2.
        depths: ``[N]`` camera-space z of the centres, mm.
        radii: ``[N]`` int pixel radius of the 3-sigma footprint; 0 = culled.
    """

    means2d: Tensor
    conics: Tensor
    depths: Tensor
    radii: Tensor


def quat_to_rotmat(quats: Tensor) -> Tensor:
    """Rotation matrices ``[N, 3, 3]`` from wxyz quaternions ``[N, 4]`` (normalised here)."""
    q = quats / quats.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    w, x, y, z = q.unbind(-1)
    return torch.stack(
        [
            1 - 2 * (y * y + z * z),
            2 * (x * y - w * z),
            2 * (x * z + w * y),
            2 * (x * y + w * z),
            1 - 2 * (x * x + z * z),
            2 * (y * z - w * x),
            2 * (x * z - w * y),
            2 * (y * z + w * x),
            1 - 2 * (x * x + y * y),
        ],
        dim=-1,
    ).reshape(*q.shape[:-1], 3, 3)


def covariances(quats: Tensor, log_scales: Tensor) -> Tensor:
    """World covariances ``[N, 3, 3]`` = R S S^T R^T from ``quats [N, 4]``, ``log_scales [N, 3]``."""
    r = quat_to_rotmat(quats)
    m = r * torch.exp(log_scales)[..., None, :]
    return m @ m.transpose(-1, -2)


def project(
    means: Tensor,  # [N, 3] mm
    quats: Tensor,  # [N, 4] wxyz
    log_scales: Tensor,  # [N, 3]
    viewmat: Tensor,  # [4, 4] world -> camera (OpenCV)
    K: Tensor,  # [3, 3]
    width: int,
    height: int,
    near: float = 1.0,
    blur: float = 0.3,
) -> Projected:
    """Project Gaussians to the image (EWA splatting with the 3DGS low-pass ``blur`` px^2).

    Gaussians with z below ``near`` mm, or whose footprint misses the image, get radius 0.
    """
    dtype, dev = means.dtype, means.device
    viewmat = torch.as_tensor(viewmat, dtype=dtype, device=dev)
    K = torch.as_tensor(K, dtype=dtype, device=dev)
    rot, t = viewmat[:3, :3], viewmat[:3, 3]
    pc = means @ rot.T + t
    x, y, z = pc.unbind(-1)
    valid = z > near
    zs = torch.where(valid, z, torch.ones_like(z))
    fx, fy, cx, cy, skew = K[0, 0], K[1, 1], K[0, 2], K[1, 2], K[0, 1]
    u = fx * x / zs + skew * y / zs + cx
    v = fy * y / zs + cy
    # clamp the Jacobian's x/z, y/z to a little beyond the view frustum, as 3DGS does
    lim_x = 1.3 * (0.5 * width / fx)
    lim_y = 1.3 * (0.5 * height / fy)
    tx = (x / zs).clamp(-lim_x - cx / fx, lim_x + (width - cx) / fx) * zs
    ty = (y / zs).clamp(-lim_y - cy / fy, lim_y + (height - cy) / fy) * zs
    zero = torch.zeros_like(zs)
    jac = torch.stack(
        [fx / zs, skew / zs, -(fx * tx + skew * ty) / (zs * zs), zero, fy / zs, -fy * ty / (zs * zs)], dim=-1
    ).reshape(-1, 2, 3)
    cov = covariances(quats, log_scales)
    cam_cov = rot @ cov @ rot.T
    cov2 = jac @ cam_cov @ jac.transpose(-1, -2)
    a = cov2[:, 0, 0] + blur
    b = cov2[:, 0, 1]
    c = cov2[:, 1, 1] + blur
    det = (a * c - b * b).clamp_min(1e-12)
    conics = torch.stack([c / det, -b / det, a / det], dim=-1)
    with torch.no_grad():
        mid = 0.5 * (a + c)
        lam = mid + torch.sqrt((mid * mid - det).clamp_min(0.1))
        radii = torch.ceil(3.0 * torch.sqrt(lam)).to(torch.int64)
        inside = (u + radii > 0) & (u - radii < width) & (v + radii > 0) & (v - radii < height)
        radii = torch.where(valid & inside & (det > 1e-12), radii, torch.zeros_like(radii))
    means2d = torch.stack([u, v], dim=-1)
    return Projected(means2d, conics, z, radii)
