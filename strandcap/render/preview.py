"""Fast preview renders (ray-cast mesh + depth-tested strand lines), for pictures and reports.

Not physically based: Lambert shading under a head light, per-face colours, strands drawn as
anti-aliased lines hidden where the mesh is in front. Mitsuba (``strandcap.synth.render``) is
the physically based path.
"""

from __future__ import annotations

import numpy as np

from strandcap.core import Cameras, HeadMesh, Strands


def render_preview(
    cameras: Cameras,
    cam: int,
    mesh: HeadMesh | None = None,
    strands: Strands | None = None,
    face_colors: np.ndarray | None = None,
    strand_colors: np.ndarray | None = None,
    background=(1.0, 1.0, 1.0),
    line_width: int = 1,
    query=None,
) -> np.ndarray:
    """Render view ``cam`` to an ``(H, W, 3)`` float32 RGB image in [0, 1].

    Args:
        face_colors: ``(F, 3)`` RGB per mesh face (default light grey).
        strand_colors: ``(S, 3)`` RGB per strand (default dark brown).
        query: an existing :class:`~strandcap.geometry.MeshQuery` for ``mesh`` (reused if given).
    """
    import cv2

    from strandcap.geometry import MeshQuery

    h, w = int(cameras.heights[cam]), int(cameras.widths[cam])
    img = np.tile(np.asarray(background, np.float32), (h, w, 1))
    depth = np.full((h, w), np.inf, np.float32)
    if mesh is not None:
        q = query or MeshQuery(mesh)
        origins, dirs, zpu = cameras.rays(cam)
        t, face, bary = q.cast(origins, dirs)
        hit = face >= 0
        n = np.zeros((len(face), 3))
        n[hit] = mesh.normal_at(face[hit], bary[hit])
        shade = np.clip(-np.einsum("nd,nd->n", n, dirs), 0, 1) * 0.8 + 0.2
        col = np.full((len(face), 3), 0.82)
        if face_colors is not None:
            col[hit] = np.asarray(face_colors)[face[hit]]
        pix = (col * shade[:, None]).astype(np.float32)
        flat = img.reshape(-1, 3)
        flat[hit] = pix[hit]
        depth = (t * zpu).astype(np.float32).reshape(h, w)
    if strands is not None and strands.n_points:
        uv, z = cameras.project(strands.points, cam)
        seg = np.ones(strands.n_points, bool)
        seg[strands.offsets[1:] - 1] = False
        a = np.flatnonzero(seg)
        b = a + 1
        mid = 0.5 * (uv[a] + uv[b])
        zm = 0.5 * (z[a] + z[b])
        ok = np.isfinite(mid).all(1) & (zm > 0)
        ij = np.floor(np.nan_to_num(mid, nan=-1)).astype(np.int64)
        inside = ok & (ij[:, 0] >= 0) & (ij[:, 0] < w) & (ij[:, 1] >= 0) & (ij[:, 1] < h)
        vis = np.zeros(len(a), bool)
        vis[inside] = zm[inside] <= depth[ij[inside, 1], ij[inside, 0]] + 0.3
        sid = np.repeat(np.arange(strands.n_strands), strands.counts)[a]
        if strand_colors is None:
            cols = np.tile([0.25, 0.15, 0.08], (strands.n_strands, 1))
        else:
            cols = np.asarray(strand_colors, np.float64)
        canvas = (img[:, :, ::-1] * 255).astype(np.uint8).copy()
        shift = 4  # sub-pixel line end points
        pa = np.round(uv[a] * (1 << shift)).astype(np.int64)
        pb = np.round(uv[b] * (1 << shift)).astype(np.int64)
        for k in np.flatnonzero(vis):  # previews only: one OpenCV call per visible segment
            c = tuple(int(x) for x in (cols[sid[k], ::-1] * 255))
            cv2.line(canvas, tuple(pa[k]), tuple(pb[k]), c, line_width, cv2.LINE_AA, shift)
        img = canvas[:, :, ::-1].astype(np.float32) / 255.0
    return img
