"""Synthetic captures: a camera rig around a hair region, Mitsuba photographs, exact mattes,
orientation and depth maps, and the ground-truth strands (issue 3)."""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from strandcap.core import Cameras, Capture, Strands, View
from strandcap.core.cameras import look_at
from strandcap.geometry import MeshQuery
from strandcap.render.segments import rasterize_strands
from strandcap.synth.grooms import STYLES, make_groom
from strandcap.synth.head import NON_SKIN, load_head, submesh
from strandcap.synth.render import RenderConfig, render_photographs

log = logging.getLogger(__name__)

#: Where each groom's cameras look (mm, head coordinates) and how wide the region is.
REGION_FRAMING = {
    "eyebrow": ((0.0, 14.0, 25.0), 120.0),
    "eyelash": ((0.0, 0.0, 25.0), 100.0),
    "mustache": ((0.0, -52.0, 45.0), 70.0),
    "stubble": ((0.0, -70.0, 20.0), 160.0),
    "beard": ((0.0, -75.0, 20.0), 170.0),
    "long_beard": ((0.0, -90.0, 20.0), 200.0),
}

#: A small patch of the full-density beard: the strands rooted within 15 mm of the chin's front
#: (about 600), for ``SynthConfig.patch``; the beard demo and ``bench_stage1.py beard_patch``.
CHIN_PATCH = (0.0, -95.0, 28.0, 15.0)

#: The middle of the left eyebrow: the ~520 strands rooted within 15 mm of it, for the
#: eyebrow demo. At 512 px a pixel covers 0.11 mm at the hair, where single brow hairs resolve
#: (the paper's photographs: about 0.06 mm); both brows at 512 px give 0.30 mm, where seven
#: other hairs lie within 0.5 mm of each one (benchmarks/HISTORY.md, "demo footprint").
BROW_PATCH = (31.0, 14.0, 12.0, 15.0)

#: The inner end of the left eyebrow, by the glabella: the ~270 strands rooted within 10 mm of
#: it (x 0-20 mm, the brow's innermost third). Hairs there grow upward and lie close to the
#: skin along their whole length, so the end nearer the skin is not always the root; the
#: paper's projection grounding is for them (its section 3.3, Fig. ablation).
GLABELLA_PATCH = (10.0, 12.0, 25.0, 10.0)

#: The left upper lid: its ~150 lashes (the lashes rooted within 9 mm of that point; the lower
#: lid's lie farther), for the eyelash demo. At 512 px a pixel covers 0.065 mm at the lashes,
#: about the paper's pixel size; a lash is 0.1 mm wide at its root and 0.03 mm at its tip.
LID_PATCH = (31.0, 5.0, 14.0, 9.0)

#: Patches by name, for ``--patch`` on the command line.
NAMED_PATCHES = {"brow": BROW_PATCH, "glabella": GLABELLA_PATCH, "chin": CHIN_PATCH, "lid": LID_PATCH}


@dataclass
class SynthConfig:
    """A synthetic capture.

    Attributes:
        groom: eyebrow, eyelash, mustache, stubble, beard or long_beard.
        views: number of cameras (the paper uses 20).
        resolution: image width = height, pixels.
        seed: groom and rig randomness.
        count: strand count override (default: the style's).
        distance_mm: camera distance from the region centre.
        azimuth_deg, elevation_deg: the spherical cap the cameras spread over.
        render: Mitsuba settings.
        overrides: extra GroomStyle field overrides.
        only_views: render just these views of the rig (previews); default all.
        patch: ``(x, y, z, radius)`` mm: keep only the strands rooted within ``radius`` of
            that point of the head, and frame the cameras on it (a field of view of 3 x
            radius) instead of the whole region: a small patch of the groom at its full
            density, seen closely. None (default): the whole region.
    """

    groom: str = "eyebrow"
    views: int = 20
    resolution: int = 512
    seed: int = 0
    count: int | None = None
    distance_mm: float = 450.0
    azimuth_deg: tuple[float, float] = (-70.0, 70.0)
    elevation_deg: tuple[float, float] = (-25.0, 35.0)
    render: RenderConfig = field(default_factory=RenderConfig)
    overrides: dict = field(default_factory=dict)
    only_views: tuple[int, ...] | None = None
    patch: tuple[float, float, float, float] | None = None


def camera_rig(target, width_mm: float, cfg: SynthConfig) -> Cameras:
    """``cfg.views`` cameras on a spherical cap in front of ``target``, framing ``width_mm``."""
    n = cfg.views
    rng = np.random.default_rng(cfg.seed + 1000)
    # stratified golden-angle spread over the cap, jittered
    k = np.arange(n) + 0.5
    az = np.radians(cfg.azimuth_deg[0] + (cfg.azimuth_deg[1] - cfg.azimuth_deg[0]) * ((k * 0.618034) % 1.0))
    el = np.radians(cfg.elevation_deg[0] + (cfg.elevation_deg[1] - cfg.elevation_deg[0]) * k / n)
    az += rng.normal(0, np.radians(2), n)
    target = np.asarray(target, np.float64)
    eyes = target + cfg.distance_mm * np.stack(
        [np.sin(az) * np.cos(el), np.sin(el), np.cos(az) * np.cos(el)], 1
    )
    res = cfg.resolution
    f = 0.8 * res * cfg.distance_mm / width_mm
    vms = np.stack([look_at(e, target) for e in eyes])
    Ks = np.tile([[f, 0, res / 2], [0, f, res / 2], [0, 0, 1.0]], (n, 1, 1))
    return Cameras(vms, Ks, [res] * n, [res] * n, [f"cam{i:02d}" for i in range(n)])


