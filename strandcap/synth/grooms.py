"""Procedural facial-hair grooms with exact ground truth (issue 3), in mm on the synthetic head.

Every strand is grounded: root first, on the skin, with root_face / root_bary / root_uv set.
Growth is integrated for all strands at once (a Python loop over *steps*, vectorised over
strands), with the skin pushing points back out every few steps.

Styles and their counts follow the paper's ranges: eyelash 0.3-2.1K strands, eyebrow 1-4.9K,
stubble 4-6K, dense beard 10-45K, long beard 23-60K.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from strandcap.core import HeadMesh, Strands
from strandcap.core.conventions import region_code
from strandcap.geometry import MeshQuery
from strandcap.synth.collide import LaidSegments, settle_step
from strandcap.synth.head import area_faces


@dataclass
class GroomStyle:
    """Parameters of one procedural groom.

    Attributes:
        hair_type: eyelash, eyebrow, mustache, stubble or beard (the strands' region).
        areas: head areas the roots grow on (see strandcap.synth.head.HAIR_AREAS).
        count: number of strands.
        length_mm: (min, max) strand length, drawn log-uniformly.
        step_mm: spacing of the strand points.
        elevation_deg: (min, max) angle between the root direction and the skin.
        gravity_blend: how much the growth direction bends toward gravity per mm (0 = none).
        curl_per_mm: bending toward (+) or away from (-) the skin per mm, radians (eyelashes:
            away from the eye).
        wave_amplitude_mm, wave_period_mm: sinusoidal waviness.
        noise: random direction change per step (radians, std).
        clumps: number of clumps (0 = none); clump_strength pulls tips toward clump centres.
        width_mm: root diameter; tips taper to 30%.
        color: base linear RGB of the hair; per-strand variation is added.
        contact: hairs keep this multiple of their two radii apart: a hair grown onto others
            lies on top of them (``strandcap.synth.collide``). Default 0: hairs pass through
            each other, so those lying on the skin share one sheet 0.15 mm above it (0.3-8.5% of a
            groom's length lies within 0.03 mm of another hair, parallel). 1 removes that, but
            its lifts move one segment end at a time and bend hairs sharply where they cross
            (benchmarks/HISTORY.md, twentieth session).
        slide: a hair the skin or another hair pushes back loses the part of its direction that
            points into the skin, so it slides along it, and hairs curl toward the skin nearest
            them rather than toward their root's. Default False, the generator the benchmarks
            were measured on: a long hair that curls onto the skin keeps pointing into it and
            folds back and forth along it (bends up to 180 deg a step on the long beard).
    """

    hair_type: str
    areas: tuple[str, ...]
    count: int
    length_mm: tuple[float, float]
    step_mm: float = 0.25
    elevation_deg: tuple[float, float] = (15.0, 30.0)
    gravity_blend: float = 0.0
    curl_per_mm: float = 0.0
    wave_amplitude_mm: float = 0.0
    wave_period_mm: float = 6.0
    noise: float = 0.02
    clumps: int = 0
    clump_strength: float = 0.0
    width_mm: float = 0.07
    color: tuple[float, float, float] = (0.06, 0.035, 0.02)
    contact: float = 0.0
    slide: bool = False
    extra: dict = field(default_factory=dict)


STYLES: dict[str, GroomStyle] = {
    "eyebrow": GroomStyle(
        "eyebrow",
        ("eyebrow_l", "eyebrow_r"),
        2400,
        (5.0, 11.0),
        0.2,
        (8.0, 18.0),
        curl_per_mm=0.06,
        noise=0.03,
        width_mm=0.075,
    ),
    "eyelash": GroomStyle(
        "eyelash",
        ("upper_lid_l", "upper_lid_r", "lower_lid_l", "lower_lid_r"),
        600,
        (5.0, 10.0),
        0.1,
        (0.0, 0.0),
        curl_per_mm=-0.12,
        noise=0.02,
        width_mm=0.1,
    ),
    "mustache": GroomStyle(
        "mustache",
        ("mustache",),
        3000,
        (6.0, 14.0),
        0.3,
        (15.0, 30.0),
        gravity_blend=0.03,
        curl_per_mm=0.04,
        noise=0.03,
        width_mm=0.09,
    ),
    "stubble": GroomStyle(
        "stubble",
        ("mustache", "chin", "jaw", "cheeks", "neck"),
        5000,
        (1.0, 3.0),
        0.1,
        (30.0, 55.0),
        noise=0.03,
        width_mm=0.08,
    ),
    "beard": GroomStyle(
        "beard",
        ("mustache", "chin", "jaw", "cheeks", "neck"),
        20000,
        (6.0, 16.0),
        0.4,
        (15.0, 30.0),
        gravity_blend=0.04,
        curl_per_mm=0.03,
        wave_amplitude_mm=0.12,
        wave_period_mm=6.0,
        noise=0.03,
        clumps=300,
        clump_strength=0.3,
        width_mm=0.09,
    ),
    "long_beard": GroomStyle(
        "beard",
        ("mustache", "chin", "jaw", "cheeks", "neck"),
        30000,
        (20.0, 60.0),
        0.5,
        (15.0, 30.0),
        gravity_blend=0.06,
        curl_per_mm=0.02,
        wave_amplitude_mm=0.3,
        wave_period_mm=10.0,
        noise=0.03,
        clumps=500,
        clump_strength=0.45,
        width_mm=0.1,
    ),
}


def sample_roots(mesh: HeadMesh, faces: np.ndarray, n: int, rng) -> tuple[np.ndarray, np.ndarray]:
    """``n`` area-uniform surface samples on ``faces``: ``(face (n,), bary (n, 3))``."""
    if faces.size == 0:
        raise ValueError("the groom's areas have no faces on this mesh")
    area = mesh.face_areas()[faces]
    f = rng.choice(faces, size=n, p=area / area.sum())
    r1, r2 = rng.random(n), rng.random(n)
    s = np.sqrt(r1)
    bary = np.stack([1 - s, s * (1 - r2), s * r2], 1)
    return f, bary


def _normalize(v):
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def _rotate_toward(d, target, angle):
    """Rotate unit vectors ``d (n, 3)`` toward ``target (n, 3)`` by ``angle (n,)`` radians."""
    t = target - np.sum(target * d, 1, keepdims=True) * d
    t = _normalize(t)
    a = angle[:, None]
    return _normalize(np.cos(a) * d + np.sin(a) * t)


def growth_directions(style: GroomStyle, roots, normals, gravity, rng):
    """In-skin growth direction ``(n, 3)`` per root (unit, tangent to the skin)."""
    x = roots[:, 0]
    n = len(roots)
    if style.hair_type == "eyebrow":
        side = np.sign(x)
        ax = np.abs(x)
        u = np.clip((ax - 8.0) / 45.0, 0.0, 1.0)  # 0 at the inner end, 1 at the tail
        lateral = np.stack([side, np.zeros(n), np.zeros(n)], 1)
        up = np.tile([0.0, 1.0, 0.0], (n, 1))
        # inner strands rise, the body runs toward the temple, the tail points down and out
        ang = np.where(u < 0.2, np.radians(75 - 200 * u), np.radians(20 - 45 * np.clip(u - 0.2, 0, 1)))
        ang += rng.normal(0, np.radians(8), n)
        d = np.cos(ang)[:, None] * lateral + np.sin(ang)[:, None] * up
    elif style.hair_type == "eyelash":
        # away from the eye centre (eyes at x = +-31 mm), within the skin's tangent plane
        eye = np.stack([np.sign(x) * 31.0, np.zeros(n), np.full(n, -5.0)], 1)
        d = roots - eye
        d[:, 2] = np.maximum(d[:, 2], 0.0) + 4.0  # lashes point out of the face
    elif style.hair_type == "mustache":
        side = np.sign(x + 1e-6)
        d = np.stack([0.8 * side, -1.0 + 0 * x, np.zeros(n)], 1)
    else:  # stubble / beard: downward, bending out along the jaw, with regional variation
        d = np.tile(np.asarray(gravity, np.float64), (n, 1)) * 1.0
        d[:, 0] += 0.35 * np.tanh(x / 25.0)
        d[:, 2] += 0.25
        d += rng.normal(0, 0.15, (n, 3))
    d = d - np.sum(d * normals, 1, keepdims=True) * normals
    return _normalize(d)


def grow(
    style: GroomStyle, mesh: HeadMesh, seed: int = 0, gravity=(0.0, -1.0, 0.0), query: MeshQuery | None = None
) -> Strands:
    """Grow ``style`` on ``mesh`` (the skin-only synthetic head, mm); returns grounded Strands."""
    rng = np.random.default_rng(seed)
    q = query or MeshQuery(mesh)
    g = _normalize(np.asarray(gravity, np.float64)[None])[0]
    if style.hair_type == "eyelash":
        face, bary = _lid_margin_roots(mesh, style, rng)
    else:
        face, bary = sample_roots(mesh, area_faces(mesh, style.areas), style.count, rng)
    n = len(face)
    roots = mesh.point_at(face, bary)
    normals = mesh.normal_at(face, bary)
    tangent = growth_directions(style, roots, normals, g, rng)
    elev = np.radians(rng.uniform(*style.elevation_deg, n))
    if style.hair_type == "eyelash":
        upper = np.isin(face, area_faces(mesh, ("upper_lid_l", "upper_lid_r")))
        elev = np.radians(np.where(upper, rng.uniform(55, 75, n), rng.uniform(45, 65, n)))
    d = _normalize(np.cos(elev)[:, None] * tangent + np.sin(elev)[:, None] * normals)
    lo, hi = style.length_mm
    length = np.exp(rng.uniform(np.log(lo), np.log(hi), n))
    if style.hair_type == "eyelash":
        length = np.where(upper, length, 0.55 * length)  # lower lashes are shorter
    steps = np.maximum(2, np.ceil(length / style.step_mm).astype(np.int64))
    n_max = int(steps.max()) + 1
    pts = np.empty((n, n_max, 3))
    pts[:, 0] = roots
    curl = style.curl_per_mm * style.step_mm
    if style.hair_type == "eyelash":
        # lashes curl away from the eye: upper ones upward, lower ones downward
        curl_target = np.where(upper[:, None], [[0, 1.0, -0.2]], [[0, -1.0, -0.2]])
    # clumps: strands share a clump's direction drift
    clump_dir = None
    if style.clumps:
        centres = roots[rng.choice(n, size=min(style.clumps, n), replace=False)]
        from scipy.spatial import cKDTree

        _, cid = cKDTree(centres).query(roots)
        cdir = _normalize(rng.normal(0, 1, (len(centres), 3)))
        clump_dir = cdir[cid]
    phase = rng.uniform(0, 2 * np.pi, n)
    wave_axis = _normalize(np.cross(d, normals))
    step = style.step_mm * length / (steps * style.step_mm)  # exact length per strand
    skin_normals = normals
    # a push-out longer than this is a fold's or the open neck's artefact (see _push_out)
    max_move = np.maximum(2.0 * step, 1.0)
    # the hair rises off the skin at its elevation and eases onto its resting height
    rise = np.maximum(np.tan(elev), np.tan(np.radians(5.0)))
    laid = None
    if style.contact > 0:
        r_max = 0.5 * style.width_mm * style.contact
        laid = LaidSegments(int(steps.sum()), cell=2.0 * style.step_mm + 4.0 * r_max)
    for k in range(1, n_max):
        arc = k * step
        if style.gravity_blend:
            d = _rotate_toward(d, np.tile(g, (n, 1)), np.full(n, style.gravity_blend * step[0]))
        if curl:
            # toward the skin nearest the hair (the root's skin while it is short): toward the
            # root's skin instead would turn a hair sliding along the neck round in a U
            target = (
                curl_target if style.hair_type == "eyelash" else -(skin_normals if style.slide else normals)
            )
            d = _rotate_toward(d, target, np.full(n, abs(curl)))
        if clump_dir is not None and style.clump_strength:
            d = _rotate_toward(d, clump_dir, np.full(n, style.clump_strength * 0.02))
        d = _normalize(d + rng.normal(0, style.noise, (n, 3)))
        wave = 0.0
        if style.wave_amplitude_mm:
            w = 2 * np.pi / style.wave_period_mm
            wave = (style.wave_amplitude_mm * w * np.cos(w * arc + phase) * step)[:, None] * wave_axis
        free = pts[:, k - 1] + d * step[:, None] + wave
        pts[:, k] = free
        clearance = root_clearance(arc, rise)
        skin_normals = _push_out(pts[:, k], q, clearance, pts[:, k - 1], skin_normals, max_move)
        if laid is not None:
            # the segment's radius where it ends, as the widths taper below
            radius = 0.5 * style.width_mm * style.contact * (1.0 - 0.7 * k / steps)
            settle_step(laid, pts[:, k - 1], pts[:, k], skin_normals, radius, k <= steps)
        if style.slide:
            # a hair the skin (or another hair) pushed back loses the part of its direction
            # into the skin: it slides along what it lies on instead of pressing into it step
            # after step. Only that part: taking the push's own direction would tilt hairs
            # away from the skin wherever a step near the root is pushed out
            moved = np.any(pts[:, k] != free, axis=1)
            if np.any(moved):
                n_k = skin_normals[moved]
                into = np.minimum(np.sum(d[moved] * n_k, 1, keepdims=True), 0.0)
                d[moved] = _normalize(d[moved] - into * n_k)
    counts = steps + 1
    keep = np.arange(n_max)[None, :] < counts[:, None]
    points = pts[keep]
    offsets = np.zeros(n + 1, np.int64)
    np.cumsum(counts, out=offsets[1:])
    taper = np.concatenate([np.linspace(1.0, 0.3, c) for c in counts])
    colors = np.clip(np.asarray(style.color)[None] * rng.uniform(0.7, 1.4, (n, 1)), 0, 1)
    uv = mesh.uv_at(face, bary) if mesh.has_uvs else np.full((n, 2), np.nan)
    return Strands(
        points,
        offsets,
        root_uv=uv,
        root_face=face,
        root_bary=bary,
        region=np.full(n, region_code(style.hair_type)),
        grounded=np.ones(n, bool),
        widths=style.width_mm * taper,
        colors=np.repeat(colors, counts, axis=0),
    )


#: Height over the skin (mm) that grown hair is kept at, away from its root.
SKIN_CLEARANCE_MM = 0.15


def root_clearance(arc, rise, height: float = SKIN_CLEARANCE_MM) -> np.ndarray:
    """Least height over the skin ``(N,)`` mm of a hair's point at arc length ``arc`` (mm, ``(N,)``
    or scalar) from its root: ``height * (1 - exp(-arc * rise / height))``, which leaves the
    root with slope ``rise (N,)`` (tan of its elevation) and eases onto ``height``.

    A constant ``height`` from the first step on lifted every hair's first point 0.15 mm off its
    root, a kink of 28 deg (median; 31% over 30 deg) between its first segment and the next on
    the eyebrow, against its 8-18 deg elevation: the stage-I-like brow's strands, which run
    along the hair, missed the kinked segment at SC's angle thresholds (evaluated without each
    GT hair's first point, SC rose from 0.807 / 0.875 / 0.967 to 0.838 / 0.899 / 0.973;
    benchmarks/HISTORY.md, twenty-first session)."""
    return height * (1.0 - np.exp(-np.asarray(arc, np.float64) * rise / height))


def _push_out(p, q: MeshQuery, min_clearance, prev, prev_normals, max_move) -> np.ndarray:
    """Move points ``p (N, 3)`` closer than ``min_clearance`` (mm, scalar or ``(N,)``) to the
    skin (or inside it) back out, in place; returns the skin normal at each point's closest skin
    point ``(N, 3)``.

    A point that went deep into the skin at a fold (under the chin, at the lips) can have its
    closest skin point far away: pushing it there would add a straight jump of tens of mm to
    the hair. Where the push would put the point more than ``max_move (N,)`` mm from the
    hair's previous point ``prev (N, 3)``, the step slides along the skin's tangent plane at
    ``prev`` (normal ``prev_normals (N, 3)``) instead, and is then pushed out from there.
    A point more than ``max_move`` inside is left where it is.
    """
    r = q.closest(p)
    normals = r.normals.copy()
    min_clearance = np.broadcast_to(np.asarray(min_clearance, np.float64), (len(p),))
    # one step cannot go deeper than a step into the skin: a deeper "inside" is the sign of the
    # head's open neck cut seen from below, where a long beard hangs
    bad = (r.signed_distance < min_clearance) & (r.signed_distance > -max_move)
    if np.any(bad):
        out = r.points[bad] + r.normals[bad] * min_clearance[bad, None]
        jump = np.linalg.norm(out - prev[bad], axis=1) > max_move[bad]
        if np.any(jump):
            idx = np.flatnonzero(bad)[jump]
            step = p[idx] - prev[idx]
            nrm = prev_normals[idx]
            slid = prev[idx] + step - np.sum(step * nrm, 1, keepdims=True) * nrm
            r2 = q.closest(slid)
            c = min_clearance[idx]
            under = r2.signed_distance < c
            slid[under] = r2.points[under] + r2.normals[under] * c[under, None]
            out[jump] = slid
            normals[idx] = r2.normals
        p[bad] = out
    return normals


#: Lash roots sit on lid faces whose normal has at least this +Z (out of the face) component.
MARGIN_FACING = 0.2


def _lid_margin_roots(mesh: HeadMesh, style: GroomStyle, rng):
    """Eyelash roots in rows along the lid margins (the lid faces nearest the eye opening)."""
    out_f, out_b = [], []
    per = style.count // 4
    centres = mesh.triangles().mean(1)
    # the smooth normal a root gets anywhere on the face: the least +Z of its corners'
    facing = mesh.vertex_normals[mesh.faces][:, :, 2].min(1)
    for name in ("upper_lid_l", "upper_lid_r", "lower_lid_l", "lower_lid_r"):
        faces = area_faces(mesh, (name,))
        # the lid's front: its inner face turns back toward the eyeball, and lashes grown
        # along that face's normal go into the eye
        front = faces[facing[faces] >= MARGIN_FACING]
        faces = front if front.size else faces
        if faces.size == 0:
            continue
        c = centres[faces]
        eye_x = np.sign(c[:, 0].mean()) * 31.0
        # distance from the eye's optical axis: the margin is the innermost ring of the lid
        r = np.hypot(c[:, 0] - eye_x, c[:, 1])
        margin = faces[r <= np.quantile(r, 0.2)]
        count = per if name.startswith("upper") else per // 2
        f, b = sample_roots(mesh, margin, count, rng)
        out_f.append(f)
        out_b.append(b)
    return np.concatenate(out_f), np.concatenate(out_b)


def make_groom(
    name: str, mesh: HeadMesh, seed: int = 0, count: int | None = None, gravity=(0.0, -1.0, 0.0), **overrides
) -> Strands:
    """A named groom (``eyebrow``, ``eyelash``, ``mustache``, ``stubble``, ``beard``,
    ``long_beard``) with optional overrides of its :class:`GroomStyle` fields."""
    if name not in STYLES:
        raise ValueError(f"unknown groom {name!r}; expected one of {', '.join(STYLES)}")
    style = STYLES[name]
    if count is not None:
        overrides["count"] = count
    if overrides:
        style = replace(style, **overrides)
    return grow(style, mesh, seed, gravity)
