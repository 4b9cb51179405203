"""The run report: one self-contained ``RUN/report.html`` (every picture inlined as a PNG data
URI, no scripts, no network) that shows what each stage produced.

Sections: summary; metrics against the ground truth (when the capture has ``gt_strands.npz``);
photographs next to renders of the reconstructed strands from the same cameras (and of the
ground truth, coloured by where SC is lost, when it is known); stage 0
orientation maps; stage I Gaussians before and after the stage II filter; strands coloured by
direction and by root status; the UV root-density map; stage timings and peak memory; the
resolved configuration.

Pictures come from :func:`strandcap.render.preview.render_preview` (strands over the shaded
mesh, depth tested) and :func:`strandcap.render.rasterize.rasterize` (the Gaussians, gated by
the mesh depth as in stage I).
"""

from __future__ import annotations

import base64
import html
import json
import logging
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from strandcap.core import Cameras, GaussianSet, HeadMesh, Strands
from strandcap.core.conventions import region_code
from strandcap.core.errors import StrandcapError
from strandcap.io.json_records import read_json_object

log = logging.getLogger(__name__)


@dataclass
class ReportConfig:
    """What the report shows.

    Attributes:
        views: how many camera views get a row of pictures (held-out views first).
        scale: render size relative to the capture images (previews of small captures are
            rendered larger so single hairs stay visible), capped by ``max_side``.
        max_side: longest side of a rendered picture, pixels.
        uv_size: side of the UV root-density map, pixels.
        uv_blur_px: Gaussian blur of the root histogram (standard deviation, UV-map pixels).
    """

    views: int = 4
    scale: float = 2.0
    max_side: int = 512
    uv_size: int = 512
    uv_blur_px: float = 2.0


# --------------------------------------------------------------------------------------------
# pictures


def _png_uri(img: np.ndarray) -> str:
    """``(H, W, 3)`` float RGB in [0, 1] (or uint8) -> ``data:image/png;base64,...``."""
    import cv2

    a = img if img.dtype == np.uint8 else (np.clip(img, 0, 1) * 255 + 0.5).astype(np.uint8)
    if a.ndim == 2:
        a = np.repeat(a[..., None], 3, -1)
    ok, buf = cv2.imencode(".png", np.ascontiguousarray(a[..., ::-1]))
    if not ok:  # pragma: no cover - OpenCV always encodes uint8 RGB
        raise RuntimeError("PNG encoding failed")
    return "data:image/png;base64," + base64.b64encode(buf.tobytes()).decode("ascii")


def scaled_cameras(cameras: Cameras, index: int, factor: float) -> Cameras:
    """Camera ``index`` alone, with its image ``factor`` times larger (same view)."""
    one = cameras.subset([index])
    K = one.Ks.astype(np.float64)
    K[:, :2] *= factor
    w = [int(round(one.widths[0] * factor))]
    h = [int(round(one.heights[0] * factor))]
    return Cameras(one.viewmats, K, w, h, one.names)


def direction_colors(strands: Strands) -> np.ndarray:
    """``(S, 3)`` RGB per strand: |root-to-tip direction| as colour (x red, y green, z blue)."""
    if not strands.n_strands:
        return np.zeros((0, 3))
    d = strands.tips - strands.roots
    n = np.linalg.norm(d, axis=1, keepdims=True)
    return np.abs(d / np.where(n > 0, n, 1.0)) * 0.85 + 0.1


def root_status_colors(strands: Strands) -> np.ndarray:
    """``(S, 3)`` RGB per strand: grounded green, flying (no root on the skin) red."""
    col = np.tile([0.85, 0.15, 0.1], (strands.n_strands, 1))
    col[strands.grounded] = [0.1, 0.65, 0.2]
    return col


#: ``(len(HAIR_REGIONS), 3)`` RGB per region code (``strandcap.core.conventions.HAIR_REGIONS``):
#: unknown grey, eyelash blue, eyebrow orange, mustache purple, stubble green, beard brown.
REGION_COLORS = np.array(
    [
        [0.5, 0.5, 0.5],
        [0.1, 0.35, 0.9],
        [0.9, 0.45, 0.05],
        [0.6, 0.1, 0.7],
        [0.2, 0.6, 0.2],
        [0.45, 0.25, 0.1],
    ]
)


def region_colors(strands: Strands) -> np.ndarray:
    """``(S, 3)`` RGB per strand by its region (:data:`REGION_COLORS`)."""
    code = np.clip(np.asarray(strands.region, np.int64), 0, len(REGION_COLORS) - 1)
    return REGION_COLORS[code]


def _framing(strands: Strands, mesh: HeadMesh, query, up, size: int) -> Cameras:
    """The four preview cameras (front, 40 deg either side about ``up``, front again) framing
    ``strands``, looking along the mean skin normal under their roots."""
    from strandcap.render.framing import framing_cameras

    roots = np.asarray(strands.roots, np.float64)
    normal = query.closest(roots).normals.mean(axis=0)
    if np.linalg.norm(normal) < 0.1:  # roots all round the head: look from the mesh's centre
        normal = roots.mean(axis=0) - np.asarray(mesh.vertices, np.float64).mean(axis=0)
    return framing_cameras(strands.points, normal, up, azimuths_deg=(0.0, -40.0, 40.0, 0.0), size=size)


