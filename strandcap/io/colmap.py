"""COLMAP sparse models (``cameras``/``images`` as ``.txt`` or ``.bin``).

COLMAP already uses OpenCV axes and world-to-camera poses (``qvec`` wxyz, ``tvec``), and puts
the centre of the top-left pixel at (0.5, 0.5) like strandcap. Supported models: PINHOLE and
SIMPLE_PINHOLE as they are; SIMPLE_RADIAL, RADIAL and OPENCV are undistorted on load (their
images and mattes are remapped to the pinhole part). Other models are refused.
"""

from __future__ import annotations

import os
import struct
from pathlib import Path

import numpy as np

from strandcap.core.errors import FormatError
from strandcap.io.camera_records import ViewRecord, pinhole_K, qvec_to_rotmat

#: model id -> (name, number of parameters)
MODELS = {
    0: ("SIMPLE_PINHOLE", 3),
    1: ("PINHOLE", 4),
    2: ("SIMPLE_RADIAL", 4),
    3: ("RADIAL", 5),
    4: ("OPENCV", 8),
    5: ("OPENCV_FISHEYE", 8),
    6: ("FULL_OPENCV", 12),
    7: ("FOV", 5),
    8: ("SIMPLE_RADIAL_FISHEYE", 4),
    9: ("RADIAL_FISHEYE", 5),
    10: ("THIN_PRISM_FISHEYE", 12),
}
MODEL_IDS = {name: (mid, n) for mid, (name, n) in MODELS.items()}


def intrinsics(model: str, params, path) -> tuple[np.ndarray, np.ndarray]:
    """``(K (3, 3), dist)`` for a COLMAP camera model; refuses models strandcap cannot undistort."""
    p = list(map(float, params))
    if model == "SIMPLE_PINHOLE":
        return pinhole_K(p[0], p[0], p[1], p[2]), np.zeros(0)
    if model == "PINHOLE":
        return pinhole_K(p[0], p[1], p[2], p[3]), np.zeros(0)
    if model == "SIMPLE_RADIAL":
        return pinhole_K(p[0], p[0], p[1], p[2]), np.array([p[3], 0.0, 0.0, 0.0])
    if model == "RADIAL":
        return pinhole_K(p[0], p[0], p[1], p[2]), np.array([p[3], p[4], 0.0, 0.0])
    if model == "OPENCV":
        return pinhole_K(p[0], p[1], p[2], p[3]), np.array(p[4:8])
    raise FormatError(
        path,
        f"uses camera model {model}, which strandcap cannot undistort; undistort the "
        "images with `colmap image_undistorter` first",
    )


def _find(folder: Path, stem: str) -> tuple[Path, bool]:
    for ext, binary in ((".bin", True), (".txt", False)):
        if (folder / f"{stem}{ext}").is_file():
            return folder / f"{stem}{ext}", binary
    raise FormatError(folder / f"{stem}.bin", f"not found (nor {stem}.txt)")


def _read_cameras_txt(path):
    cams = {}
    for no, line in enumerate(open(path, encoding="utf-8"), 1):
        if not line.strip() or line.startswith("#"):
            continue
        t = line.split()
        if len(t) < 4 or t[1] not in MODEL_IDS:
            raise FormatError(path, f"line {no}: bad camera record")
        n = MODEL_IDS[t[1]][1]
        if len(t) != 4 + n:
            raise FormatError(path, f"line {no}: {t[1]} needs {n} parameters, got {len(t) - 4}")
        cams[int(t[0])] = (t[1], int(t[2]), int(t[3]), [float(x) for x in t[4:]])
    return cams


def _read_cameras_bin(path):
    data = open(path, "rb").read()
    (n,), pos = struct.unpack_from("<Q", data, 0), 8
    cams = {}
    for _ in range(n):
        cid, mid, w, h = struct.unpack_from("<iiQQ", data, pos)
        pos += 24
        if mid not in MODELS:
            raise FormatError(path, f"unknown camera model id {mid}")
        name, k = MODELS[mid]
        params = struct.unpack_from(f"<{k}d", data, pos)
        pos += 8 * k
        cams[cid] = (name, w, h, list(params))
    if pos != len(data):
        raise FormatError(path, f"{len(data) - pos} unexpected trailing bytes")
    return cams


