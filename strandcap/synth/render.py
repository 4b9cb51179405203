"""Physically based photographs of the synthetic head with hair (Mitsuba 3, CPU), plus exact
mattes, orientation and depth maps from the ground-truth strands.

Mitsuba renders the skin (principled BSDF), eyeballs and the strands as linear curves with its
``hair`` BSDF (Chiang et al. 2016, melanin-parameterised) under uniform light, as the paper's
captures are lit. Images are stored sRGB. OpenCV cameras map to Mitsuba's (x left, y up,
z forward) by ``c2w @ diag(-1, -1, 1, 1)``.
"""

from __future__ import annotations

import logging
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from strandcap.core import Cameras, HeadMesh, Strands

log = logging.getLogger(__name__)

CV_TO_MITSUBA = np.diag([-1.0, -1.0, 1.0, 1.0])


@dataclass
class RenderConfig:
    """Mitsuba settings.

    Attributes:
        spp: samples per pixel (16 for captures, 2-4 for tests).
        max_depth: path length; hair needs several bounces to look like hair.
        skin_color: linear RGB base colour of the skin.
        eumelanin, pheomelanin: hair pigment (Mitsuba ``hair`` BSDF); 3 / 0.3 is dark brown.
        light: radiance of the uniform environment light.
        variant: Mitsuba variant; ``scalar_rgb`` runs everywhere on the CPU.
    """

    spp: int = 16
    max_depth: int = 8
    skin_color: tuple[float, float, float] = (0.62, 0.42, 0.33)
    eumelanin: float = 3.0
    pheomelanin: float = 0.3
    light: float = 1.0
    variant: str = "scalar_rgb"


def _mitsuba(variant: str):
    try:
        import mitsuba as mi
    except ImportError as exc:
        raise ImportError(f"synthetic captures need Mitsuba 3 (pip install mitsuba): {exc}") from None
    mi.set_variant(variant)
    return mi


def _write_ply(path: Path, mesh: HeadMesh) -> None:
    import trimesh

    tm = trimesh.Trimesh(mesh.vertices, mesh.faces, vertex_normals=mesh.vertex_normals, process=False)
    tm.export(str(path))


def _write_curves(path: Path, strands: Strands, default_width: float = 0.07) -> None:
    widths = strands.widths if strands.widths is not None else np.full(strands.n_points, default_width)
    data = np.c_[strands.points.astype(np.float64), 0.5 * widths.astype(np.float64)]
    lines = np.char.mod("%.5f", data)
    rows = np.array([" ".join(r) for r in lines], dtype=object)
    # a blank line ends each curve
    out = []
    for a, b in zip(strands.offsets[:-1].tolist(), strands.offsets[1:].tolist(), strict=True):
        out.append("\n".join(rows[a:b]))
    path.write_text("\n\n".join(out) + "\n")


def _ply_shape(path: Path, color, roughness: float, specular: float) -> dict:
    """A PLY mesh with a principled BSDF (smooth vertex normals)."""
    return {
        "type": "ply",
        "filename": str(path),
        "face_normals": False,
        "bsdf": {
            "type": "principled",
            "base_color": {"type": "rgb", "value": list(color)},
            "roughness": roughness,
            "specular": specular,
        },
    }


def mitsuba_sensor(cameras: Cameras, cam: int, spp: int) -> dict:
    w, h = int(cameras.widths[cam]), int(cameras.heights[cam])
    K = cameras.Ks[cam]
    fov = np.degrees(2 * np.arctan(w / (2 * K[0, 0])))
    to_world = cameras.c2w[cam] @ CV_TO_MITSUBA
    import mitsuba as mi

    return {
        "type": "perspective",
        "fov": float(fov),
        "fov_axis": "x",
        # Mitsuba's offsets are fractions of the image size, x to the left and y up
        "principal_point_offset_x": float(-(K[0, 2] - w / 2) / w),
        "principal_point_offset_y": float(-(K[1, 2] - h / 2) / h),
        "to_world": mi.ScalarTransform4f(to_world.tolist()),
        "film": {
            "type": "hdrfilm",
            "width": w,
            "height": h,
            "pixel_format": "rgb",
            "rfilter": {"type": "gaussian"},
        },
        "sampler": {"type": "independent", "sample_count": spp},
    }


def linear_to_srgb(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)


def render_photographs(
    cameras: Cameras,
    skin: HeadMesh,
    strands: Strands | None,
    eyes: HeadMesh | None = None,
    config: RenderConfig | None = None,
    progress=None,
) -> list[np.ndarray]:
    """sRGB photographs ``(H, W, 3)`` float32 of every view."""
    cfg = config or RenderConfig()
    mi = _mitsuba(cfg.variant)
    with tempfile.TemporaryDirectory(prefix="strandcap-mi-") as tmp:
        tmp = Path(tmp)
        _write_ply(tmp / "skin.ply", skin)
        scene = {
            "type": "scene",
            "integrator": {"type": "path", "max_depth": cfg.max_depth},
            "light": {"type": "constant", "radiance": {"type": "rgb", "value": cfg.light}},
            "skin": _ply_shape(tmp / "skin.ply", cfg.skin_color, roughness=0.55, specular=0.35),
        }
        if eyes is not None and eyes.n_faces:
            _write_ply(tmp / "eyes.ply", eyes)
            scene["eyes"] = _ply_shape(tmp / "eyes.ply", (0.75, 0.72, 0.7), roughness=0.1, specular=0.6)
        if strands is not None and strands.n_strands:
            _write_curves(tmp / "hair.txt", strands)
            scene["hair"] = {
                "type": "linearcurve",
                "filename": str(tmp / "hair.txt"),
                "bsdf": {"type": "hair", "eumelanin": cfg.eumelanin, "pheomelanin": cfg.pheomelanin},
            }
        images = []
        for i in range(len(cameras)):
            scene["sensor"] = mitsuba_sensor(cameras, i, cfg.spp)
            img = np.asarray(mi.render(mi.load_dict(scene), seed=i), dtype=np.float32)[..., :3]
            images.append(linear_to_srgb(img).astype(np.float32))
            if progress is not None:
                progress(i + 1)
    return images