#: RGB per :data:`strandcap.eval.LOSS_STATES` in :func:`loss_preview`: covered teal, lost to
#: another strand orange, near only neighbours magenta, with nothing near red
LOSS_COLORS = np.array([[0.15, 0.5, 0.55], [1.0, 0.55, 0.0], [0.8, 0.1, 0.8], [0.9, 0.0, 0.0]])


def loss_preview(
    pred: Strands,
    gt: Strands,
    mesh: HeadMesh,
    distance_mm: float | None,
    angle_deg: float | None,
    up=(0.0, 1.0, 0.0),
    query=None,
    size: int = 640,
) -> np.ndarray:
    """Where strand consistency is lost (``strandcap eval --preview``): ``(size, 4 size, 3)`` RGB
    in [0, 1]. Three views of the ground truth over the shaded mesh, each point coloured by
    :func:`strandcap.eval.sc_loss_points` at the threshold (:data:`LOSS_COLORS`: covered by
    its hair's best strand teal; lost where another strand traces it orange, where only
    neighbouring strands pass magenta, where nothing does red; lost points drawn on top), and
    the predicted strands by direction from the front. Framed on the ground truth as
    :func:`groom_preview` frames a groom. ``distance_mm`` / ``angle_deg`` None: each region of
    a full-face groom at its own loosest threshold
    (:func:`strandcap.eval.by_region.sc_loss_points_by_region`)."""
    from strandcap.eval import sc_loss_points
    from strandcap.geometry import MeshQuery
    from strandcap.render.preview import render_preview

    if not gt.n_strands:
        raise StrandcapError("loss_preview: the ground truth holds no strands")
    q = query or MeshQuery(mesh)
    cams = _framing(gt, mesh, q, up, size)
    if distance_mm is None or angle_deg is None:
        from strandcap.eval.by_region import sc_loss_points_by_region

        points, state = sc_loss_points_by_region(pred, gt)
        at = "each region's loosest threshold"
    else:
        points, state = sc_loss_points(pred, gt, distance_mm, angle_deg)
        at = f"{distance_mm:g} mm / {angle_deg:g} deg"
    colors = LOSS_COLORS[state]
    panels = []
    for i, text in enumerate(
        [
            f"ground truth where SC is lost at {at}",
            "40 deg aside: teal covered, orange by another strand",
            "40 deg aside: magenta near only neighbours, red nothing near",
        ]
    ):
        img = render_preview(cams, i, mesh, points, query=q, point_colors=colors, point_layers=state)
        panels.append(_label(img, text).astype(np.float32) / 255.0)
    if pred.n_strands:
        img = render_preview(cams, 3, mesh, pred, strand_colors=direction_colors(pred), query=q)
    else:
        img = render_preview(cams, 3, mesh, None, query=q)
    panels.append(_label(img, "predicted strands, by direction").astype(np.float32) / 255.0)
    return np.concatenate(panels, axis=1)


def groom_preview(
    strands: Strands,
    mesh: HeadMesh,
    up=(0.0, 1.0, 0.0),
    query=None,
    size: int = 640,
) -> np.ndarray:
    """A picture of a groom without cameras (``strandcap trace --preview``): ``(size, 4 size, 3)``
    RGB in [0, 1]. Three views of the strands over the shaded mesh, coloured by direction
    (:func:`direction_colors`), from the mean skin normal under the roots and 40 deg either side
    about ``up``; a fourth from the front, coloured by region where the groom holds several
    (:func:`region_colors`), else by root status (:func:`root_status_colors`). The cameras
    frame the strands (:func:`strandcap.render.framing.framing_cameras`)."""
    from strandcap.geometry import MeshQuery
    from strandcap.render.preview import render_preview

    if not strands.n_strands:
        raise StrandcapError("groom_preview: no strands to draw")
    q = query or MeshQuery(mesh)
    cams = _framing(strands, mesh, q, up, size)
    by_direction = direction_colors(strands)
    regions = np.unique(np.asarray(strands.region))
    if len(regions) > 1:
        last, caption = region_colors(strands), "by region"
    else:
        last, caption = root_status_colors(strands), "roots: on the skin green, flying red"
    panels = []
    for i, (colors, text) in enumerate(
        [
            (by_direction, "front, by direction"),
            (by_direction, "40 deg one side"),
            (by_direction, "40 deg the other side"),
            (last, caption),
        ]
    ):
        img = render_preview(cams, i, mesh, strands, strand_colors=colors, query=q)
        panels.append(_label(img, text).astype(np.float32) / 255.0)
    return np.concatenate(panels, axis=1)


