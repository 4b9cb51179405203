"""Pictures for the docs: the head's facial-hair regions, and per groom one rendered view of a
synthetic capture next to its matte and ground-truth orientation map.

    .venv/bin/python scripts/make_docs_pictures.py [--res 512] [--spp 16]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from strandcap.core import Cameras
from strandcap.core.cameras import look_at
from strandcap.io import write_image
from strandcap.render import render_preview
from strandcap.synth.capture import SynthConfig, orientation_to_rgb, synthesize
from strandcap.synth.head import PARTS, load_head
from strandcap.synth.render import RenderConfig

DOCS = Path(__file__).resolve().parents[1] / "docs"

#: which view of the rig to show per groom (a three-quarter view shows depth best)
SHOW = {"eyebrow": 7, "eyelash": 7, "mustache": 7, "stubble": 7, "beard": 7, "long_beard": 7}


def regions_picture(path: Path) -> None:
    m = load_head(skin_only=False)
    pal = np.random.default_rng(3).uniform(0.2, 1.0, (len(PARTS), 3))
    pal[0] = 0.85  # plain skin
    imgs = []
    for eye in ([0, -20, 450], [300, -20, 330], [0, -250, 300]):
        cams = Cameras(
            look_at(eye, [0, -35, 20])[None],
            np.array([[[1100.0, 0, 200], [0, 1100.0, 200], [0, 0, 1]]]),
            [400],
            [400],
        )
        imgs.append(render_preview(cams, 0, m, face_colors=pal[m.face_regions]))
    # legend swatches
    import cv2

    legend = np.full((400, 220, 3), 255, np.uint8)
    for i, name in enumerate(PARTS[:12]):
        y = 20 + i * 30
        legend[y : y + 20, 10:40] = (pal[i] * 255).astype(np.uint8)
        cv2.putText(legend, name, (50, y + 16), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
    write_image(path, np.concatenate(imgs + [legend.astype(np.float32) / 255], 1))


def groom_picture(groom: str, res: int, spp: int, path: Path) -> dict:
    cfg = SynthConfig(
        groom=groom, views=20, resolution=res, render=RenderConfig(spp=spp), only_views=(SHOW[groom],)
    )
    sc = synthesize(cfg)
    v = sc.capture.views[0]
    matte = next(iter(v.mattes.values()))
    orient = orientation_to_rgb(sc.orientation[0])
    row = np.concatenate([v.image, np.repeat(matte[..., None], 3, 2), orient], 1)
    write_image(path, row)
    return {"groom": groom, "strands": sc.strands.n_strands, **sc.timings}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--res", type=int, default=512)
    ap.add_argument("--spp", type=int, default=16)
    ap.add_argument("--only", nargs="*", default=None)
    args = ap.parse_args()
    (DOCS / "synthetic").mkdir(parents=True, exist_ok=True)
    if not args.only:
        regions_picture(DOCS / "synthetic" / "regions.png")
    for groom in args.only or ["eyebrow", "eyelash", "mustache", "stubble", "beard", "long_beard"]:
        info = groom_picture(groom, args.res, args.spp, DOCS / "synthetic" / f"{groom}.png")
        print(info)


if __name__ == "__main__":
    main()
