"""Small scenes with closed-form answers, shared by the tests."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from strandcap.core import Cameras, Strands
from strandcap.core.cameras import look_at
from strandcap.geometry.primitives import uv_sphere  # noqa: F401 - re-exported for tests
from strandcap.io import write_image, write_mesh


def random_strands(n: int = 20, seed: int = 0, attributes: bool = True) -> Strands:
    """Strands of 2-12 points with every attribute set."""
    rng = np.random.default_rng(seed)
    counts = rng.integers(2, 13, n)
    polys = [np.cumsum(rng.normal(0, 0.3, (c, 3)), 0) + rng.normal(0, 20, 3) for c in counts]
    if not attributes:
        return Strands.from_list(polys)
    p = int(counts.sum())
    return Strands.from_list(
        polys,
        root_uv=rng.random((n, 2)),
        root_face=rng.integers(0, 1000, n),
        root_bary=rng.dirichlet([1, 1, 1], n),
        region=rng.integers(0, 6, n),
        grounded=rng.random(n) > 0.5,
        widths=rng.uniform(0.02, 0.1, p),
        colors=rng.random((p, 3)),
    )


def ring_cameras(
    n: int = 4, distance: float = 400.0, size=(64, 48), f: float = 80.0, target=(0, 0, 0)
) -> Cameras:
    w, h = size
    vms, Ks = [], []
    for k in range(n):
        a = 2 * np.pi * k / n
        eye = [distance * np.sin(a), 20.0 + target[1] * 1.6, distance * np.cos(a)]
        vms.append(look_at(eye, list(target)))
        Ks.append([[f, 0, w / 2], [0, f, h / 2], [0, 0, 1]])
    return Cameras(np.array(vms), np.array(Ks), [w] * n, [h] * n)


def hair_cap_strands(n: int = 300, seed: int = 0) -> Strands:
    """Short strands (6 mm, 0.3 mm wide) lying on the top cap of the 100 mm test sphere."""
    rng = np.random.default_rng(seed)
    polys = []
    for _ in range(n):
        d = rng.normal(size=3)
        d[1] = abs(d[1]) + 6.0  # near the pole: y > ~85 mm
        root = 100.0 * d / np.linalg.norm(d)
        nrm = root / 100.0
        t = np.cross(nrm, rng.normal(size=3))
        t /= np.linalg.norm(t)
        tip_dir = t + 0.3 * nrm
        polys.append(root + 0.3 * nrm + np.linspace(0, 6.0, 13)[:, None] * tip_dir / np.linalg.norm(tip_dir))
    pts = np.concatenate(polys)
    return Strands.from_list(polys, widths=np.full(len(pts), 0.3, np.float32))


def write_native_capture(
    folder: Path,
    n_views: int = 4,
    size=(64, 48),
    region: str = "eyebrow",
    unit_mm: float = 1.0,
    hair: bool = False,
) -> Cameras:
    """A small valid native capture folder: sphere head, ring cameras, disc mattes; or, with
    ``hair``, photographs and mattes of a patch of strands on the sphere's top cap (mattes then
    agree between views, so stage I can fit them)."""
    folder.mkdir(parents=True, exist_ok=True)
    cams = (
        ring_cameras(n_views, size=size, f=500.0, target=(0, 85, 0))
        if hair
        else ring_cameras(n_views, size=size)
    )
    mesh = uv_sphere()
    write_mesh(mesh.scaled(1.0 / unit_mm), folder / "head.obj")
    (folder / "images").mkdir(exist_ok=True)
    (folder / "mattes" / region).mkdir(parents=True, exist_ok=True)
    views = []
    rng = np.random.default_rng(0)
    w, h = size
    yy, xx = np.mgrid[0:h, 0:w]
    if hair:
        from strandcap.geometry import MeshQuery
        from strandcap.render.segments import rasterize_strands

        q = MeshQuery(mesh)
        strands = hair_cap_strands()
    for i in range(n_views):
        img = rng.random((h, w, 3))
        matte = (((xx - w / 2) ** 2 + (yy - h / 2) ** 2) < (h / 4) ** 2).astype(float)
        if hair:
            alpha, _, _ = rasterize_strands(cams, i, strands, q.depth_map(cams, i))
            matte = alpha
            skin = np.where(np.isfinite(q.depth_map(cams, i)), 0.75, 1.0)[..., None] * np.array(
                [1.0, 0.8, 0.7]
            )
            img = (1 - alpha[..., None]) * skin + alpha[..., None] * np.array([0.1, 0.06, 0.04])
            img = np.clip(img + 0.02 * rng.normal(size=img.shape), 0, 1)
        write_image(folder / "images" / f"cam{i:02d}.png", img)
        write_image(folder / "mattes" / region / f"cam{i:02d}.png", matte)
        vm = cams.viewmats[i].copy()
        vm[:3, 3] /= unit_mm
        views.append(
            {
                "name": f"cam{i:02d}",
                "image": f"images/cam{i:02d}.png",
                "K": cams.Ks[i].tolist(),
                "viewmat": vm.tolist(),
                "width": w,
                "height": h,
            }
        )
    meta = {
        "format": "strandcap-capture",
        "version": 1,
        "unit_mm": unit_mm,
        "gravity": [0, -1, 0],
        "regions": [region],
        "mesh": "head.obj",
        "views": views,
    }
    (folder / "capture.json").write_text(json.dumps(meta, indent=1))
    return cams