def render_gaussians(
    g: GaussianSet,
    cameras: Cameras,
    index: int,
    mesh_depth: np.ndarray | None = None,
    eps: float = 3.0,
    background=(0.0, 0.0, 0.0),
) -> np.ndarray:
    """``(H, W, 3)`` RGB render of ``g`` in view ``index`` (numba rasterizer, no gradients),
    gated by ``mesh_depth`` when given, over ``background``."""
    import torch

    from strandcap.render.rasterize import rasterize

    h, w = int(cameras.heights[index]), int(cameras.widths[index])
    bg = np.asarray(background, np.float32)
    if not len(g):
        return np.tile(bg, (h, w, 1))
    f = lambda a: torch.as_tensor(np.ascontiguousarray(a), dtype=torch.float32)  # noqa: E731
    with torch.no_grad():
        out = rasterize(
            f(g.means),
            f(g.quats),
            f(g.log_scales),
            f(g.opacities),
            f(g.colors),
            f(cameras.viewmats[index]),
            f(cameras.Ks[index]),
            w,
            h,
            mesh_depth=None if mesh_depth is None else f(mesh_depth),
            eps=eps,
            gate=mesh_depth is not None,
        )
    rgb = out.features.numpy()
    alpha = out.alpha.numpy()[..., None]
    return np.clip(rgb + (1.0 - alpha) * bg, 0, 1)


def uv_density_map(
    strands: Strands,
    mesh: HeadMesh,
    cfg: ReportConfig,
    window: tuple[float, float, float] | None = None,
    vmax: float | None = None,
) -> tuple[np.ndarray, dict]:
    """``(uv_size, uv_size, 3)`` picture of grounded roots per mm^2 of skin over the mesh's UV
    layout, and figures (roots, UV window, peak density in roots per mm^2).

    Args:
        window: ``(u0, v0, side)`` UV square shown (default: the roots' bounding box + 15%).
        vmax: density (roots per mm^2) at the top of the colour scale (default: the peak).
    """
    import cv2

    n = cfg.uv_size
    img = np.full((n, n, 3), 0.08, np.float32)
    uv = strands.root_uv[strands.grounded]
    uv = uv[np.isfinite(uv).all(1)]
    info: dict = {"roots": int(len(uv))}
    if mesh.uvs is None or not len(uv):
        return img, info
    if window is None:
        lo, hi = uv.min(0), uv.max(0)
        side = float(max(hi - lo)) * 1.15 + 1e-3
        lo = 0.5 * (lo + hi) - side / 2
    else:
        lo, side = np.array(window[:2], np.float64), float(window[2])
    info["window"] = (float(lo[0]), float(lo[1]), side)
    info["uv_box"] = [float(lo[0]), float(lo[1]), float(lo[0] + side), float(lo[1] + side)]

    def to_px(t):  # UV (v up) -> picture pixels (y down)
        p = (t - lo) / side * n
        return np.stack([p[:, 0], n - p[:, 1]], 1)

    # the UV layout (faces touching the box), light grey wires
    fuv = mesh.uvs[mesh.face_uvs]  # (F, 3, 2)
    near = ((fuv >= lo - side * 0.05) & (fuv <= lo + side * 1.05)).all(2).any(1)
    canvas = (img * 255).astype(np.uint8)
    if near.any():
        tri = to_px(fuv[near].reshape(-1, 2)).reshape(-1, 3, 2)
        polys = [np.round(t * 16).astype(np.int32) for t in tri]
        cv2.polylines(canvas, polys, True, (70, 70, 70), 1, cv2.LINE_AA, 4)
    # roots per mm^2 of skin: each root weighted by its face's UV-to-skin area ratio, so the
    # map reads as skin density wherever the UV layout stretches
    px = to_px(uv)
    face = strands.root_face[strands.grounded][np.isfinite(strands.root_uv[strands.grounded]).all(1)]
    ratio = np.ones(len(uv))
    ok = face >= 0
    a_uv, a_mm = _uv_areas(mesh)[face[ok]], mesh.face_areas()[face[ok]]
    ratio[ok] = np.where(a_mm > 0, a_uv / np.maximum(a_mm, 1e-12), 0.0)
    px_uv_area = (side / n) ** 2
    hist, _, _ = np.histogram2d(
        px[:, 1], px[:, 0], bins=n, range=[[0, n], [0, n]], weights=ratio / px_uv_area
    )
    dens = cv2.GaussianBlur(hist.astype(np.float32), (0, 0), cfg.uv_blur_px)
    info["peak_roots_per_mm2"] = float(dens.max())
    v = np.clip(dens / max(float(vmax or dens.max()), 1e-12), 0, 1)
    heat = cv2.applyColorMap((np.sqrt(v) * 255).astype(np.uint8), cv2.COLORMAP_INFERNO)[..., ::-1]
    mask = (v > 0.02)[..., None]
    out = np.where(mask, heat, canvas)
    return out.astype(np.float32) / 255.0, info


def _uv_areas(mesh: HeadMesh) -> np.ndarray:
    t = mesh.uvs[mesh.face_uvs].astype(np.float64)
    a, b = t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]
    return 0.5 * np.abs(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0])


def _label(img: np.ndarray, text: str) -> np.ndarray:
    """Picture with a small caption strip burnt into its top-left corner."""
    import cv2

    a = (np.clip(img, 0, 1) * 255).astype(np.uint8).copy()
    (tw, th), _ = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, 0.45, 1)
    cv2.rectangle(a, (0, 0), (tw + 8, th + 8), (0, 0, 0), -1)
    cv2.putText(a, text, (4, th + 4), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1, cv2.LINE_AA)
    return a


