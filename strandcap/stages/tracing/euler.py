"""Stage II.2: Euler tracing with an opacity priority queue and crossing-aware suppression
(paper section 3.2, appendix "Stage II: Tracing", eqs. 6-9).

Seeds are popped by decreasing opacity. From each seed two forward-Euler paths run (along +v
and -v): predict p~ = p + s v, gather the alive points within tau_r of p~ whose direction is
within tau_a of v, stop if there are none, else move to their opacity-weighted mean position
and direction (eq. 8). After each accepted segment, alive points inside the cylinder of radius
r_c around it are removed when near-parallel (< tau_sim); crossing candidates are kept when a
short look-ahead trace from them reaches L_min (eq. 9), so crossing strands survive.

The whole loop is one compiled (numba) function: no Python per Euler step.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from strandcap.core import Strands
from strandcap.geometry.point_grid import PointGrid, cell_block, cell_span
from strandcap.stages.tracing.filtering import OrientedPoints


@dataclass
class TraceConfig:
    """Tracing parameters (mm, degrees).

    Attributes:
        step_mm: Euler step (paper: 0.3 mm beard/eyebrow, 0.1 mm eyelash).
        radius_mm: tau_r, neighbour radius around the predicted point (paper gives none;
            0.25 mm: below the spacing of neighbouring strands, above needle-centre noise).
        angle_deg: tau_a, neighbours must be within this of the current direction (chosen 25;
            eyebrow preset 20, eyelash 30).
        cylinder_mm: r_c, suppression cylinder radius around an accepted segment (chosen 0.12).
        cylinder_px: where the capture's pixel footprint at the hair is known
            (``TracingConfig.footprint_mm``, which ``reconstruct`` measures), r_c is at least
            this many pixels, up to the coarse footprints' 0.12 mm (strandcap's; 0: off).
            On real output a hair's own needles spread across it (on the 512-px beard demos 14 /
            39 um from the hair, median / p90), wide enough for a second path beside the first
            outside a thin cylinder: there most hair traced twice is two paths 0.055-0.09 mm
            apart (benchmarks/HISTORY.md, forty-second session). The beard preset uses 1 px.
            On the three 512-px beard demos (0.109 mm pixels) 0.06 -> 0.109 mm cut the GT length
            traced twice from 13.5% to 8.2%, the strands from 1.25x to 1.11x the hair count and
            their length from 1.33x to 1.22x the GT's, with SC at the paper's 1 mm thresholds
            unchanged (0.9924 / 0.9926 -> 0.9924 / 0.9927), 0.006 lower at 0.5 mm (0.9444 ->
            0.9385), and F1 higher at every threshold (0.9809 -> 0.9841 at 0.5 mm); the GT
            length with a path of its own fell from 94.1% to 92.3%. The stage-I-like grooms
            have no footprint, so their figures stand. On the brow demo (also 0.109 mm pixels)
            the same cost SC 0.011 at 0.5 mm (0.957 -> 0.946), so brows and lashes keep 0
            (benchmarks/HISTORY.md, forty-third session).
        parallel_deg: tau_sim, below this a candidate in the cylinder is redundant (chosen 20).
        min_crossing_mm: L_min, a crossing candidate survives if its look-ahead reaches this.
        min_strand_mm: traced strands shorter than this are dropped.
        max_steps: cap on Euler steps per direction (a loop guard).
        crossing_aware: the paper's suppression; False removes everything in the cylinder
            (the ablation).
        opacity_weighting: opacity-weighted update (eq. 8); False weights neighbours equally.
        bridge_mm: where no alive point is left ahead, a path goes on through points that
            earlier strands consumed (the paper gathers neighbours from all of G~; only the
            seed queue loses them), for at most this far in all per direction; a bridged
            stretch is kept only if alive support follows. A strand that runs beside another
            for a while thus stays one strand instead of breaking where its neighbour's
            cylinder emptied the field (synthetic eyebrow SC at 0.5 mm: 0.896 without, 0.910
            with 10 mm, all else equal; benchmarks/HISTORY.md). Most of that gain was paths
            running along a strand traced already (see ``retrace_mm``, which now stops them):
            with it, bridging adds 0.001 SC to the stage-I-like eyebrow. 0 stops at the first
            empty set.
        lateral_sigma_mm: weight neighbours by exp(-d_perp^2 / 2 sigma^2) of their distance
            across the path as well as by opacity, so a path stays on its hair rather than
            drifting to the mean of hairs packed closer than tau_r (eyebrow hairs: median
            0.15 mm to the next). 0 gives eq. 8's plain opacity weights.
        angular_sigma_deg: also weight neighbours by exp(-theta^2 / 2 sigma^2) of the angle
            theta between their direction and the path's, so where two hairs cross at less
            than tau_a the path keeps to the one it is on instead of their blend. 0: off.
        max_shift_mm: a step whose neighbour mean lies farther than this across the path from
            the predicted point (eq. 6) ends the path instead, as an empty set does (strandcap's;
            0: off). Where the path's own hair has a gap in stage I or ends, the only support
            ahead within tau_r is a neighbouring hair, and stepping across onto it joins two
            hairs in one strand; stopping leaves two clean ends for TipLink to join across the
            gap. The eyebrow preset uses 0.1 mm, about 1.5 hair widths (stage-I-like needle
            centres scatter by 0.02 mm, neighbouring brow hairs lie 0.15 mm apart): with its 25
            deg cone and 3 mm TipLink, SC rose on the stage-I-like eyebrow and on the eyebrow
            demo's real stage I output alike (see ``TRACE_PRESETS``). The other regions leave
            it off. On the stage-I-like beards 0.15 mm gained a little (dense beard 0.941 /
            0.986 / 0.987 -> 0.946 / 0.987 / 0.988, long beard with 33,500 hairs 0.928 -> 0.932
            at 1 mm), but on the one real beard at a fine footprint (the beard demo at 512 px,
            0.11 mm pixels) it cost SC 0.948 / 0.991 / 0.992 -> 0.943 / 0.990 / 0.990; on the
            eyelash and stubble it changed nothing or cost 0.002 (benchmarks/HISTORY.md,
            fifteenth session).
        retrace_mm: a bridged step (see ``bridge_mm``) that lands within this of the path of
            the strand that consumed the points it follows, across that path, ends the path
            instead: the path is tracing a hair that strand traced already, not its own hair
            beside it. Without it a path seeded on points that an earlier strand's cylinder left
            (stage I's needles scatter across a hair by about a pixel, more than r_c) bridged
            along that strand for up to ``bridge_mm``: on the eyebrow demo's stage I output 30%
            of the hair length lay within 0.03 mm of another strand (GT: 3%) and the groom held
            1.68x the GT hair length (strandcap's, 2026-12-18). 0.03 mm: a third of the spacing
            of neighbouring brow hairs, twice the scatter of a traced path. 0: off.
        direction_inertia: beta in [0, 1] (1 never turns): each step's new direction is the normalised blend
            (1 - beta) u + beta v of the neighbours' consensus u (eq. 8) and the path's
            direction v, a low-pass of about 1 / (1 - beta) steps along the path (strandcap's;
            hair bends smoothly, while stage I's axes scatter by several degrees from needle to
            needle). The eyebrow preset uses 0.5: on the eyebrow demo's real stage I output SC
            0.671 / 0.797 / 0.937 -> 0.690 / 0.811 / 0.944 at 0.1 / 0.2 / 0.5 mm (0.3: 0.680 /
            0.801 / 0.943, 0.7: 0.687 / 0.807 / 0.945); over the five stage-I-like brow grooms
            of ``bench_tracing.py subjects`` the mean SC rose by 0.003 / 0.003 / 0.002, at 0.5 mm
            on every groom, F1 unchanged; with stage I's noisier axes (``CALIBRATED``, three
            grooms) by 0.016 / 0.011 / 0.003. On the eyelash (four grooms) it was mixed and on
            the beards it changed nothing or cost up to 0.0014 (benchmarks/HISTORY.md,
            twenty-third session). 0: off (eq. 8's direction).
    """

    step_mm: float = 0.3
    radius_mm: float = 0.25
    angle_deg: float = 25.0
    cylinder_mm: float = 0.12
    cylinder_px: float = 0.0
    parallel_deg: float = 20.0
    min_crossing_mm: float = 1.0
    min_strand_mm: float = 0.6
    max_steps: int = 2000
    crossing_aware: bool = True
    opacity_weighting: bool = True
    bridge_mm: float = 10.0
    lateral_sigma_mm: float = 0.0
    angular_sigma_deg: float = 0.0
    max_shift_mm: float = 0.0
    retrace_mm: float = 0.03
    direction_inertia: float = 0.0


#: Region presets (eyelashes are finer: 0.1 mm steps, paper appendix).
#: Angular weighting (``angular_sigma_deg``) 6 deg everywhere: on the stage-I-like grooms
#: (bench_tracing) it raised the eyebrow's SC from 0.660 / 0.767 / 0.925 to 0.708 / 0.806 / 0.942,
#: the dense beard's from 0.866 / 0.967 / 0.970 to 0.877 / 0.970 / 0.973 and the eyelash's from
#: 0.925 to 0.929 at 0.1 mm; where a path lost its hair, it had most often gone on along a hair
#: crossing it at 10-30 deg, inside tau_a (benchmarks/HISTORY.md).
TRACE_PRESETS = {
    # dense brows: neighbouring strands lie ~0.1 mm apart, so a thinner suppression cylinder;
    # tau_a 20 deg: brow hairs cross at 20-25 deg, and with junction clean-up in stitching the
    # narrower cone gained SC on the stage-I-like eyebrow (0.729 / 0.824 / 0.954 -> 0.743 / 0.834 /
    # 0.958) and on the eyebrow demo's real stage I output (0.643 / 0.772 / 0.949 -> 0.655 /
    # 0.784 / 0.950, with 7.2 m of hair instead of 8.0 m); 15 and 18 deg lost on the demo.
    # With the step shift limit (fifteenth session) 25 deg again, and TipLink over 3 mm: paths
    # now end at a hair's gaps instead of crossing onto a neighbour, and the wider cone and gap
    # join the pieces. Stage-I-like eyebrow SC 0.747 / 0.837 / 0.959 -> 0.785 / 0.860 / 0.965;
    # the eyebrow demo's stage I output 0.646 / 0.776 / 0.942 -> 0.662 / 0.785 / 0.946 with
    # 628 strands instead of 805 (GT 524). The shift limit alone cost that demo SC 0.005 at
    # 0.5 mm (benchmarks/HISTORY.md, fifteenth session).
    # 20 deg again since stitching's exact overlap test and the root fix in the synthetic grooms
    # (twenty-first session): stage-I-like eyebrow SC 0.824 / 0.894 / 0.972 -> 0.829 / 0.898 /
    # 0.975; real stage I output, 25 -> 20 deg: the 1024-px brow 0.798 / 0.868 / 0.963 -> 0.806 /
    # 0.873 / 0.964, the 512-px demo brow 0.641 / 0.763 / 0.935 -> 0.648 / 0.766 / 0.935, the
    # demo's new groom 0.661 / 0.789 / 0.940 -> 0.671 / 0.797 / 0.937 (F1 higher on all four).
    # Direction inertia 0.5 (twenty-third session; see ``TraceConfig.direction_inertia``).
    "eyebrow": TraceConfig(
        radius_mm=0.2,
        angle_deg=20.0,
        cylinder_mm=0.06,
        lateral_sigma_mm=0.05,
        angular_sigma_deg=6.0,
        max_shift_mm=0.1,
        direction_inertia=0.5,
    ),
    # beards and mustaches as fine as the brows (radius 0.2, cylinder 0.06 against 0.3 and
    # 0.12 before 2026-12-18): the wider cylinder consumed a parallel neighbour's Gaussians as
    # redundant, so converging hairs were traced once. On the stage-I-like dense beard SC 0.915
    # / 0.980 / 0.982 -> 0.941 / 0.986 / 0.987 with 1.02x the hair's length (cylinder 0.04:
    # 0.943 / 0.986 / 0.988 with 1.09x; radius 0.15 or 0.25 lost), long beard (5,000) 0.852 /
    # 0.933 / 0.940 -> 0.881 / 0.944 / 0.951, mustache 0.867 / 0.988 / 0.989 -> 0.908 / 0.992 /
    # 0.993 with 0.80 strands per hair instead of 0.67. Stubble keeps the default (mixed, +-0.002).
    # at least a pixel where the footprint is known (``cylinder_px``; forty-third session)
    "beard": TraceConfig(
        radius_mm=0.2, cylinder_mm=0.06, cylinder_px=1.0, lateral_sigma_mm=0.05, angular_sigma_deg=6.0
    ),
    "mustache": TraceConfig(radius_mm=0.2, cylinder_mm=0.06, lateral_sigma_mm=0.05, angular_sigma_deg=6.0),
    "stubble": TraceConfig(min_strand_mm=0.4, lateral_sigma_mm=0.05, angular_sigma_deg=6.0),
    # eyelash tau_a 30 deg with stitching's narrower junction ball, wider swap and 35 deg links
    # (``STITCH_PRESETS``; figures in benchmarks/HISTORY.md, thirtieth session). Traces down to
    # 0.25 mm kept (was 0.4): TipLink joins the short pieces by a lash's gaps, and stitching's
    # isolated-strand test drops the floaters. Twelve stage-I-like lash grooms: SC +0.0032 /
    # +0.0026 / +0.0017, ahead on 12 / 12 / 11, F1 higher at every threshold; eight calibrated to
    # stage I: SC +0.0014 / +0.0011 / +0.0004, F1 -0.0008 at 0.1 mm (thirty-second session).
    # Lateral weighting 0.05 mm as for the other regions, since the synthetic lashes no longer
    # grow through the eyeballs (thirty-sixth session): all of a lid's lashes now fan out from
    # its front, closer together, where the path drifted to the mean of neighbouring lashes.
    # Twelve stage-I-like lash grooms SC +0.0095 / +0.0055 / +0.0013 (ahead 12 / 12 / 10), eight
    # calibrated to stage I +0.0074 / +0.0049 / +0.0008 (8 / 8 / 6), the first real stage I lash
    # output (a 150-lash patch, 0.065 mm pixels) +0.014 / +0.007 / +0.001; 0.03 mm gained as much.
    "eyelash": TraceConfig(
        step_mm=0.1,
        radius_mm=0.12,
        angle_deg=30.0,
        cylinder_mm=0.06,
        min_crossing_mm=0.5,
        min_strand_mm=0.25,
        lateral_sigma_mm=0.05,
        angular_sigma_deg=6.0,
    ),
}


# Kernels take the point field as one tuple F = (pts, dirs, alpha, order, cell_start, keys,
# col_start, origin, cell, dims) (a sparse PointGrid) and the parameters as P = (step, radius, cos_a,
# weighted, r_c, cos_sim, min_len, crossing_aware, lateral, 1 / angular sigma^2, max_shift,
# direction inertia), so every helper shares one signature.


@numba.njit(cache=True)
def _neighbours_mean(qx, qy, qz, vx, vy, vz, F, P, alive, any_point):
    """Opacity-weighted mean position/direction of alive points (every point when
    ``any_point``) within tau_r of q whose direction is within tau_a of v (eq. 8); count 0 if
    there are none."""
    pts, dirs, alpha, order, start, keys, col_start, origin, cell, dims = F
    radius, cos_a, weighted, lateral, inv_a2 = P[1], P[2], P[3], P[8], P[9]
    r2 = radius * radius
    inv_2s2 = 0.5 / (lateral * lateral) if lateral > 0 else 0.0
    sw = mx = my = mz = dx = dy = dz = 0.0
    count = 0
    a0, a1, b0, b1, c0, c1 = cell_block(qx, qy, qz, origin, cell, dims)
    for a in range(a0, a1):
        for b in range(b0, b1):
            q0, q1 = cell_span(keys, start, col_start, dims, a, b, c0, c1)
            for q in range(q0, q1):
                k = order[q]
                if not (any_point or alive[k]):
                    continue
                ex, ey, ez = pts[k, 0] - qx, pts[k, 1] - qy, pts[k, 2] - qz
                if ex * ex + ey * ey + ez * ez > r2:
                    continue
                ux, uy, uz = dirs[k, 0], dirs[k, 1], dirs[k, 2]
                cs = ux * vx + uy * vy + uz * vz
                if cs < 0:
                    ux, uy, uz, cs = -ux, -uy, -uz, -cs
                if cs < cos_a:
                    continue
                w = alpha[k] if weighted else 1.0
                if inv_2s2 > 0:  # favour the hair the path is on over its neighbours
                    along = ex * vx + ey * vy + ez * vz
                    w *= np.exp(-(ex * ex + ey * ey + ez * ez - along * along) * inv_2s2)
                if inv_a2 > 0:  # favour the hair's own direction over a hair crossing it
                    w *= np.exp(-(1.0 - cs) * inv_a2)  # 1 - cos t = t^2 / 2 + O(t^4)
                sw += w
                mx += w * pts[k, 0]
                my += w * pts[k, 1]
                mz += w * pts[k, 2]
                dx += w * ux
                dy += w * uy
                dz += w * uz
                count += 1
    if count == 0:
        return 0, qx, qy, qz, vx, vy, vz
    nd = np.sqrt(dx * dx + dy * dy + dz * dz)
    return count, mx / sw, my / sw, mz / sw, dx / nd, dy / nd, dz / nd


@numba.njit(cache=True)
def _euler_step(px, py, pz, vx, vy, vz, F, P, alive, any_point=False):
    """One forward-Euler step (eqs. 6-8): ``(ok, new point, new direction)``; not ok when the
    neighbour set is empty or the step makes no progress."""
    step = P[0]
    qx, qy, qz = px + step * vx, py + step * vy, pz + step * vz
    cnt, nx, ny, nz, ux, uy, uz = _neighbours_mean(qx, qy, qz, vx, vy, vz, F, P, alive, any_point)
    if cnt == 0:
        return False, px, py, pz, vx, vy, vz
    if ux * vx + uy * vy + uz * vz < 0:
        ux, uy, uz = -ux, -uy, -uz
    beta = P[11]
    if beta > 0:  # keep part of the path's own direction: hair bends smoothly
        keep = 1.0 - beta
        ux, uy, uz = keep * ux + beta * vx, keep * uy + beta * vy, keep * uz + beta * vz
        nu = np.sqrt(ux * ux + uy * uy + uz * uz)
        ux, uy, uz = ux / nu, uy / nu, uz / nu
    # the mean fell back onto p: stop rather than loop in place
    if (nx - px) ** 2 + (ny - py) ** 2 + (nz - pz) ** 2 < (0.05 * step) ** 2:
        return False, px, py, pz, vx, vy, vz
    max_shift = P[10]
    if max_shift > 0:
        # the support ahead lies off the path's line: another hair (the own hair has a gap
        # or ends here), so stop cleanly instead of stepping across onto it
        ex, ey, ez = nx - qx, ny - qy, nz - qz
        along = ex * vx + ey * vy + ez * vz
        if ex * ex + ey * ey + ez * ez - along * along > max_shift * max_shift:
            return False, px, py, pz, vx, vy, vz
    return True, nx, ny, nz, ux, uy, uz


@numba.njit(cache=True)
def _pseudo_length(k, F, P, alive, max_steps):
    """Length a look-ahead trace from point k reaches (both directions, nothing removed)."""
    pts, dirs = F[0], F[1]
    total = 0.0
    for sgn in (1.0, -1.0):
        px, py, pz = pts[k, 0], pts[k, 1], pts[k, 2]
        vx, vy, vz = sgn * dirs[k, 0], sgn * dirs[k, 1], sgn * dirs[k, 2]
        for _ in range(max_steps):
            ok, nx, ny, nz, vx, vy, vz = _euler_step(px, py, pz, vx, vy, vz, F, P, alive)
            if not ok:
                break
            total += np.sqrt((nx - px) ** 2 + (ny - py) ** 2 + (nz - pz) ** 2)
            px, py, pz = nx, ny, nz
            if total >= P[6]:
                return total
    return total


@numba.njit(cache=True)
def _suppress(ax, ay, az, bx, by, bz, vx, vy, vz, F, P, alive, look_steps, owner, owner_at, strand_id):
    """Crossing-aware suppression around the accepted segment a-b (eq. 9), direction v. Each
    point it removes records the strand that removed it (``owner``), its closest point on a-b
    and v (``owner_at[k] = (x, y, z, vx, vy, vz)``)."""
    pts, dirs, _, order, start, keys, col_start, origin, cell, dims = F
    r_c, cos_sim, min_len, crossing_aware = P[4], P[5], P[6], P[7]
    r2 = r_c * r_c
    abx, aby, abz = bx - ax, by - ay, bz - az
    den = abx * abx + aby * aby + abz * abz
    i0 = max(int((min(ax, bx) - r_c - origin[0]) / cell), 0)
    i1 = min(int((max(ax, bx) + r_c - origin[0]) / cell), dims[0] - 1)
    j0 = max(int((min(ay, by) - r_c - origin[1]) / cell), 0)
    j1 = min(int((max(ay, by) + r_c - origin[1]) / cell), dims[1] - 1)
    k0 = max(int((min(az, bz) - r_c - origin[2]) / cell), 0)
    k1 = min(int((max(az, bz) + r_c - origin[2]) / cell), dims[2] - 1)
    for a in range(i0, i1 + 1):
        for b in range(j0, j1 + 1):
            q0, q1 = cell_span(keys, start, col_start, dims, a, b, k0, k1)
            for q in range(q0, q1):
                k = order[q]
                if not alive[k]:
                    continue
                qx, qy, qz = pts[k, 0] - ax, pts[k, 1] - ay, pts[k, 2] - az
                t = 0.0
                if den > 0:
                    t = min(max((qx * abx + qy * aby + qz * abz) / den, 0.0), 1.0)
                ex, ey, ez = qx - t * abx, qy - t * aby, qz - t * abz
                if ex * ex + ey * ey + ez * ez > r2:
                    continue
                alive[k] = False  # redundant parallel support (or everything, the ablation)
                owner[k] = strand_id
                owner_at[k, 0], owner_at[k, 1], owner_at[k, 2] = ax + t * abx, ay + t * aby, az + t * abz
                owner_at[k, 3], owner_at[k, 4], owner_at[k, 5] = vx, vy, vz
                cs = abs(dirs[k, 0] * vx + dirs[k, 1] * vy + dirs[k, 2] * vz)
                if crossing_aware and cs < cos_sim:
                    # a crossing candidate survives if its look-ahead reaches L_min
                    if _pseudo_length(k, F, P, alive, look_steps) >= min_len:
                        alive[k] = True


@numba.njit(cache=True)
def _retraces(px, py, pz, vx, vy, vz, F, P, alive, owner, owner_at, strand_id, retrace):
    """Whether p lies within ``retrace`` (across v) of the path of another strand running
    within tau_a of v there, as seen from the points it consumed within tau_r of p whose
    directions are within tau_a of v."""
    pts, dirs, _, order, start, keys, col_start, origin, cell, dims = F
    radius, cos_a = P[1], P[2]
    r2, t2 = radius * radius, retrace * retrace
    a0, a1, b0, b1, c0, c1 = cell_block(px, py, pz, origin, cell, dims)
    for a in range(a0, a1):
        for b in range(b0, b1):
            q0, q1 = cell_span(keys, start, col_start, dims, a, b, c0, c1)
            for q in range(q0, q1):
                k = order[q]
                if alive[k] or owner[k] < 0 or owner[k] == strand_id:
                    continue
                ex, ey, ez = pts[k, 0] - px, pts[k, 1] - py, pts[k, 2] - pz
                if ex * ex + ey * ey + ez * ez > r2:
                    continue
                if abs(dirs[k, 0] * vx + dirs[k, 1] * vy + dirs[k, 2] * vz) < cos_a:
                    continue
                if abs(owner_at[k, 3] * vx + owner_at[k, 4] * vy + owner_at[k, 5] * vz) < cos_a:
                    continue  # that strand crosses this path here
                ox, oy, oz = owner_at[k, 0] - px, owner_at[k, 1] - py, owner_at[k, 2] - pz
                along = ox * vx + oy * vy + oz * vz
                if ox * ox + oy * oy + oz * oz - along * along < t2:
                    return True
    return False


@numba.njit(cache=True)
def _trace_all(F, P, seeds, max_steps, min_strand, bridge_steps, retrace):
    pts, dirs = F[0], F[1]
    m = pts.shape[0]
    alive = np.ones(m, np.bool_)
    # the strand that consumed each point (-1: alive, or a seed), and where and which way that
    # strand ran past it (float32: the long beard traces ~20M points)
    owner = np.full(m, -1, np.int32)
    owner_at = np.zeros((m, 6), np.float32)
    look_steps = int(np.ceil(P[6] / P[0])) + 1
    out = np.empty((max(1024, m), 3))
    offsets = np.zeros(m + 1, np.int64)
    n_strands = 0
    n_out = 0
    paths = np.empty((2, max_steps + 1, 3))
    nv = np.zeros(2, np.int64)
    for seed in seeds:  # the opacity priority queue
        if not alive[seed]:
            continue
        alive[seed] = False
        length = 0.0
        for side in range(2):  # bidirectional: along +v, then -v
            sgn = 1.0 - 2.0 * side
            px, py, pz = pts[seed, 0], pts[seed, 1], pts[seed, 2]
            vx, vy, vz = sgn * dirs[seed, 0], sgn * dirs[seed, 1], sgn * dirs[seed, 2]
            paths[side, 0, 0], paths[side, 0, 1], paths[side, 0, 2] = px, py, pz
            n = 1
            n_kept, kept_length, bridged = 1, length, 0
            for _ in range(max_steps):
                ok, nx, ny, nz, ux, uy, uz = _euler_step(px, py, pz, vx, vy, vz, F, P, alive)
                on_bridge = not ok
                if not ok and bridged < bridge_steps:
                    # no alive support: go on through points other strands consumed, kept only
                    # if alive support follows (the strand crosses a stretch it shares)
                    ok, nx, ny, nz, ux, uy, uz = _euler_step(px, py, pz, vx, vy, vz, F, P, alive, True)
                    bridged += 1
                    if ok and retrace > 0:
                        # on the path of the strand that consumed these points: its hair, traced
                        mine = (owner, owner_at, seed, retrace)
                        ok = not _retraces(nx, ny, nz, ux, uy, uz, F, P, alive, *mine)
                if not ok:
                    break
                _suppress(px, py, pz, nx, ny, nz, ux, uy, uz, F, P, alive, look_steps, owner, owner_at, seed)
                length += np.sqrt((nx - px) ** 2 + (ny - py) ** 2 + (nz - pz) ** 2)
                px, py, pz, vx, vy, vz = nx, ny, nz, ux, uy, uz
                paths[side, n, 0], paths[side, n, 1], paths[side, n, 2] = px, py, pz
                n += 1
                if not on_bridge:
                    n_kept, kept_length = n, length
            nv[side] = n_kept  # a trailing bridge that found no alive support is dropped
            length = kept_length
        total = nv[0] + nv[1] - 1
        if total < 2 or length < min_strand:
            continue
        if n_out + total > out.shape[0]:
            grown = np.empty((2 * out.shape[0] + total, 3))
            grown[:n_out] = out[:n_out]
            out = grown
        for i in range(nv[1] - 1, 0, -1):  # the backward path reversed, without the seed
            out[n_out] = paths[1, i]
            n_out += 1
        for i in range(nv[0]):
            out[n_out] = paths[0, i]
            n_out += 1
        n_strands += 1
        offsets[n_strands] = n_out
    return out[:n_out].copy(), offsets[: n_strands + 1].copy()


def trace(op: OrientedPoints, cfg: TraceConfig | None = None) -> Strands:
    """Trace strands through the oriented points (ungrounded; point order arbitrary)."""
    cfg = cfg or TraceConfig()
    pts = np.ascontiguousarray(op.points, np.float64)
    dirs = np.ascontiguousarray(op.dirs, np.float64)
    alpha = np.ascontiguousarray(op.opacity, np.float64)
    grid = PointGrid(pts, max(cfg.radius_mm, cfg.cylinder_mm))
    seeds = np.argsort(-alpha, kind="stable")  # the opacity priority queue
    field = (pts, dirs, alpha, *grid.arrays())
    params = (
        float(cfg.step_mm),
        float(cfg.radius_mm),
        float(np.cos(np.radians(cfg.angle_deg))),
        bool(cfg.opacity_weighting),
        float(cfg.cylinder_mm),
        float(np.cos(np.radians(cfg.parallel_deg))),
        float(cfg.min_crossing_mm),
        bool(cfg.crossing_aware),
        float(cfg.lateral_sigma_mm),
        1.0 / np.radians(cfg.angular_sigma_deg) ** 2 if cfg.angular_sigma_deg > 0 else 0.0,
        float(cfg.max_shift_mm),
        float(cfg.direction_inertia),
    )
    bridge_steps = int(np.floor(cfg.bridge_mm / cfg.step_mm + 1e-9)) if cfg.bridge_mm > 0 else 0
    out, offsets = _trace_all(
        field,
        params,
        seeds,
        int(cfg.max_steps),
        float(cfg.min_strand_mm),
        bridge_steps,
        float(cfg.retrace_mm),
    )
    return Strands(out, offsets)
