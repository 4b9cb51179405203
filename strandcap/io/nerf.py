"""NeRF/Instant-NGP/nerfstudio ``transforms.json`` cameras.

Frames hold camera-to-world matrices in OpenGL axes (x right, y up, z backward); strandcap turns
them into OpenCV world-to-camera ``viewmats``: ``inv(c2w @ diag(1, -1, -1, 1))``. Intrinsics
come from ``fl_x``/``fl_y``/``cx``/``cy`` (or ``camera_angle_x``), globally or per frame;
``cx``/``cy`` default to the image centre. Distortion ``k1 k2 p1 p2 [k3]`` is undistorted on load.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np

from strandcap.core.conventions import GL_TO_CV
from strandcap.core.errors import FormatError
from strandcap.io.camera_records import ViewRecord, pinhole_K


def _image_size(path: Path):
    import cv2

    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    return None if img is None else (img.shape[1], img.shape[0])


def read_transforms(path: str | os.PathLike) -> list[ViewRecord]:
    path = Path(path)
    try:
        meta = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise FormatError(path, f"is not valid JSON (line {exc.lineno}: {exc.msg})") from None
    frames = meta.get("frames")
    if not isinstance(frames, list) or not frames:
        raise FormatError(path, "has no 'frames' list")
    root = path.parent
    records = []
    for i, fr in enumerate(frames):
        get = lambda k, fr=fr: fr.get(k, meta.get(k))  # noqa: E731 - per-frame overrides
        fp = fr.get("file_path")
        if not isinstance(fp, str):
            raise FormatError(path, f"frame {i} has no file_path")
        img = (root / fp).resolve()
        if not img.suffix:
            img = img.with_suffix(".png")  # the Blender synthetic scenes omit it
        try:
            c2w = np.asarray(fr["transform_matrix"], np.float64)
        except (KeyError, ValueError, TypeError):
            raise FormatError(path, f"frame {i} has no valid transform_matrix") from None
        if c2w.shape != (4, 4) or not np.all(np.isfinite(c2w)):
            raise FormatError(path, f"frame {i}: transform_matrix must be a finite 4x4 matrix")
        w, h = get("w"), get("h")
        if w is None or h is None:
            size = _image_size(img)
            if size is None:
                raise FormatError(path, f"frame {i}: no w/h given and {img} cannot be read")
            w, h = size
        w, h = int(w), int(h)
        fx, fy = get("fl_x"), get("fl_y")
        if fx is None:
            angle = get("camera_angle_x")
            if angle is None:
                raise FormatError(path, f"frame {i} has neither fl_x nor camera_angle_x")
            fx = 0.5 * w / math.tan(0.5 * float(angle))
        if fy is None:
            angle_y = get("camera_angle_y")
            fy = 0.5 * h / math.tan(0.5 * float(angle_y)) if angle_y is not None else fx
        cx = get("cx")
        cy = get("cy")
        K = pinhole_K(
            float(fx), float(fy), w / 2 if cx is None else float(cx), h / 2 if cy is None else float(cy)
        )
        dist = np.array([float(get(k) or 0.0) for k in ("k1", "k2", "p1", "p2", "k3")])
        c2w_cv = c2w @ GL_TO_CV
        try:
            vm = np.linalg.inv(c2w_cv)
        except np.linalg.LinAlgError:
            raise FormatError(path, f"frame {i}: transform_matrix is singular") from None
        mattes = {str(k): str((root / v).resolve()) for k, v in (fr.get("mattes") or {}).items()}
        records.append(
            ViewRecord(
                name=Path(fp).stem or f"frame{i:03d}",
                image_path=str(img),
                K=K,
                viewmat=vm,
                width=w,
                height=h,
                dist=dist if np.any(dist) else np.zeros(0),
                mattes=mattes,
            )
        )
    return records


def write_transforms(path, records: list[ViewRecord], unit_mm: float = 1.0) -> None:
    """Write records as ``transforms.json`` (per-frame intrinsics, OpenGL c2w)."""
    from strandcap.io.atomic import write_text_atomic

    root = Path(path).parent
    frames = []
    for r in records:
        c2w = np.linalg.inv(r.viewmat) @ GL_TO_CV
        c2w[:3, 3] /= unit_mm
        frames.append(
            {
                "file_path": os.path.relpath(r.image_path, root),
                "transform_matrix": c2w.tolist(),
                "fl_x": r.K[0, 0],
                "fl_y": r.K[1, 1],
                "cx": r.K[0, 2],
                "cy": r.K[1, 2],
                "w": r.width,
                "h": r.height,
            }
        )
    write_text_atomic(path, json.dumps({"frames": frames}, indent=1))