def _resize(img: np.ndarray, w: int, h: int, nearest: bool = False) -> np.ndarray:
    import cv2

    if img.shape[1] == w and img.shape[0] == h:
        return img
    return cv2.resize(img, (w, h), interpolation=cv2.INTER_NEAREST if nearest else cv2.INTER_LINEAR)


# --------------------------------------------------------------------------------------------
# the page


_CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Helvetica,Arial,sans-serif;margin:24px;
color:#1d1d1f;background:#fafafa;max-width:1500px}
h1{font-size:24px;margin:0 0 4px} h2{font-size:18px;margin:28px 0 8px;border-bottom:1px solid #ddd;
padding-bottom:4px} .sub{color:#666;font-size:13px;margin:0 0 12px}
table{border-collapse:collapse;font-size:13px;margin:6px 0} td,th{border:1px solid #ddd;padding:3px 8px;
text-align:right} th{background:#f0f0f0} td.l,th.l{text-align:left}
.row{display:flex;flex-wrap:wrap;gap:8px;margin:6px 0} figure{margin:0;background:#fff;
border:1px solid #ddd;padding:4px} figcaption{font-size:12px;color:#444;max-width:384px}
img{display:block;width:300px;height:auto;image-rendering:auto} img.big{width:420px}
.bar{background:#4a7bd0;height:12px;display:inline-block;vertical-align:middle}
.kv td{text-align:left} pre{font-size:11px;background:#fff;border:1px solid #ddd;padding:8px;
max-height:320px;overflow:auto} .note{font-size:12px;color:#555}
"""


def _figure(img: np.ndarray, caption: str, big: bool = False) -> str:
    cls = ' class="big"' if big else ""
    return (
        f'<figure><img{cls} src="{_png_uri(img)}" alt="{html.escape(caption)}">'
        f"<figcaption>{html.escape(caption)}</figcaption></figure>"
    )


def _table(header: list[str], rows: list[list], left: int = 1) -> str:
    def cell(tag, i, v):
        cls = ' class="l"' if i < left else ""
        return f"<{tag}{cls}>{html.escape(str(v))}</{tag}>"

    out = ["<table><tr>" + "".join(cell("th", i, h) for i, h in enumerate(header)) + "</tr>"]
    for r in rows:
        out.append("<tr>" + "".join(cell("td", i, v) for i, v in enumerate(r)) + "</tr>")
    return "".join(out) + "</table>"


def _pick_views(n_views: int, held: set[int], count: int) -> list[int]:
    """Up to ``count`` view indices, the held-out ones first."""
    return (sorted(held) + [i for i in range(n_views) if i not in held])[: max(count, 0)]


def build_report(
    run_dir,
    capture=None,
    cfg: ReportConfig | None = None,
    query=None,
) -> str:
    """The report page of the run folder ``run_dir`` as an HTML string.

    Args:
        run_dir: a folder written by :func:`strandcap.pipeline.reconstruct`.
        capture: the capture (a :class:`~strandcap.core.Capture` or its folder); default the
            folder recorded in ``run_dir/summary.json``.
        cfg: what to show.
        query: a :class:`~strandcap.geometry.MeshQuery` of the capture's mesh, if one exists.
    """
    from strandcap.geometry import MeshQuery
    from strandcap.io import CaptureOptions, load_capture, read_gaussians, read_strands
    from strandcap.render.preview import render_preview
    from strandcap.stages.orientation import load_orientations, orientation_preview
    from strandcap.stages.tracing.filtering import FilterConfig, filter_mask

    cfg = cfg or ReportConfig()
    t0 = time.perf_counter()
    run_dir = Path(run_dir)
    for name in ("summary.json", "config.json", "strands.npz", "gaussians.ply"):
        if not (run_dir / name).exists():
            raise StrandcapError(f"{run_dir / name}: missing; is {run_dir} a finished strandcap run?")
    summary = read_json_object(run_dir / "summary.json")
    config = read_json_object(run_dir / "config.json")
    region = summary.get("region", config.get("region", "eyebrow"))
    if capture is None:
        capture = summary.get("capture")
    if isinstance(capture, (str, Path)):
        capture = load_capture(capture, CaptureOptions(regions=(region,)))
    cap = capture
    strands = read_strands(run_dir / "strands.npz")
    gaussians = read_gaussians(run_dir / "gaussians.ply")
    metrics = None
    if (run_dir / "metrics.json").exists():
        metrics = read_json_object(run_dir / "metrics.json")
    gt = None
    if cap.root and (Path(cap.root) / "gt_strands.npz").exists():
        gt = read_strands(Path(cap.root) / "gt_strands.npz")

    q = query or MeshQuery(cap.mesh)
    g_cfg = config.get("gaussians") or {}
    holdout = int(g_cfg.get("holdout_every", 8) or 0)
    eps = float(g_cfg.get("gate_eps_mm", 3.0))
    held = {i for i in range(len(cap.views)) if holdout and i % holdout == 0}
    views = _pick_views(len(cap.views), held, cfg.views)
    f_raw = (config.get("tracing") or {}).get("filter") or {}
    f_cfg = FilterConfig(**{k: v for k, v in f_raw.items() if k in FilterConfig.__dataclass_fields__})
    keep = filter_mask(gaussians, f_cfg, q)

    parts: list[str] = []
    depths: dict[int, np.ndarray] = {}  # mesh depth per view, shared by the sections
    stages = summary.get("stages", {})
    total_s = sum(float(r.get("seconds", 0)) for r in stages.values())
    peak = max((float(r.get("peak_rss_mb", 0)) for r in stages.values()), default=0.0)
    n_g = stages.get("gaussians", {})
    parts.append(f"<h1>strandcap run: {html.escape(region)}</h1>")
    parts.append(
        f'<p class="sub">run {html.escape(str(run_dir.resolve()))} &middot; capture '
        f"{html.escape(str(cap.root or ''))} &middot; written {time.strftime('%Y-%m-%d %H:%M')}</p>"
    )
    parts.append('<h2 id="summary">Summary</h2>')
    rows = [
        ["region", region],
        ["views", f"{len(cap.views)} ({len(held)} held out of stage I)"],
        ["image size", f"{cap.views[0].width} x {cap.views[0].height} px"],
        ["head mesh", f"{cap.mesh.n_vertices} vertices, {cap.mesh.n_faces} faces"],
        ["stage I Gaussians", f"{len(gaussians)} ({int(keep.sum())} pass the stage II filter)"],
        ["strands", f"{strands.n_strands} ({int(strands.grounded.sum())} grounded)"],
        ["points", f"{strands.n_points}"],
        ["held-out matte IoU / PSNR", _iou_psnr(n_g)],
        ["time (all stages)", f"{total_s:.1f} s, peak memory {peak / 1024:.2f} GB"],
    ]
    parts.append(
        '<table class="kv">'
        + "".join(
            f"<tr><th class='l'>{html.escape(k)}</th><td>{html.escape(str(v))}</td></tr>" for k, v in rows
        )
        + "</table>"
    )

    parts.append('<h2 id="metrics">Metrics against the ground truth</h2>')
    if metrics:
        sc_rows = [
            [
                f"{s['distance_mm']:g} mm / {s['angle_deg']:g}&deg;".replace("&deg;", "°"),
                f"{s['precision']:.3f}",
                f"{s['recall']:.3f}",
                f"{s['f1']:.3f}",
                f"{s['sc']:.3f}",
                f"{s['root_accuracy']:.3f}",
            ]
            for s in metrics["scores"]
        ]
        parts.append(_table(["threshold", "precision", "recall", "F1", "SC", "root accuracy"], sc_rows))
        parts.append(
            f'<p class="note">strands: predicted {metrics["n_pred"]}, ground truth {metrics["n_gt"]} '
            f"(ratio {metrics['strand_count_ratio']:.3f}); "
            f"total length ratio {metrics.get('total_length_ratio', float('nan')):.3f}; "
            f"length W1 {metrics['length_wasserstein_mm']:.3f} mm, "
            f"histogram L1 {metrics['length_hist_l1']:.3f}; stacked on another strand (within 0.03 mm) "
            f"{metrics.get('stacked_share', float('nan')):.1%} of the length "
            f"(ground truth {metrics.get('gt_stacked_share', float('nan')):.1%}); chained (running "
            f"from one hair's end on along another's) {metrics.get('chained_share', float('nan')):.1%} "
            f"of the strands. F1 and SC as in the paper (section 4), at its thresholds for the region; "
            f"neither sees a hair traced twice nor two hairs joined into one strand, the stacked and "
            f"chained shares do.</p>"
        )
        if metrics.get("support"):
            from strandcap.eval.support import SupportBound

            line = SupportBound.from_dict(metrics["support"]).summary()
            parts.append(
                f'<p class="note">Stage I {html.escape(line)}: what a stage II that bridged every gap '
                "and extended nothing would reach from these Gaussians (strandcap.eval.support).</p>"
            )
        if metrics.get("doubling"):
            from strandcap.eval import Doubling

            line = Doubling.from_dict(metrics["doubling"]).summary()
            parts.append(
                f'<p class="note">{html.escape(line)}: each strand point is attributed to the GT '
                "hair it follows, so a hair drawn twice shows here though F1 and SC do not see it "
                "(strandcap.eval.doubling).</p>"
            )
        parts.extend(_sc_breakdown_section(metrics.get("sc_breakdown")))
    else:
        parts.append('<p class="note">The capture has no ground truth (gt_strands.npz), so no metrics.</p>')

    # photographs next to strand renders from the same cameras
    parts.append('<h2 id="views">Photographs and reconstructed strands, same cameras</h2>')
    parts.append(
        '<p class="note">Per view: the photograph; the stage I Gaussians (depth-gated); the '
        "reconstructed strands over the head mesh; the ground-truth strands when known. Views "
        "marked held out were not used to fit stage I.</p>"
    )
    loss = None
    if gt is not None and gt.n_strands:
        from strandcap.eval import THRESHOLDS, sc_loss_points

        d_mm, a_deg = THRESHOLDS.get(region, THRESHOLDS["beard"])[-1]
        loss_pts, loss_state = sc_loss_points(strands, gt, d_mm, a_deg)
        loss = (loss_pts, LOSS_COLORS[loss_state], loss_state, f"{d_mm:g} mm / {a_deg:g} deg")
    for i in views:
        v = cap.views[i]
        factor = min(cfg.scale, cfg.max_side / max(v.width, v.height))
        cams = scaled_cameras(cap.cameras, i, factor)
        w, h = int(cams.widths[0]), int(cams.heights[0])
        tag = f"{v.name}{' (held out)' if i in held else ''}"
        photo = _resize(v.image[..., :3], w, h)
        depth = depths[i] = q.depth_map(cap.cameras, i)
        gauss = _resize(render_gaussians(gaussians, cap.cameras, i, depth, eps, (1, 1, 1)), w, h)
        rec = render_preview(cams, 0, cap.mesh, strands, query=q)
        figs = [
            _figure(photo, f"{tag}: photograph"),
            _figure(gauss, f"{tag}: stage I Gaussians"),
            _figure(rec, f"{tag}: reconstructed strands ({strands.n_strands})"),
        ]
        if gt is not None:
            figs.append(
                _figure(
                    render_preview(cams, 0, cap.mesh, gt, query=q), f"{tag}: ground truth ({gt.n_strands})"
                )
            )
        if loss is not None:
            pts, colors, state, at = loss
            img = render_preview(cams, 0, cap.mesh, pts, query=q, point_colors=colors, point_layers=state)
            figs.append(
                _figure(
                    img,
                    f"{tag}: where SC is lost at {at}: ground truth teal where its hair's best strand "
                    "covers it; lost orange where another strand traces it, magenta where only "
                    "neighbours pass, red where nothing does",
                )
            )
        parts.append('<div class="row">' + "".join(figs) + "</div>")

    # stage 0
    parts.append('<h2 id="orientation">Orientation maps (stage 0)</h2>')
    parts.append(
        '<p class="note">Hue: the Gabor angle (undirected, 180&deg; around the colour wheel); '
        "brightness: confidence, inside the region's matte.</p>"
    )
    figs = []
    for i in views:
        v = cap.views[i]
        p = run_dir / "orientation" / f"{v.name}.npz"
        if not p.exists():
            continue
        m = load_orientations(p)
        prev = orientation_preview(m.angle, m.confidence, v.mattes.get(region))
        factor = min(cfg.scale, cfg.max_side / max(v.width, v.height))
        prev = _resize(prev, int(v.width * factor), int(v.height * factor), nearest=True)
        figs.append(_figure(prev, f"{v.name}: orientation"))
    parts.append('<div class="row">' + "".join(figs) + "</div>" if figs else "<p>No orientation maps.</p>")

    # Gaussians before / after filtering, in the first view
    parts.append('<h2 id="filtering">Gaussians before and after filtering (stage II)</h2>')
    i = views[0] if views else 0
    v = cap.views[i]
    depth = depths[i] if i in depths else q.depth_map(cap.cameras, i)
    factor = min(cfg.scale, cfg.max_side / max(v.width, v.height))
    w, h = int(v.width * factor), int(v.height * factor)
    removed = gaussians.subset(~keep)
    kept = gaussians.subset(keep)
    white = (1.0, 1.0, 1.0)
    figs = [
        _figure(
            _resize(render_gaussians(gaussians, cap.cameras, i, depth, eps, white), w, h),
            f"all {len(gaussians)} stage I Gaussians",
        ),
        _figure(
            _resize(render_gaussians(kept, cap.cameras, i, depth, eps, white), w, h),
            f"{len(kept)} kept (opacity, needle test, outside the mesh)",
        ),
        _figure(
            _resize(render_gaussians(removed, cap.cameras, i, None, eps, white), w, h),
            f"{len(removed)} removed (drawn ungated)",
        ),
    ]
    parts.append('<div class="row">' + "".join(figs) + "</div>")
    fr = [[k, v] for k, v in sorted(f_raw.items())]
    if fr:
        parts.append('<p class="note">filter: ' + html.escape(", ".join(f"{k} {v}" for k, v in fr)) + "</p>")

    # strands by direction and root status
    parts.append('<h2 id="strands">Strands by direction and by root status (stages II and III)</h2>')
    figs = []
    dark = np.full((cap.mesh.n_faces, 3), 0.35)  # a darker head so the colours stand out
    for i in views[:2]:
        v = cap.views[i]
        factor = min(cfg.scale, cfg.max_side / max(v.width, v.height))
        cams = scaled_cameras(cap.cameras, i, factor)
        figs.append(
            _figure(
                render_preview(
                    cams,
                    0,
                    cap.mesh,
                    strands,
                    strand_colors=direction_colors(strands),
                    background=(0.15, 0.15, 0.15),
                    face_colors=dark,
                    query=q,
                ),
                f"{v.name}: by |root-to-tip direction|: x red, y green, z blue",
            )
        )
        figs.append(
            _figure(
                render_preview(
                    cams, 0, cap.mesh, strands, strand_colors=root_status_colors(strands), query=q
                ),
                f"{v.name}: green grounded, red flying",
            )
        )
    parts.append('<div class="row">' + "".join(figs) + "</div>")
    lengths = strands.arc_lengths()
    if len(lengths):
        parts.append(
            '<p class="note">'
            + html.escape(
                f"{strands.n_strands} strands, {int(strands.grounded.sum())} grounded, "
                f"{int((~strands.grounded).sum())} flying; length median {np.median(lengths):.2f} mm "
                f"(5-95%: {np.percentile(lengths, 5):.2f}-{np.percentile(lengths, 95):.2f} mm); "
                f"points per strand median {int(np.median(strands.counts))}"
            )
            + "</p>"
        )

    # UV roots
    parts.append('<h2 id="uv">UV root density (stage III)</h2>')
    uv_img, uv_info = uv_density_map(strands, cap.mesh, cfg)
    note = f"{uv_info['roots']} roots with UVs"
    if "peak_roots_per_mm2" in uv_info:
        note += f"; peak {uv_info['peak_roots_per_mm2']:.1f} roots per mm² of skin"
    if "uv_box" in uv_info:
        b = uv_info["uv_box"]
        note += f"; UV window u {b[0]:.3f}-{b[2]:.3f}, v {b[1]:.3f}-{b[3]:.3f}"
    figs = [_figure(uv_img, "reconstructed roots per mm² of skin, over the UV layout", big=True)]
    if gt is not None and gt.n_strands and np.isfinite(gt.root_uv).any() and "window" in uv_info:
        gt_img, gt_info = uv_density_map(
            gt.replace(grounded=np.isfinite(gt.root_uv).all(1)),
            cap.mesh,
            cfg,
            window=uv_info["window"],
            vmax=uv_info.get("peak_roots_per_mm2"),
        )
        figs.append(_figure(gt_img, "ground-truth roots, same UV window and colour scale", big=True))
        u0, v0, side = uv_info["window"]
        guv = gt.root_uv[np.isfinite(gt.root_uv).all(1)]
        inside = ((guv >= [u0, v0]) & (guv <= [u0 + side, v0 + side])).all(1)
        note += (
            f"; ground truth peak {gt_info.get('peak_roots_per_mm2', 0):.1f} per mm², "
            f"{(~inside).mean():.0%} of its roots lie outside this window (other UV islands)"
        )
    parts.append('<div class="row">' + "".join(figs) + "</div>")
    parts.append(f'<p class="note">{html.escape(note)}</p>')

    # timings
    parts.append('<h2 id="timings">Stage timings and memory</h2>')
    rows = []
    longest = max((float(r.get("seconds", 0)) for r in stages.values()), default=1.0) or 1.0
    for name, r in stages.items():
        sec = float(r.get("seconds", 0))
        rows.append((name, sec, r.get("peak_rss_mb", ""), r))
        for step, s in (r.get("steps") or {}).items():
            rows.append((f"  {name} / {step}", float(s), "", None))
    body = [
        "<table><tr><th class='l'>stage</th><th>seconds</th><th class='l'></th><th>peak RSS (MB)</th></tr>"
    ]
    for name, sec, mb, _ in rows:
        bar = f'<span class="bar" style="width:{max(1, int(300 * sec / longest))}px"></span>'
        body.append(
            f"<tr><td class='l'>{html.escape(name)}</td><td>{sec:.2f}</td><td class='l'>{bar}</td>"
            f"<td>{html.escape(str(mb))}</td></tr>"
        )
    body.append(
        f"<tr><th class='l'>total</th><th>{total_s:.1f}</th><th></th><th>{peak:.0f}</th></tr></table>"
    )
    parts.append("".join(body))

    parts.append('<h2 id="config">Configuration</h2>')
    parts.append(
        "<details><summary>config.json</summary>"
        f"<pre>{html.escape(json.dumps(config, indent=1))}</pre></details>"
    )
    parts.append(f'<p class="note">report built in {time.perf_counter() - t0:.1f} s by strandcap.</p>')
    return (
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>"
        f"<title>strandcap report: {html.escape(region)}</title><style>{_CSS}</style></head><body>"
        + "\n".join(parts)
        + "</body></html>\n"
    )


def _iou_psnr(rec: dict) -> str:
    iou, psnr = rec.get("heldout_iou"), rec.get("heldout_psnr")
    if iou is None:
        return "n/a"
    return f"{iou:.3f} / {psnr:.1f} dB"


def _sc_breakdown_section(rows) -> list[str]:
    """Where SC is lost (``strandcap.eval.sc_breakdown`` records in metrics.json): one row per
    category that loses anything, one column per threshold."""
    if not rows:
        return []
    cats = [c for c in rows[0]["loss"] if any(r["places"][c] for r in rows)]
    if not cats:
        return ['<p class="note">No GT strand loses any of its length to SC.</p>']
    thresholds = [f"{r['distance_mm']:g} mm / {r['angle_deg']:g}°" for r in rows]
    head = ["SC lost (GT strands, stretches)", *thresholds]
    body = [[c] + [f"{r['loss'][c]:.1f} ({r['places'][c]})" for r in rows] for c in cats]
    return [
        _table(head, body),
        '<p class="note">Where each GT strand\'s best strand misses it: at the root, at the tip or '
        "in a detour; because that strand ends there or leaves along something else; and what "
        "covers the stretch instead (strandcap.eval.breakdown).</p>",
    ]


def build_regions_page(
    out,
    parts: dict[str, Strands],
    groom: Strands,
    capture=None,
    cfg: ReportConfig | None = None,
    query=None,
) -> str:
    """``OUT/report.html`` of a run of several regions (``reconstruct --region all``) as an HTML
    string: per region its strands, its scores at the loosest threshold when it was scored
    (``OUT/REGION/metrics.json``) and a link to its own report; with the ``capture`` (a
    :class:`~strandcap.core.Capture`), the whole groom rendered from its first views coloured by
    region beside the ground truth when the capture has one, and the UV root density of all the
    regions' roots.

    Args:
        out: the run folder holding one folder per region.
        parts: each region's strands, in the order the regions ran.
        groom: all of them in one set (what ``OUT/strands.npz`` holds).
        capture: the capture the regions were reconstructed from; None leaves the pictures out.
        cfg: what to show (``views``: at most two views are rendered here).
        query: a :class:`~strandcap.geometry.MeshQuery` of the capture's mesh, if one exists.
    """
    from strandcap.render.preview import render_preview

    cfg = cfg or ReportConfig()
    out = Path(out)
    rows = []
    for region, strands in parts.items():
        scores = ""
        metrics = out / region / "metrics.json"
        if metrics.exists():
            last = read_json_object(metrics)["scores"][-1]
            scores = (
                f"F1 {last['f1']:.3f}, SC {last['sc']:.3f}, root accuracy {last['root_accuracy']:.3f} "
                f"at {last['distance_mm']:g} mm / {last['angle_deg']:g} deg"
            )
        link = (
            f'<a href="{html.escape(region)}/report.html">report</a>'
            if (out / region / "report.html").exists()
            else ""
        )
        swatch = "".join(f"{int(255 * c):02x}" for c in REGION_COLORS[region_code(region)])
        rows.append(
            f'<tr><td class="l"><span class="bar" style="width:12px;background:#{swatch}"></span> '
            f"{html.escape(region)}</td><td>{strands.n_strands}</td><td class='l'>{scores}</td>"
            f"<td class='l'>{link}</td></tr>"
        )
    total = groom.n_strands
    page = [
        "<!doctype html><html><head><meta charset='utf-8'><title>strandcap: all regions</title>"
        f"<style>{_CSS}</style></head><body>",
        f"<h1>strandcap run: all regions</h1><p class='sub'>{html.escape(str(out))}</p>",
        f"<p>One groom of {total} strands: <code>strands.usdc</code>, <code>strands.hair</code>, "
        "<code>strands.npz</code>.</p>",
        "<table><tr><th class='l'>region</th><th>strands</th><th class='l'>scores</th><th></th></tr>"
        + "".join(rows)
        + "</table>",
    ]
    if capture is not None and groom.n_strands:
        from strandcap.geometry import MeshQuery
        from strandcap.io import read_strands

        q = query or MeshQuery(capture.mesh)
        gt = None
        if capture.root and (Path(capture.root) / "gt_strands.npz").exists():
            gt = read_strands(Path(capture.root) / "gt_strands.npz")
        figs = []
        for i in _pick_views(len(capture.views), set(), min(cfg.views, 2)):
            v = capture.views[i]
            factor = min(cfg.scale, cfg.max_side / max(v.width, v.height))
            cams = scaled_cameras(capture.cameras, i, factor)
            for strands, what in ((groom, "the groom"), (gt, "ground truth")):
                if strands is None:
                    continue
                colors = region_colors(strands)
                img = render_preview(cams, 0, capture.mesh, strands, strand_colors=colors, query=q)
                figs.append(_figure(img, f"{v.name}: {what} ({strands.n_strands} strands), by region"))
        page.append('<h2 id="groom">The groom, coloured by region</h2>')
        page.append('<div class="row">' + "".join(figs) + "</div>")
        if capture.mesh.has_uvs:
            uv_img, uv_info = uv_density_map(groom, capture.mesh, cfg)
            page.append('<h2 id="uv">UV root density, all regions</h2>')
            page.append(
                '<div class="row">'
                + _figure(
                    uv_img,
                    f"roots per mm² of skin over the UV layout ({uv_info['roots']} with UVs)",
                    big=True,
                )
                + "</div>"
            )
    page.append("</body></html>")
    return "".join(page)


def write_report(run_dir, capture=None, cfg: ReportConfig | None = None, query=None) -> Path:
    """Build the report of ``run_dir`` and write it atomically to ``run_dir/report.html``."""
    from strandcap.io.atomic import write_text_atomic

    page = build_report(run_dir, capture, cfg, query)
    path = Path(run_dir) / "report.html"
    write_text_atomic(path, page)
    log.info("report: %s (%.1f MB)", path, len(page) / 1e6)
    return path