@dataclass
class SynthCapture:
    """A rendered synthetic capture with its ground truth."""

    capture: Capture
    strands: Strands
    orientation: list[np.ndarray]  # per view (H, W) angle in [0, pi), NaN without hair
    hair_depth: list[np.ndarray]  # per view (H, W) mm, inf without hair
    mesh_depth: list[np.ndarray]  # per view (H, W) mm, inf without mesh
    timings: dict


def synthesize(cfg: SynthConfig, progress=None) -> SynthCapture:
    """Grow the groom, place the cameras, render photographs and ground-truth maps."""
    t0 = time.perf_counter()
    if cfg.groom not in STYLES:
        raise ValueError(f"unknown groom {cfg.groom!r}; expected one of {', '.join(STYLES)}")
    full = load_head(skin_only=False)
    skin = load_head(skin_only=True)
    names = list(full.region_names)
    eyes = submesh(full, np.isin(full.face_regions, [names.index("eye_l"), names.index("eye_r")]))
    strands = make_groom(cfg.groom, skin, seed=cfg.seed, count=cfg.count, **cfg.overrides)
    target, width = REGION_FRAMING[cfg.groom]
    if cfg.patch is not None:
        centre, radius = np.asarray(cfg.patch[:3], np.float64), float(cfg.patch[3])
        keep = np.linalg.norm(strands.roots - centre, axis=1) <= radius
        if not keep.any():
            raise ValueError(f"no {cfg.groom} strand is rooted within {radius} mm of {tuple(centre)}")
        strands = strands[keep]
        target, width = centre, 3.0 * radius
    t_groom = time.perf_counter() - t0
    cams = camera_rig(target, width, cfg)
    if cfg.only_views is not None:
        cams = cams.subset(list(cfg.only_views))
    t1 = time.perf_counter()
    images = render_photographs(cams, skin, strands, eyes, cfg.render, progress)
    t_render = time.perf_counter() - t1
    t2 = time.perf_counter()
    occluders = submesh(full, ~np.isin(full.face_regions, [names.index(p) for p in NON_SKIN[2:]]))
    q = MeshQuery(occluders)
    hair_type = STYLES[cfg.groom].hair_type
    views, orient, hdepth, mdepth = [], [], [], []
    for i in range(len(cams)):
        md = q.depth_map(cams, i)
        alpha, angle, depth = rasterize_strands(cams, i, strands, md)
        views.append(View(cams.names[i], images[i], {hair_type: alpha}))
        orient.append(angle)
        hdepth.append(depth)
        mdepth.append(md)
    t_maps = time.perf_counter() - t2
    capture = Capture(
        views, cams, skin, gravity=np.array([0.0, -1.0, 0.0]), regions=(hair_type,), unit_mm=1.0
    )
    timings = {
        "groom_s": t_groom,
        "render_s": t_render,
        "maps_s": t_maps,
        "total_s": time.perf_counter() - t0,
    }
    return SynthCapture(capture, strands, orient, hdepth, mdepth, timings)


def write_synth_capture(sc: SynthCapture, out: str | Path, overwrite: bool = False) -> Path:
    """Write the capture folder plus ``gt_strands.usdc/.npz`` and ``gt/<view>.npz`` maps."""
    from strandcap.io import write_image, write_strands
    from strandcap.io.capture import write_capture

    def extra(tmp: Path) -> None:
        write_strands(sc.strands, tmp / "gt_strands.npz")
        write_strands(sc.strands, tmp / "gt_strands.usdc", mesh=sc.capture.mesh)
        (tmp / "gt").mkdir()
        for v, a, hd, md in zip(sc.capture.views, sc.orientation, sc.hair_depth, sc.mesh_depth, strict=True):
            np.savez_compressed(tmp / "gt" / f"{v.name}.npz", orientation=a, hair_depth=hd, mesh_depth=md)
        (tmp / "gt" / "preview").mkdir()
        for v, a in zip(sc.capture.views[:4], sc.orientation[:4], strict=False):
            write_image(tmp / "gt" / "preview" / f"{v.name}_orientation.png", orientation_to_rgb(a))

    return write_capture(sc.capture, out, overwrite=overwrite, extra=extra)


def orientation_to_rgb(angle: np.ndarray) -> np.ndarray:
    """Colour-code undirected angles (hue = 2 * angle), black where NaN: ``(H, W, 3)``."""
    import cv2

    valid = np.isfinite(angle)
    hue = np.where(valid, np.degrees(np.nan_to_num(angle)) % 180.0, 0).astype(np.float32)
    hsv = np.stack([hue * 2, np.ones_like(hue), valid.astype(np.float32)], -1)
    return cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)
