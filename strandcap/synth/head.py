"""The synthetic head: MakeHuman/MPFB2 base mesh (CC0), cropped to head and neck, in mm.

Coordinates: origin midway between the eyes, +X toward the subject's left, +Y up, +Z out of
the face; gravity is -Y. The OBJ groups label every face: facial-hair regions on the skin
(``eyebrow_l`` ... ``neck``), plain ``skin``, the eyeballs and the eyelash helper strips that mark
the lid margins (see docs/synthetic-head.md).
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import numpy as np

from strandcap.core import HeadMesh

ASSET = Path(__file__).parent / "assets" / "head_mpfb2.obj"

#: Facial-hair regions on the skin, in label order after "skin".
HAIR_AREAS = (
    "eyebrow_l",
    "eyebrow_r",
    "upper_lid_l",
    "upper_lid_r",
    "lower_lid_l",
    "lower_lid_r",
    "mustache",
    "chin",
    "jaw",
    "cheeks",
    "neck",
)
#: Which hair type grows on each area.
AREA_HAIR_TYPE = {
    "eyebrow_l": "eyebrow",
    "eyebrow_r": "eyebrow",
    "upper_lid_l": "eyelash",
    "upper_lid_r": "eyelash",
    "lower_lid_l": "eyelash",
    "lower_lid_r": "eyelash",
    "mustache": "mustache",
    "chin": "beard",
    "jaw": "beard",
    "cheeks": "beard",
    "neck": "beard",
}
PARTS = (
    "skin",
    *HAIR_AREAS,
    "eye_l",
    "eye_r",
    "lashstrip_lower_l",
    "lashstrip_upper_l",
    "lashstrip_lower_r",
    "lashstrip_upper_r",
)
NON_SKIN = (
    "eye_l",
    "eye_r",
    "lashstrip_lower_l",
    "lashstrip_upper_l",
    "lashstrip_lower_r",
    "lashstrip_upper_r",
)


def label_regions(head: HeadMesh, part: np.ndarray) -> tuple[np.ndarray, tuple[str, ...]]:
    """Per-face labels (index into PARTS) from geometric rules on the recentred head (mm)."""
    c = head.triangles().mean(1)
    n = head.face_normals()
    x, y, z = c[:, 0], c[:, 1], c[:, 2]
    ax = np.abs(x)
    skin = part == "skin"
    lab = np.array([PARTS.index(p) if p in PARTS else 0 for p in part], np.int16)

    def strip_points(name):
        return head.vertices[np.unique(head.faces[part == name])]

    front = n[:, 2] > 0.2
    # eyelids: skin within 3.5 mm of the lash strips, above/below the strip
    from scipy.spatial import cKDTree

    for side in ("l", "r"):
        for lid in ("upper", "lower"):
            pts = strip_points(f"lashstrip_{lid}_{side}")
            d, _ = cKDTree(pts).query(c)
            sel = skin & (d < 3.5) & (np.sign(x) == (1 if side == "l" else -1))
            lab[sel] = PARTS.index(f"{lid}_lid_{side}")
    # mouth and chin landmarks from the face's profile
    mouth_y = -64.0  # the lip line (teeth helper centroid sits ~10 mm higher)
    chin_y = float(y[skin & (ax < 8) & (z > 0)].min()) if np.any(skin & (ax < 8)) else -95.0
    unl = skin & (lab == PARTS.index("skin"))
    # eyebrows: an arc over each eye
    for side, sgn in (("l", 1), ("r", -1)):
        xe = sgn * x  # distance toward this side
        arc_y = 12.0 + 6.0 * np.exp(-(((xe - 28.0) / 18.0) ** 2)) - 0.004 * (xe - 30) ** 2
        sel = unl & front & (xe > 6) & (xe < 56) & (np.abs(y - arc_y) < 5.5) & (z > -25)
        lab[sel] = PARTS.index(f"eyebrow_{side}")
    unl = skin & (lab == PARTS.index("skin"))
    # mustache: between the nose base and the upper lip
    lab[
        unl & front & (ax < 27 - 0.4 * (y - mouth_y)) & (y > mouth_y + 6.5) & (y < mouth_y + 19) & (z > 20)
    ] = PARTS.index("mustache")
    unl = skin & (lab == PARTS.index("skin"))
    # chin: below the lower lip, front
    lab[unl & (ax < 24) & (y < mouth_y - 10) & (y > chin_y - 2) & (n[:, 2] > 0.35)] = PARTS.index("chin")
    unl = skin & (lab == PARTS.index("skin"))
    # jaw: lower face sides down to the jaw line, in front of the ears
    lab[unl & (ax >= 22) & (y < mouth_y + 10) & (y > chin_y - 6) & (z > -25) & (n[:, 1] > -0.6)] = (
        PARTS.index("jaw")
    )
    unl = skin & (lab == PARTS.index("skin"))
    # cheeks: from the jaw up to below the cheekbone
    lab[
        unl
        & (ax > 30)
        & (y >= mouth_y + 10)
        & (y < -30 - 0.25 * (ax - 30))
        & (z > -30 + 0.0 * ax)
        & (n[:, 2] > -0.2)
    ] = PARTS.index("cheeks")
    unl = skin & (lab == PARTS.index("skin"))
    # under the chin and front of the neck
    lab[unl & (y < chin_y + 25) & (y > chin_y - 40) & (z > -45) & (ax < 50) & (n[:, 1] < -0.25)] = (
        PARTS.index("neck")
    )
    return lab, PARTS


@lru_cache(maxsize=2)
def _load_full() -> HeadMesh:
    from strandcap.io import read_mesh

    return unlabel_hidden_brows(read_mesh(ASSET))


def unlabel_hidden_brows(m: HeadMesh, tolerance_mm: float = 3.0) -> HeadMesh:
    """``m`` with eyebrow faces that lie behind the face seen from the front (more than
    ``tolerance_mm`` behind the first surface a ray from +Z meets) relabelled plain skin.

    The asset's eyebrow groups reach into the orbit: 50 faces on the roof of the eye socket,
    15-27 mm behind the brow, that no camera sees. Brow hair grown there was ground truth no
    capture could recover (16% of the synthetic eyebrow's strands).
    """
    from strandcap.geometry import MeshQuery

    names = list(m.region_names)
    ids = [names.index(p) for p in ("eyebrow_l", "eyebrow_r") if p in names]
    brow = np.flatnonzero(np.isin(m.face_regions, ids)) if ids else np.zeros(0, np.int64)
    if not brow.size:
        return m
    c = m.triangles()[brow].mean(1).astype(np.float64)
    top = float(m.vertices[:, 2].max()) + 100.0
    origins = np.concatenate([c[:, :2], np.full((len(c), 1), top)], 1)
    t, _, _ = MeshQuery(m).cast(origins, np.tile([0.0, 0.0, -1.0], (len(c), 1)))
    behind = (top - t) - c[:, 2]  # how far the face lies behind the first surface in front
    hidden = brow[np.isfinite(t) & (behind > tolerance_mm)]
    if not hidden.size:
        return m
    regions = m.face_regions.copy()
    regions[hidden] = names.index("skin")
    return HeadMesh(
        m.vertices,
        m.faces,
        m.uvs,
        m.face_uvs,
        normals=m._normals,  # the asset's own normals, if it has them
        face_regions=regions,
        region_names=m.region_names,
    )


def load_head(skin_only: bool = True) -> HeadMesh:
    """The synthetic head (mm). ``skin_only`` drops eyeballs and lash strips: that is the
    tracked mesh a capture ships; the full asset is what the renderer shows."""
    m = _load_full()
    if not skin_only:
        return m
    names = list(m.region_names)
    non_skin = [names.index(p) for p in NON_SKIN if p in names]
    keep = ~np.isin(m.face_regions, non_skin)
    return submesh(m, keep)


def submesh(m: HeadMesh, keep: np.ndarray) -> HeadMesh:
    """The faces ``keep (F,)`` of ``m`` with unused vertices and UVs dropped."""
    faces, fuv = m.faces[keep], m.face_uvs[keep] if m.has_uvs else None
    used, inv = np.unique(faces, return_inverse=True)
    uvs = None
    if fuv is not None:
        used_t, inv_t = np.unique(fuv, return_inverse=True)
        uvs, fuv = m.uvs[used_t], inv_t.reshape(-1, 3)
    regions = m.face_regions[keep] if m.face_regions is not None else None
    return HeadMesh(
        m.vertices[used], inv.reshape(-1, 3), uvs, fuv, face_regions=regions, region_names=m.region_names
    )


def area_faces(m: HeadMesh, areas) -> np.ndarray:
    """Indices of faces labelled with any of ``areas`` (names from HAIR_AREAS)."""
    names = list(m.region_names)
    ids = [names.index(a) for a in areas if a in names]
    return np.flatnonzero(np.isin(m.face_regions, ids))