def _read_images_txt(path):
    images = []
    lines = [ln for ln in open(path, encoding="utf-8") if not ln.startswith("#")]
    # Records come in pairs: pose line, then a (possibly empty) 2D points line.
    i = 0
    while i < len(lines):
        t = lines[i].split()
        if not t:
            i += 1
            continue
        if len(t) < 10:
            raise FormatError(path, f"bad image record {lines[i].strip()!r}")
        q = [float(x) for x in t[1:5]]
        tv = [float(x) for x in t[5:8]]
        images.append((int(t[0]), q, tv, int(t[8]), " ".join(t[9:])))
        i += 2
    return images


def _read_images_bin(path):
    data = open(path, "rb").read()
    (n,), pos = struct.unpack_from("<Q", data, 0), 8
    images = []
    for _ in range(n):
        vals = struct.unpack_from("<i7di", data, pos)
        pos += 64
        end = data.index(b"\0", pos)
        name = data[pos:end].decode("utf-8")
        pos = end + 1
        (n2d,) = struct.unpack_from("<Q", data, pos)
        pos += 8 + 24 * n2d
        if pos > len(data):
            raise FormatError(path, "truncated in the 2D points of an image")
        images.append((vals[0], list(vals[1:5]), list(vals[5:8]), vals[8], name))
    return images


def read_colmap(folder: str | os.PathLike, images_dir: str | os.PathLike | None = None):
    """View records from a COLMAP model folder (``sparse/0``); images from ``images_dir``."""
    folder = Path(folder)
    cam_path, cam_bin = _find(folder, "cameras")
    img_path, img_bin = _find(folder, "images")
    try:
        cams = _read_cameras_bin(cam_path) if cam_bin else _read_cameras_txt(cam_path)
    except (struct.error, ValueError, IndexError) as exc:
        raise FormatError(cam_path, f"truncated or corrupt ({exc})") from None
    try:
        imgs = _read_images_bin(img_path) if img_bin else _read_images_txt(img_path)
    except (struct.error, ValueError, IndexError) as exc:
        raise FormatError(img_path, f"truncated or corrupt ({exc})") from None
    if not imgs:
        raise FormatError(img_path, "lists no images")
    if images_dir is None:
        # sparse/0 -> the capture root holds images/
        root = folder.parent.parent if folder.parent.name == "sparse" else folder.parent
        images_dir = root / "images"
    records = []
    for _, q, tv, cid, name in sorted(imgs, key=lambda r: r[4]):
        if cid not in cams:
            raise FormatError(img_path, f"image {name} uses camera {cid}, which is not defined")
        model, w, h, params = cams[cid]
        K, dist = intrinsics(model, params, cam_path)
        vm = np.eye(4)
        vm[:3, :3] = qvec_to_rotmat(q)
        vm[:3, 3] = tv
        records.append(
            ViewRecord(
                name=Path(name).stem,
                image_path=str(Path(images_dir) / name),
                K=K,
                viewmat=vm,
                width=int(w),
                height=int(h),
                dist=dist,
            )
        )
    return records


def write_colmap_text(folder, records: list[ViewRecord]) -> None:
    """Write ``cameras.txt``/``images.txt`` (PINHOLE, or OPENCV when ``dist`` is set)."""
    from strandcap.core.gaussians import matrix_to_quat
    from strandcap.io.atomic import write_text_atomic

    folder = Path(folder)
    cams, imgs = ["# strandcap\n"], ["# strandcap\n"]
    for i, r in enumerate(records, 1):
        fx, fy, cx, cy = (float(x) for x in (r.K[0, 0], r.K[1, 1], r.K[0, 2], r.K[1, 2]))
        if len(r.dist):
            d = list(r.dist) + [0.0] * (4 - len(r.dist))
            cams.append(
                f"{i} OPENCV {r.width} {r.height} {fx!r} {fy!r} {cx!r} {cy!r} "
                + " ".join(repr(float(x)) for x in d[:4])
                + "\n"
            )
        else:
            cams.append(f"{i} PINHOLE {r.width} {r.height} {fx!r} {fy!r} {cx!r} {cy!r}\n")
        q = matrix_to_quat(r.viewmat[:3, :3][None])[0]
        t = r.viewmat[:3, 3]
        imgs.append(
            f"{i} " + " ".join(repr(float(x)) for x in (*q, *t)) + f" {i} {Path(r.image_path).name}\n\n"
        )
    write_text_atomic(folder / "cameras.txt", "".join(cams))
    write_text_atomic(folder / "images.txt", "".join(imgs))
