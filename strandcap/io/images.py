"""Photographs and mattes: read to float32 in [0, 1], write 8/16-bit PNG, undistort.

Reading goes through OpenCV (PNG, JPEG, TIFF, EXR where OpenCV has it, BMP, WebP).
"""

from __future__ import annotations

import os

import numpy as np

from strandcap.core.errors import FormatError
from strandcap.io.atomic import write_bytes_atomic


def _cv2():
    import cv2

    return cv2


def _to_float(img: np.ndarray, path) -> np.ndarray:
    if img.dtype == np.uint8:
        return img.astype(np.float32) / 255.0
    if img.dtype == np.uint16:
        return img.astype(np.float32) / 65535.0
    if img.dtype.kind == "f":
        return img.astype(np.float32)
    raise FormatError(path, f"has unsupported pixel type {img.dtype}")


def read_image(path: str | os.PathLike) -> np.ndarray:
    """RGB image ``(H, W, 3)`` float32 in [0, 1] (sRGB values as stored)."""
    cv2 = _cv2()
    if not os.path.isfile(path):
        raise FormatError(path, "image file not found")
    img = cv2.imread(os.fspath(path), cv2.IMREAD_UNCHANGED)
    if img is None or img.size == 0:
        raise FormatError(path, "cannot be decoded as an image (corrupt or unknown format)")
    img = _to_float(img, path)
    if img.ndim == 2:
        img = np.repeat(img[:, :, None], 3, axis=2)
    elif img.shape[2] == 4:
        img = img[:, :, 2::-1]  # BGRA -> RGB (alpha dropped; mattes are separate files)
    elif img.shape[2] == 3:
        img = img[:, :, ::-1]
    else:
        raise FormatError(path, f"has {img.shape[2]} channels; expected 1, 3 or 4")
    img = np.ascontiguousarray(img)
    if not np.all(np.isfinite(img)):
        raise FormatError(path, "holds NaN or infinite pixel values")
    return img


def read_matte(path: str | os.PathLike) -> np.ndarray:
    """Alpha matte ``(H, W)`` float32: a grey image, or the alpha channel of an RGBA image.

    Values are returned as stored (float files may be out of range; validation reports it).
    """
    cv2 = _cv2()
    if not os.path.isfile(path):
        raise FormatError(path, "matte file not found")
    img = cv2.imread(os.fspath(path), cv2.IMREAD_UNCHANGED)
    if img is None or img.size == 0:
        raise FormatError(path, "cannot be decoded as an image (corrupt or unknown format)")
    img = _to_float(img, path)
    if img.ndim == 3:
        img = img[:, :, 3] if img.shape[2] == 4 else img[:, :, 0]
    img = np.ascontiguousarray(img)
    if not np.all(np.isfinite(img)):
        raise FormatError(path, "matte holds NaN or infinite values")
    return img


def write_image(path, image: np.ndarray, bits: int = 8) -> None:
    """Write an RGB ``(H, W, 3)`` or grey ``(H, W)`` image in [0, 1] as PNG, atomically."""
    cv2 = _cv2()
    img = np.clip(np.asarray(image, np.float64), 0.0, 1.0)
    scale, dtype = (255.0, np.uint8) if bits == 8 else (65535.0, np.uint16)
    img = np.round(img * scale).astype(dtype)
    if img.ndim == 3:
        img = img[:, :, ::-1]
    ok, buf = cv2.imencode(os.path.splitext(os.fspath(path))[1] or ".png", img)
    if not ok:
        raise FormatError(path, "OpenCV could not encode the image")
    write_bytes_atomic(path, buf.tobytes())


def undistort(image: np.ndarray, K: np.ndarray, dist: np.ndarray) -> np.ndarray:
    """Undistort an image taken with intrinsics ``K (3, 3)`` and OpenCV ``dist`` coefficients.

    The output keeps ``K``. strandcap's pixel centres are at +0.5 and OpenCV's remap at +0.0,
    so the principal point is shifted by half a pixel for OpenCV.
    """
    cv2 = _cv2()
    k_cv = np.array(K, np.float64)
    k_cv[0, 2] -= 0.5
    k_cv[1, 2] -= 0.5
    return cv2.undistort(image, k_cv, np.asarray(dist, np.float64), None, k_cv)
