"""Orientation maps of a view: container, save, load, preview (the capture-wide stage is
:func:`strandcap.pipeline.orientation_stage`)."""

from __future__ import annotations

import io
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np


@dataclass
class OrientationMaps:
    """Stage 0 output for one view.

    Attributes:
        name: the view's name.
        angle: ``(H, W)`` float32 undirected strand angle in [0, pi), image x toward y.
        confidence: ``(H, W)`` float32 Gabor confidence (larger = one dominant direction).
    """

    name: str
    angle: np.ndarray
    confidence: np.ndarray


def save_orientations(maps: OrientationMaps, path) -> None:
    """Write one view's maps as ``.npz`` (angle, confidence), atomically."""
    from strandcap.io.atomic import write_bytes_atomic

    buf = io.BytesIO()
    np.savez_compressed(
        buf, angle=maps.angle.astype(np.float32), confidence=maps.confidence.astype(np.float32)
    )
    write_bytes_atomic(path, buf.getvalue())


def load_orientations(path) -> OrientationMaps:
    """Read maps written by :func:`save_orientations`; bad files raise FormatError."""
    from strandcap.core.errors import FormatError

    try:
        with np.load(path) as z:
            angle, conf = z["angle"], z["confidence"]
    except (OSError, KeyError, ValueError) as exc:
        raise FormatError(path, f"not an orientation map ({exc})") from None
    if angle.shape != conf.shape or angle.ndim != 2:
        raise FormatError(path, "angle and confidence must be two maps of the same size")
    return OrientationMaps(Path(path).stem, angle, conf)


def orientation_preview(
    angle: np.ndarray, confidence: np.ndarray, matte: np.ndarray | None = None
) -> np.ndarray:
    """``(H, W, 3)`` RGB: hue = angle (undirected, 180 deg around the colour wheel), brightness =
    confidence relative to its 99th percentile, times the matte if given."""
    import cv2

    c = np.asarray(confidence, np.float64)
    scale = np.percentile(c[c > 0], 99) if (c > 0).any() else 1.0
    val = np.clip(c / max(scale, 1e-12), 0.0, 1.0)
    if matte is not None:
        val = val * np.clip(matte, 0.0, 1.0)
    hsv = np.stack(
        [np.nan_to_num(angle) / math.pi * 179.0, np.full(angle.shape, 255.0), val * 255.0], axis=-1
    ).astype(np.uint8)
    return cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB).astype(np.float32) / 255.0
