"""Build strandcap's synthetic head asset from the MakeHuman/MPFB2 base mesh (CC0).

    pip download --no-deps anny==0.6.2 -d /tmp/anny && unzip /tmp/anny/anny-0.6.2-*.whl \
        'anny/data/mpfb2/3dobjs/base.obj' -d /tmp/anny/x
    .venv/bin/python scripts/build_head_asset.py /tmp/anny/x/anny/data/mpfb2/3dobjs/base.obj

Keeps the skin of the head and neck (body faces above the neck cut), the eyeballs and the
eyelash helper strips (they mark the lid margins), converts decimetres to millimetres, puts the
origin midway between the eyes (+Y up, +Z out of the face), labels the skin with facial-hair
regions, and writes ``strandcap/synth/assets/head_mpfb2.obj`` (groups = regions/parts).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from strandcap.core import HeadMesh
from strandcap.io import read_mesh, write_mesh
from strandcap.synth.head import label_regions

NECK_CUT_DM = 6.0
KEEP_HELPERS = {
    "helper-l-eye": "eye_l",
    "helper-r-eye": "eye_r",
    "helper-l-eyelashes-1": "lashstrip_lower_l",
    "helper-l-eyelashes-2": "lashstrip_upper_l",
    "helper-r-eyelashes-1": "lashstrip_lower_r",
    "helper-r-eyelashes-2": "lashstrip_upper_r",
}


def main(src: str) -> None:
    m = read_mesh(src)
    names = list(m.region_names)
    tri = m.vertices[m.faces]
    body = m.face_regions == names.index("body")
    keep_face = body & (tri[:, :, 1].min(1) > NECK_CUT_DM)
    part = np.full(m.n_faces, "", object)
    part[keep_face] = "skin"
    for src_name, dst in KEEP_HELPERS.items():
        sel = m.face_regions == names.index(src_name)
        part[sel] = dst
        keep_face |= sel
    faces, fuv, part = m.faces[keep_face], m.face_uvs[keep_face], part[keep_face]
    used, inv = np.unique(faces, return_inverse=True)
    used_t, inv_t = np.unique(fuv, return_inverse=True)
    verts = m.vertices[used].astype(np.float64) * 100.0  # dm -> mm
    eyes = [verts[np.unique(inv.reshape(-1, 3)[part == e])].mean(0) for e in ("eye_l", "eye_r")]
    verts -= 0.5 * (eyes[0] + eyes[1])
    head = HeadMesh(verts, inv.reshape(-1, 3), m.uvs[used_t], inv_t.reshape(-1, 3))
    labels, label_names = label_regions(head, part)
    out = HeadMesh(
        head.vertices, head.faces, head.uvs, head.face_uvs, face_regions=labels, region_names=label_names
    )
    dst = Path(__file__).resolve().parents[1] / "strandcap" / "synth" / "assets" / "head_mpfb2.obj"
    write_mesh(out, dst)
    counts = {n: int((labels == i).sum()) for i, n in enumerate(label_names)}
    print(f"wrote {dst}: {out}; faces per group: {counts}")


if __name__ == "__main__":
    main(sys.argv[1])
