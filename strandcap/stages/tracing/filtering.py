"""Stage II.1: filtering, needle splitting and opacity-weighted mean-shift (paper section 3.2,
appendix "Stage II: Gaussian Filtering" and "Stage II: Tracing").

1. Keep Gaussians with opacity above ``min_opacity``, a needle-like effective rank
   (erank = exp(-sum q log q), q = s^2 / sum s^2; a needle is ~1, a sphere 3), and a centre
   outside the tracked mesh.
2. Split each needle along its principal axis every 0.1 mm, copying direction and opacity.
3. Consolidate with CT2Hair's mean-shift, weighted by opacity (paper eqs. 4-5): neighbour
   lines are intersected with the plane through p normal to d; weights
   alpha^lambda exp(-|p - x|^2 / 2 sigma_p^2 - theta^2 / 2 sigma_d^2), self term included.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from strandcap.core import GaussianSet
from strandcap.geometry.point_grid import PointGrid, balanced_cell_runs, cell_span, put_rows, take_rows


@dataclass
class FilterConfig:
    """Step II.1 filtering and splitting.

    Attributes:
        min_opacity: keep Gaussians with opacity above this. The paper gives no value; 0.05
            keeps faint but real strands (tracing weights by opacity anyway, appendix).
        max_erank: keep Gaussians with effective rank below this (1 = perfect needle, 3 = ball).
            1.6 corresponds to a ~3.5:1 axis ratio; chosen, the paper gives no value.
        remove_inside_mesh: prune Gaussians whose centre is inside the tracked mesh (paper).
        split_spacing_mm: split needles along the axis every this many mm (paper: 0.1).
        split_extent_sigma: a needle spans +-this many sigmas along its axis when split.
        max_needle_mm: drop Gaussians whose split span (2 x ``split_extent_sigma`` x largest
            scale) is longer than this. Chosen, the paper gives no value: stage I's longest
            needle on the demo brows spans 4 mm, and a huge floater from another 3DGS tool
            would otherwise split into millions of points.
    """

    min_opacity: float = 0.05
    max_erank: float = 1.6
    remove_inside_mesh: bool = True
    split_spacing_mm: float = 0.1
    split_extent_sigma: float = 1.0
    max_needle_mm: float = 10.0


@dataclass
class MeanShiftConfig:
    """Opacity-weighted mean-shift consolidation (CT2Hair's kernel with the paper's opacity term).

    Attributes:
        sigma_p_mm: spatial bandwidth (CT2Hair: 0.1 mm; the region presets use less, below
            half the spacing of neighbouring facial hairs, so that a needle's duplicates
            collapse onto it but neighbouring hairs are not pulled together).
        sigma_d_deg: angular bandwidth (CT2Hair: 30 deg).
        radius_mm: neighbour search radius. CT2Hair uses 2 mm on CT scans; facial hair is
            sparser and crosses more, so 0.2 mm (2 sigma_p) keeps neighbouring strands apart
            (measured on the synthetic eyebrow: F1 at 0.1 mm 0.61 with 0.4 mm, 0.70 with 0.2).
        opacity_exponent: lambda in alpha^lambda (the paper gives none; 2 chosen).
        iterations: mean-shift iterations.
        opacity_weighting: the paper's opacity term; False is the ablation (lambda = 0).
        reaim_radius_mm: before mean-shift, a needle shorter than the split spacing (one split
            point) takes its direction from the longer needles' points within this radius
            (:func:`reaim_single_points`; strandcap's, 0: off). The paper names "a weak
            principal axis" as a cause of unreliable directions. On real stage I output
            the shortest needles' axes err most (beard demo, by length quintile: median 22.6,
            13.5, 6.0, 3.4, 2.3 deg), and on beards they are the opaque ones, so opacity
            weighting favours them (benchmarks/HISTORY.md, forty-fourth session). The beard
            preset uses 0.15 mm. On the three 512-px beard demos F1 / SC at 0.5 mm / 20 deg
            rose 0.9841 / 0.9385 -> 0.9875 / 0.9454 and the GT length traced twice fell 8.2%
            -> 6.0%; on a 384-px demo it was not chosen on, 0.971 / 0.906 -> 0.976 / 0.908, with
            831 -> 769 strands for 613 hairs. On the brow and lash demos it cost SC 0.004-0.006
            at the finest threshold, so they keep 0. The stage-I-like generators make no
            needle that short, so their figures stand.
        reaim_neighbours: at most this many nearest longer-needle points vote (each weighted
            by its needle's span).
    """

    sigma_p_mm: float = 0.1
    sigma_d_deg: float = 30.0
    radius_mm: float = 0.2
    opacity_exponent: float = 2.0
    iterations: int = 3
    opacity_weighting: bool = True
    reaim_radius_mm: float = 0.0
    reaim_neighbours: int = 16


#: Region presets. Measured on the synthetic grooms (bench_tracing): sigma_p 0.1 mm pulls
#: eyebrow hairs (median 0.15 mm apart) together: eyebrow SC at 0.2 mm / 20 deg 0.65 with
#: 0.1 mm, 0.73 with 0.03, 0.75 with 0.02 (0.02 also gives the strand count nearest the
#: truth); eyelashes score best with 0.03 mm, beards with 0.05 mm. The angular bandwidth is 8
#: deg for brows and beards: CT2Hair's 30 deg blends hairs that cross at 10-30 deg, the
#: crossings where traced paths swap hairs; with 8 deg (and the tracer's angular weighting) SC
#: rose from 0.708 / 0.806 / 0.942 to 0.718 / 0.812 / 0.948 on the stage-I-like eyebrow (F1 fell
#: by 0.004-0.006 at the two fine thresholds) and from 0.877 / 0.970 / 0.973 to 0.898 / 0.976 /
#: 0.978 on the dense beard; on real stage I output it changed SC by -0.001 (eyebrow demo) and
#: +0.003 (beard patch). Eyelashes lost 0.004 with it and keep 30 deg.
MEAN_SHIFT_PRESETS = {
    "eyebrow": MeanShiftConfig(sigma_p_mm=0.02, sigma_d_deg=8.0),
    "eyelash": MeanShiftConfig(sigma_p_mm=0.03),
    "beard": MeanShiftConfig(sigma_p_mm=0.05, sigma_d_deg=8.0, reaim_radius_mm=0.15),
    "mustache": MeanShiftConfig(sigma_p_mm=0.05, sigma_d_deg=8.0),
    "stubble": MeanShiftConfig(sigma_p_mm=0.05, sigma_d_deg=8.0),
}


def effective_rank(log_scales: np.ndarray) -> np.ndarray:
    """erank ``(N,)`` of Gaussians with ``log_scales (N, 3)``: exp of the entropy of s^2 / sum s^2."""
    s2 = np.exp(2.0 * np.asarray(log_scales, np.float64))
    q = s2 / s2.sum(1, keepdims=True)
    return np.exp(-np.sum(q * np.log(np.maximum(q, 1e-300)), axis=1))


def needle_span_mm(g: GaussianSet, cfg: FilterConfig) -> np.ndarray:
    """``(N,)`` length, mm, that :func:`split_needles` spreads each Gaussian's points over."""
    return 2.0 * cfg.split_extent_sigma * np.exp(g.log_scales.max(1).astype(np.float64))


def filter_tests(g: GaussianSet, cfg: FilterConfig) -> dict[str, np.ndarray]:
    """The Gaussians each of filtering's shape tests drops: ``(N,)`` bool per test, keyed
    ``"opacity"``, ``"rank"`` and ``"length"`` (:func:`filter_test_words` names them)."""
    return {
        "opacity": g.opacities <= cfg.min_opacity,
        "rank": effective_rank(g.log_scales) >= cfg.max_erank,
        "length": needle_span_mm(g, cfg) > cfg.max_needle_mm,
    }


def filter_test_words(test: str, cfg: FilterConfig) -> str:
    """What failing :func:`filter_tests`' ``test`` means, for messages ("opacity 0.05 or less")."""
    return {
        "opacity": f"opacity {cfg.min_opacity:g} or less",
        "rank": f"effective rank {cfg.max_erank:g} or more",
        "length": f"longer than {cfg.max_needle_mm:g} mm",
    }[test]


def filter_mask(g: GaussianSet, cfg: FilterConfig, mesh_query=None, fails=None) -> np.ndarray:
    """Which Gaussians survive filtering: ``(N,)`` bool. ``fails``: :func:`filter_tests` of
    ``g``, when already computed."""
    fails = filter_tests(g, cfg) if fails is None else fails
    keep = ~np.logical_or.reduce(list(fails.values()))
    if cfg.remove_inside_mesh and mesh_query is not None and keep.any():
        idx = np.flatnonzero(keep)
        keep[idx[mesh_query.contains(g.means[idx])]] = False
    return keep


@dataclass
class OrientedPoints:
    """The directional point set stage II traces (split needles).

    Attributes:
        points: ``(M, 3)`` positions, mm.
        dirs: ``(M, 3)`` unit directions (undirected).
        opacity: ``(M,)`` in (0, 1).
        parent: ``(M,)`` index of the Gaussian each point came from.
    """

    points: np.ndarray
    dirs: np.ndarray
    opacity: np.ndarray
    parent: np.ndarray

    def __len__(self) -> int:
        return len(self.points)


def split_counts(g: GaussianSet, cfg: FilterConfig) -> np.ndarray:
    """``(N,)`` int64: how many points :func:`split_needles` makes of each Gaussian."""
    return np.floor(needle_span_mm(g, cfg) / cfg.split_spacing_mm + 1e-6).astype(np.int64) + 1


def split_needles(g: GaussianSet, cfg: FilterConfig, axes: np.ndarray | None = None) -> OrientedPoints:
    """Resample every Gaussian along its principal axis every ``split_spacing_mm`` over
    +-``split_extent_sigma`` sigmas of its largest scale (at least one point, at the centre).

    ``axes`` ``(N, 3)`` unit directions replace the principal axes (stage II.0's
    multi-view directions); the extent stays the largest scale's, the Gaussian's evidence of
    how far its hair runs."""
    axes = g.principal_axes() if axes is None else np.asarray(axes, np.float64)
    n = split_counts(g, cfg)
    parent = np.repeat(np.arange(len(g)), n)
    start = np.repeat(np.cumsum(n) - n, n)
    j = np.arange(parent.size) - start
    offset = (j - 0.5 * (n[parent] - 1)) * cfg.split_spacing_mm
    pts = g.means[parent].astype(np.float64) + offset[:, None] * axes[parent]
    return OrientedPoints(pts, axes[parent], g.opacities[parent].astype(np.float64), parent)


def reaim_single_points(
    op: OrientedPoints, single: np.ndarray, weight: np.ndarray, radius_mm: float, neighbours: int
) -> tuple[OrientedPoints, int]:
    """New directions for the points of single-point needles: ``(points, how many changed)``.

    Each point with ``single`` set takes the principal eigenvector of the weighted structure
    tensor sum w_k d_k d_k^T of the up to ``neighbours`` nearest points without it within
    ``radius_mm``, signed to agree with its own direction; a point with none keeps its own.

    Args:
        op: the split points (M points).
        single: ``(M,)`` bool, the points whose needle gave only this one point.
        weight: ``(M,)`` each point's vote, >= 0 (its needle's span, mm).
        radius_mm: how far a voter may lie.
        neighbours: at most this many voters per point.
    """
    from scipy.spatial import cKDTree

    todo = np.flatnonzero(single)
    voters = np.flatnonzero(~single)
    if not len(todo) or not len(voters) or radius_mm <= 0:
        return op, 0
    k = int(min(neighbours, len(voters)))
    dist, idx = cKDTree(op.points[voters]).query(
        op.points[todo], k=k, distance_upper_bound=radius_mm, workers=-1
    )
    dist, idx = dist.reshape(len(todo), k), idx.reshape(len(todo), k)
    found = np.isfinite(dist)
    rows = voters[np.where(found, idx, 0)]  # (S, k)
    w = np.where(found, weight[rows], 0.0)
    d = op.dirs[rows]
    tensor = np.einsum("sk,ski,skj->sij", w, d, d)
    has = w.sum(1) > 0
    new = np.linalg.eigh(tensor[has])[1][:, :, -1]
    own = op.dirs[todo[has]]
    new *= np.where(np.einsum("sd,sd->s", new, own) < 0, -1.0, 1.0)[:, None]
    dirs = op.dirs.copy()
    dirs[todo[has]] = new
    return OrientedPoints(op.points, dirs, op.opacity, op.parent), int(has.sum())


def reaim_single_points_reference(op, single, weight, radius_mm, neighbours) -> np.ndarray:
    """Plain per-point version of :func:`reaim_single_points`: the new ``(M, 3)`` directions."""
    dirs = op.dirs.copy()
    voters = np.flatnonzero(~single)
    for i in np.flatnonzero(single):
        dist = np.linalg.norm(op.points[voters] - op.points[i], axis=1)
        near = voters[np.argsort(dist, kind="stable")[:neighbours]]
        near = near[np.linalg.norm(op.points[near] - op.points[i], axis=1) <= radius_mm]
        if not len(near) or weight[near].sum() <= 0:
            continue
        tensor = sum(weight[j] * np.outer(op.dirs[j], op.dirs[j]) for j in near)
        v = np.linalg.eigh(tensor)[1][:, -1]
        dirs[i] = -v if v @ op.dirs[i] < 0 else v
    return dirs


#: Samples of the angular kernel over |cos theta| in [0, 1] at sigma_d = 30 deg (more at smaller
#: sigma_d, as 1 / sigma_d^2). Linear interpolation between them is within 3e-8 of
#: exp(-arccos(c)^2 / 2 sigma_d^2) (theta^2 is smooth in c, also at c = 1), and replaces an
#: arccos per neighbour by a table read.
ANGULAR_TABLE_STEPS = 8192


def angular_kernel_table(sigma_d_rad: float) -> np.ndarray:
    """exp(-theta^2 / 2 sigma_d^2) at cos theta = 0, 1/n, ..., 1: ``(n + 1,)``, with
    n = ``ANGULAR_TABLE_STEPS`` * max(1, (30 deg / sigma_d)^2), at most 2^22."""
    scale = max(1.0, (np.radians(30.0) / max(float(sigma_d_rad), 1e-6)) ** 2)
    steps = int(min(np.ceil(ANGULAR_TABLE_STEPS * scale), 2**22))
    theta = np.arccos(np.linspace(0.0, 1.0, steps + 1))
    return np.exp(-(theta**2) / (2.0 * float(sigma_d_rad) ** 2))


@numba.njit(parallel=True, cache=True)
def _mean_shift_step(
    pts,
    dirs,
    alpha_w,
    keys,
    cell_start,
    col_start,
    dims,
    chunk_cells,
    radius,
    sigma_p,
    angular_table,
    out_p,
    out_d,
):
    """One Jacobi iteration over points given in grid order (``PointGrid.order``), so that a
    cell's points and its neighbours are contiguous in memory; the outputs are in that order too.
    ``alpha_w`` is the opacity weight alpha^lambda per point; ``angular_table`` is
    :func:`angular_kernel_table` (the angular term by |cos theta|, interpolated linearly).

    Every point of a cell shares the cell's 3^3 block of neighbours, so the block's nine column
    runs are looked up once per cell, not once per point (a beard's cells hold about three
    points: the lookups were 45% of the time). Threads take the cells in ``chunk_cells`` runs
    (``chunk_cells[c]:chunk_cells[c + 1]``) of about equal point counts. Neighbours are summed in
    the same order as a per-point loop would, so the result does not depend on the chunking."""
    inv2p = 1.0 / (2.0 * sigma_p * sigma_p)
    steps = angular_table.shape[0] - 1
    r2 = radius * radius
    nz, ny = dims[2], dims[1]
    for ch in numba.prange(chunk_cells.shape[0] - 1):
        span = np.empty((9, 2), np.int64)
        for m in range(chunk_cells[ch], chunk_cells[ch + 1]):
            key = keys[m]
            ci, cj, ck = key // (nz * ny), (key // nz) % ny, key % nz
            n_span, c0, c1 = 0, max(ck - 1, 0), min(ck + 1, nz - 1)
            for a in range(max(ci - 1, 0), min(ci + 2, dims[0])):
                for b in range(max(cj - 1, 0), min(cj + 2, ny)):
                    q0, q1 = cell_span(keys, cell_start, col_start, dims, a, b, c0, c1)
                    span[n_span, 0], span[n_span, 1] = q0, q1
                    n_span += 1
            for i in range(cell_start[m], cell_start[m + 1]):
                px, py, pz = pts[i, 0], pts[i, 1], pts[i, 2]
                dx, dy, dz = dirs[i, 0], dirs[i, 1], dirs[i, 2]
                w0 = alpha_w[i]  # self term: x_0 = p, v_0 = d
                sw = w0
                spx, spy, spz = w0 * px, w0 * py, w0 * pz
                sdx, sdy, sdz = w0 * dx, w0 * dy, w0 * dz
                for u_span in range(n_span):
                    for k in range(span[u_span, 0], span[u_span, 1]):
                        if k == i:
                            continue
                        mx, my, mz = pts[k, 0] - px, pts[k, 1] - py, pts[k, 2] - pz
                        if mx * mx + my * my + mz * mz > r2:
                            continue
                        vx, vy, vz = dirs[k, 0], dirs[k, 1], dirs[k, 2]
                        vd = vx * dx + vy * dy + vz * dz
                        if vd < 0:  # undirected: align the neighbour with d
                            vx, vy, vz, vd = -vx, -vy, -vz, -vd
                        if vd < 1e-3:
                            continue  # parallel to the plane: no intersection
                        # the neighbour's line mu + s v meets the plane (x - p) . d = 0
                        s = -(mx * dx + my * dy + mz * dz) / vd
                        xx, xy, xz = pts[k, 0] + s * vx, pts[k, 1] + s * vy, pts[k, 2] + s * vz
                        ex, ey, ez = xx - px, xy - py, xz - pz
                        u = min(vd, 1.0) * steps
                        j = min(int(u), steps - 1)
                        ang = angular_table[j] + (u - j) * (angular_table[j + 1] - angular_table[j])
                        w = alpha_w[k] * ang * np.exp(-(ex * ex + ey * ey + ez * ez) * inv2p)
                        sw += w
                        spx += w * xx
                        spy += w * xy
                        spz += w * xz
                        sdx += w * vx
                        sdy += w * vy
                        sdz += w * vz
                out_p[i, 0], out_p[i, 1], out_p[i, 2] = spx / sw, spy / sw, spz / sw
                nd = np.sqrt(sdx * sdx + sdy * sdy + sdz * sdz)
                out_d[i, 0], out_d[i, 1], out_d[i, 2] = sdx / nd, sdy / nd, sdz / nd


def mean_shift(op: OrientedPoints, cfg: MeanShiftConfig, on_iteration=None) -> OrientedPoints:
    """Opacity-weighted mean-shift of the oriented points (paper eqs. 4-5), ``cfg.iterations``
    Jacobi iterations (neighbours from the previous iteration). ``on_iteration(text)``, when
    given, hears each finished iteration (for progress displays)."""
    pts = np.ascontiguousarray(op.points, np.float64)
    dirs = np.ascontiguousarray(op.dirs, np.float64)
    lam = cfg.opacity_exponent if cfg.opacity_weighting else 0.0
    alpha_w = np.ascontiguousarray(op.opacity, np.float64) ** lam
    table = angular_kernel_table(np.radians(cfg.sigma_d_deg))
    for k in range(cfg.iterations):
        if not len(pts):
            break
        if on_iteration is not None and k:
            on_iteration(f"iteration {k + 1} of {cfg.iterations}")
        grid = PointGrid(pts, cfg.radius_mm)
        order = grid.order
        out_p, out_d = np.empty_like(pts), np.empty_like(dirs)
        _mean_shift_step(
            take_rows(pts, order),
            take_rows(dirs, order),
            alpha_w[order],  # 1-D: numpy's gather is fast here
            grid.keys,
            grid.cell_start,
            grid.col_start,
            grid.dims,
            balanced_cell_runs(grid.cell_start, 64 * numba.get_num_threads()),
            cfg.radius_mm,
            cfg.sigma_p_mm,
            table,
            out_p,
            out_d,
        )
        pts, dirs = put_rows(out_p, order), put_rows(out_d, order)
    return OrientedPoints(pts, dirs, op.opacity, op.parent)


def mean_shift_reference(op: OrientedPoints, cfg: MeanShiftConfig) -> OrientedPoints:
    """Plain numpy all-pairs version of :func:`mean_shift`, for tests on small sets."""
    pts, dirs = op.points.astype(np.float64), op.dirs.astype(np.float64)
    alpha = op.opacity.astype(np.float64)
    lam = cfg.opacity_exponent if cfg.opacity_weighting else 0.0
    sp, sd = cfg.sigma_p_mm, np.radians(cfg.sigma_d_deg)
    for _ in range(cfg.iterations):
        new_p, new_d = np.empty_like(pts), np.empty_like(dirs)
        for i in range(len(pts)):
            p, d = pts[i], dirs[i]
            v = dirs.copy()
            vd = v @ d
            v[vd < 0] *= -1
            vd = np.abs(vd)
            near = (np.linalg.norm(pts - p, axis=1) <= cfg.radius_mm) & (vd >= 1e-3)
            near[i] = False
            s = -((pts - p) @ d) / np.where(vd > 0, vd, 1)
            x = pts + s[:, None] * v
            theta = np.arccos(np.clip(vd, 0, 1))
            w = alpha**lam * np.exp(-np.sum((x - p) ** 2, 1) / (2 * sp**2) - theta**2 / (2 * sd**2))
            w = np.where(near, w, 0.0)
            w0 = alpha[i] ** lam
            new_p[i] = (w0 * p + (w[:, None] * x).sum(0)) / (w0 + w.sum())
            dd = w0 * d + (w[:, None] * v).sum(0)
            new_d[i] = dd / np.linalg.norm(dd)
        pts, dirs = new_p, new_d
    return OrientedPoints(pts, dirs, op.opacity, op.parent)
