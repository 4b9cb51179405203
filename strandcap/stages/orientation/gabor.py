"""Stage 0: 2D orientation maps from a Gabor filter bank (as Neural Haircut / GaussianHaircut).

Per image: grayscale, difference-of-Gaussians band-pass (sigma 0.4 and 10 px), then K real Gabor
kernels g_k (by default frequency 0.3 / px, sigma 1.2 px across the strand, 6 px along it; the
scalp-hair values of Neural Haircut are 0.23, 1.8 and 2.4, see :class:`OrientationConfig`). The response
F_k = |I * g_k|; the orientation is the strand direction of the strongest kernel, and the
confidence 1 / (V^2 + eps) with V = sum_k d(theta*, theta_k)^2 F_k / sum_k F_k (d: undirected
angle difference) is high where one direction dominates.

Angles are undirected, in [0, pi), measured in the image from +x (right) toward +y (down), the
convention of the synthetic ground-truth maps.

Two implementations of the same linear filters (reflect-101 borders, the same truncated
kernels): :func:`orientation_map` works in the frequency domain with torch on the input's device
(one FFT of the image, one per kernel chunk), :func:`orientation_map_reference` filters with
OpenCV kernel by kernel.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

#: Stage 0 fields that must be above 0 (all of them: counts, widths and a frequency).
POSITIVE_FIELDS = frozenset(
    {"n_orientations", "dog_sigmas", "frequency", "sigma_x", "sigma_y", "eps", "chunk"}
)


@dataclass
class OrientationConfig:
    """Gabor filter bank (DESIGN.md, stage 0).

    Attributes:
        n_orientations: number of kernels over [0, pi) (180: one per degree).
        dog_sigmas: (fine, coarse) sigmas in px of the difference-of-Gaussians band-pass.
        frequency: carrier frequency, cycles per px (0.3: a period of ~3.3 px).
        sigma_x: envelope sigma across the strand (along the carrier), px.
        sigma_y: envelope sigma along the strand, px. Facial hair is thin, sparse and
            straight over a few pixels, so a long envelope pays: measured on synthetic
            eyebrow / beard views at 512 px (64 spp), the median error above median confidence
            is 12.4 / 13.4 deg with Neural Haircut's (0.23, 1.8, 2.4) and 9.8 / 9.7 deg with
            these (0.3, 1.2, 6.0); 8 px gains a little more on straight hair but blurs curls.
        eps: confidence = 1 / (V^2 + eps).
        chunk: kernels filtered per batch (bounds memory: chunk x H x W complex values).
    """

    n_orientations: int = 180
    dog_sigmas: tuple[float, float] = (0.4, 10.0)
    frequency: float = 0.3
    sigma_x: float = 1.2
    sigma_y: float = 6.0
    eps: float = 1e-4
    chunk: int = 24

    def angles(self) -> np.ndarray:
        """Strand direction of each kernel, ``(K,)`` radians in [0, pi)."""
        return np.arange(self.n_orientations) * (math.pi / self.n_orientations)


def gaussian_kernel(sigma: float) -> np.ndarray:
    """Normalised 2D Gaussian ``(k, k)``, k = 2 ceil(3 sigma) + 1 (at least 3)."""
    r = max(int(math.ceil(3.0 * sigma)), 1)
    x = np.arange(-r, r + 1, dtype=np.float64)
    g = np.exp(-0.5 * (x / sigma) ** 2)
    g /= g.sum()
    return np.outer(g, g)


def gabor_kernels(cfg: OrientationConfig) -> np.ndarray:
    """The real Gabor bank ``(K, k, k)`` float64, kernel k tuned to strands at ``cfg.angles()[k]``.

    The carrier runs across the strand (direction theta + pi/2), the longer envelope axis along
    it; each kernel has zero mean so flat regions give no response.
    """
    r = int(math.ceil(3.0 * max(cfg.sigma_x, cfg.sigma_y)))
    y, x = np.mgrid[-r : r + 1, -r : r + 1].astype(np.float64)
    out = np.empty((cfg.n_orientations, 2 * r + 1, 2 * r + 1))
    for k, phi in enumerate(cfg.angles()):
        c, s = math.cos(phi + math.pi / 2), math.sin(phi + math.pi / 2)
        across = x * c + y * s
        along = -x * s + y * c
        env = np.exp(-0.5 * ((across / cfg.sigma_x) ** 2 + (along / cfg.sigma_y) ** 2))
        g = env * np.cos(2 * math.pi * cfg.frequency * across)
        g -= env * (g.sum() / env.sum())  # zero mean, keeping the envelope's shape
        out[k] = g
    return out


def to_gray(image) -> np.ndarray | torch.Tensor:
    """Luma of an ``(H, W, 3)`` image (Rec. 709), or the ``(H, W)`` image itself."""
    if image.ndim == 3:
        w = [0.2126, 0.7152, 0.0722]
        if isinstance(image, torch.Tensor):
            return image[..., :3] @ torch.tensor(w, dtype=image.dtype, device=image.device)
        return np.asarray(image, np.float64)[..., :3] @ np.array(w)
    return image


def _pad_size(cfg: OrientationConfig) -> int:
    return max(gaussian_kernel(cfg.dog_sigmas[1]).shape[0] // 2, gabor_kernels_radius(cfg)) + 1


def gabor_kernels_radius(cfg: OrientationConfig) -> int:
    return int(math.ceil(3.0 * max(cfg.sigma_x, cfg.sigma_y)))


def _fast_size(n: int) -> int:
    """Smallest 5-smooth integer >= n (FFT sizes with only factors 2, 3, 5 are fastest)."""
    while True:
        m = n
        for f in (2, 3, 5):
            while m % f == 0:
                m //= f
        if m == 1:
            return n
        n += 1


def _pad(x: torch.Tensor, p: int) -> torch.Tensor:
    """Reflect-101 pad by ``p``, then zeros up to fast FFT sizes (beyond the reach of any
    kernel from the kept centre, so the crop is exact)."""
    x = torch.nn.functional.pad(x[None, None], (p, p, p, p), mode="reflect")[0, 0]
    h, w = x.shape
    return torch.nn.functional.pad(x, (0, _fast_size(w) - w, 0, _fast_size(h) - h))


def _spectra(kernels: torch.Tensor, shape: tuple[int, int]) -> torch.Tensor:
    """rfft2 of ``kernels (K, k, k)`` centred at the origin of an ``shape`` grid: ``(K, H, W//2+1)``."""
    k = kernels.shape[-1]
    h, w = shape
    full = torch.zeros((kernels.shape[0], h, w), dtype=kernels.dtype, device=kernels.device)
    full[:, :k, :k] = kernels
    full = torch.roll(full, shifts=(-(k // 2), -(k // 2)), dims=(1, 2))
    return torch.fft.rfft2(full)


def orientation_map(image, cfg: OrientationConfig | None = None):
    """Orientation and confidence of one image.

    Args:
        image: ``(H, W, 3)`` RGB or ``(H, W)`` grey, numpy or torch (any device), values ~[0, 1].
        cfg: filter bank parameters.

    Returns:
        ``(angle, confidence, strength)``, each ``(H, W)`` float32 on the input's device (numpy
        in, numpy out): undirected strand angle in [0, pi), confidence 1 / (V^2 + eps) (0 where
        there is no response), and the strongest response max_k F_k.
    """
    cfg = cfg or OrientationConfig()
    as_numpy = not isinstance(image, torch.Tensor)
    img = torch.as_tensor(np.asarray(image, np.float32)) if as_numpy else image
    gray = to_gray(img.to(torch.float32))
    h, w = gray.shape
    p = _pad_size(cfg)
    if min(h, w) <= p:
        raise ValueError(f"image of {w}x{h} px is too small for the orientation filters (needs > {p} px)")
    padded = _pad(gray, p)
    shape = tuple(padded.shape)
    dev = padded.device
    dog = torch.as_tensor(
        np.stack([_embed(gaussian_kernel(cfg.dog_sigmas[0]), gaussian_kernel(cfg.dog_sigmas[1]).shape[0])])
        - np.stack([gaussian_kernel(cfg.dog_sigmas[1])]),
        dtype=torch.float32,
        device=dev,
    )
    spec = torch.fft.rfft2(padded) * _spectra(dog, shape)[0]
    # band-passed image, cropped and padded again so the Gabor stage sees reflect-101 borders
    band = torch.fft.irfft2(spec, s=shape)[p : p + h, p : p + w]
    band_p = _pad(band, p)
    spec = torch.fft.rfft2(band_p)
    gab = torch.as_tensor(gabor_kernels(cfg), dtype=torch.float32, device=dev)
    theta = torch.as_tensor(cfg.angles(), dtype=torch.float32, device=dev)
    best = torch.full((h, w), -1.0, device=dev)
    best_k = torch.zeros((h, w), dtype=torch.long, device=dev)
    total = torch.zeros((h, w), device=dev)
    responses = torch.empty((cfg.n_orientations, h, w), dtype=torch.float16, device=dev)
    for a in range(0, cfg.n_orientations, cfg.chunk):
        f = torch.fft.irfft2(spec[None] * _spectra(gab[a : a + cfg.chunk], shape), s=shape)
        f = f[:, p : p + h, p : p + w].abs()
        responses[a : a + f.shape[0]] = f.to(torch.float16)
        m, i = f.max(dim=0)
        better = m > best
        best = torch.where(better, m, best)
        best_k = torch.where(better, i + a, best_k)
        total += f.sum(dim=0)
    angle = theta[best_k]
    var = torch.zeros((h, w), device=dev)
    for a in range(0, cfg.n_orientations, cfg.chunk):
        d = _undirected(theta[a : a + cfg.chunk, None, None] - angle[None])
        var += (d * d * responses[a : a + cfg.chunk].to(torch.float32)).sum(dim=0)
    has = total > 0
    var = torch.where(has, var / torch.where(has, total, torch.ones_like(total)), torch.zeros_like(var))
    conf = torch.where(has, 1.0 / (var * var + cfg.eps), torch.zeros_like(var))
    out = (angle, conf, best.clamp_min(0))
    return tuple(x.cpu().numpy().astype(np.float32) for x in out) if as_numpy else out


def _embed(kernel: np.ndarray, size: int) -> np.ndarray:
    """``kernel`` centred in a ``(size, size)`` zero array."""
    out = np.zeros((size, size))
    o = (size - kernel.shape[0]) // 2
    out[o : o + kernel.shape[0], o : o + kernel.shape[0]] = kernel
    return out


def _undirected(d):
    """Undirected angle difference in [0, pi/2] of angle differences ``d`` (radians)."""
    d = torch.remainder(d, math.pi)
    return torch.minimum(d, math.pi - d)


def gabor_responses_reference(image, cfg: OrientationConfig | None = None) -> np.ndarray:
    """|band-passed image * g_k| for every kernel, ``(K, H, W)`` float64, by OpenCV filtering."""
    import cv2

    cfg = cfg or OrientationConfig()
    gray = np.asarray(to_gray(np.asarray(image, np.float64)), np.float64)
    border = cv2.BORDER_REFLECT_101
    fine = cv2.filter2D(gray, -1, gaussian_kernel(cfg.dog_sigmas[0]), borderType=border)
    coarse = cv2.filter2D(gray, -1, gaussian_kernel(cfg.dog_sigmas[1]), borderType=border)
    band = fine - coarse
    return np.stack([np.abs(cv2.filter2D(band, -1, g, borderType=border)) for g in gabor_kernels(cfg)])


def orientation_map_reference(image, cfg: OrientationConfig | None = None):
    """Plain version of :func:`orientation_map`: OpenCV filtering kernel by kernel, numpy."""
    cfg = cfg or OrientationConfig()
    theta = cfg.angles()
    f = gabor_responses_reference(image, cfg)
    k = np.argmax(f, axis=0)
    angle = theta[k]
    d = np.remainder(theta[:, None, None] - angle[None], np.pi)
    d = np.minimum(d, np.pi - d)
    total = f.sum(0)
    var = np.where(total > 0, (d * d * f).sum(0) / np.maximum(total, 1e-30), 0.0)
    conf = np.where(total > 0, 1.0 / (var * var + cfg.eps), 0.0)
    return angle.astype(np.float32), conf.astype(np.float32), f.max(0).astype(np.float32)
