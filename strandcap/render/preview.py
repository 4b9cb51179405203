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
    point_colors: np.ndarray | None = None,
    point_layers: np.ndarray | None = None,
) -> np.ndarray:
    """Render view ``cam`` to an ``(H, W, 3)`` float32 RGB image in [0, 1].

    Args:
        face_colors: ``(F, 3)`` RGB per mesh face (default light grey).
        strand_colors: ``(S, 3)`` RGB per strand (default dark brown).
        point_colors: ``(P, 3)`` RGB per strand point instead: each segment takes its first
            point's colour (a strand coloured along its length, e.g. where SC is lost).
        point_layers: ``(P,)`` int per point with ``point_colors``: segments of higher layers
            are drawn over lower ones (default: strand order).
        query: an existing :class:`~strandcap.geometry.MeshQuery` for ``mesh`` (reused if given).
    """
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
        if point_colors is not None:
            seg_cols = np.asarray(point_colors, np.float64)[a]
            if point_layers is not None:  # lower layers first, higher ones drawn over them
                up = np.argsort(np.asarray(point_layers)[a], kind="stable")
                a, b, seg_cols, vis = a[up], b[up], seg_cols[up], vis[up]
        else:
            sid = np.repeat(np.arange(strands.n_strands), strands.counts)[a]
            if strand_colors is None:
                cols = np.tile([0.25, 0.15, 0.08], (strands.n_strands, 1))
            else:
                cols = np.asarray(strand_colors, np.float64)
            seg_cols = cols[sid]
        canvas = (img[:, :, ::-1] * 255).astype(np.uint8).copy()
        _draw_segments(canvas, uv[a[vis]], uv[b[vis]], seg_cols[vis], line_width)
        img = canvas[:, :, ::-1].astype(np.float32) / 255.0
    return img


def _draw_segments(
    canvas: np.ndarray, pa: np.ndarray, pb: np.ndarray, colors: np.ndarray, width: int
) -> None:
    """Anti-aliased lines ``pa[k] -> pb[k]`` (pixels, ``(K, 2)``) in ``colors`` (``(K, 3)`` RGB in
    [0, 1]) onto the BGR uint8 ``canvas``, in place: one OpenCV call per distinct 8-bit colour
    (every segment of that colour at once), so tens of thousands of strands draw in a blink.
    Colours are drawn in the order they first appear in ``colors``: later ones on top."""
    import cv2

    if not len(pa):
        return
    shift = 4  # sub-pixel line end points
    seg = np.round(np.stack([pa, pb], 1) * (1 << shift)).astype(np.int32)  # (K, 2, 2)
    bgr = np.clip(np.round(np.asarray(colors)[:, ::-1] * 255), 0, 255).astype(np.int64)
    key = (bgr[:, 0] << 16) | (bgr[:, 1] << 8) | bgr[:, 2]
    _, first, group = np.unique(key, return_index=True, return_inverse=True)
    rank = np.argsort(np.argsort(first))[group.ravel()]  # a colour's place by first appearance
    order = np.argsort(rank, kind="stable")
    _, start = np.unique(rank[order], return_index=True)
    for lo, hi in zip(start.tolist(), [*start[1:].tolist(), len(order)], strict=True):
        c = int(key[order[lo]])
        colour = ((c >> 16) & 255, (c >> 8) & 255, c & 255)
        cv2.polylines(canvas, seg[order[lo:hi]], False, colour, width, cv2.LINE_AA, shift)
