"""Hair-hair contact for the procedural grooms: hairs lie on each other instead of in each other.

Without it every hair that curls onto the skin ends on one zero-thickness sheet 0.15 mm above
it (the skin push-out), where hundreds of long beard hairs cross at zero distance and run
along each other closer than their own width (the long beard's ground truth was 8.2% stacked
within 0.03 mm). Real hairs pile up: a hair laid later lies on top of those beneath it.

Growth advances every strand by one segment per step (``strandcap.synth.grooms.grow``); after
the skin push-out, :func:`settle_step` takes each strand's new segment in strand order and
lifts its end along the skin normal until the segment keeps ``r_i + r_j`` (the two hairs'
radii) from every segment already laid by other strands, then lays it. Lifting a point that
is below the other hair carries it over the other hair, so crossings stay crossings, with the
later hair on top.

The segments laid so far are bucketed in a hash grid of linked lists (cells a little longer
than a segment plus two radii, so the 3^3 cells around a segment's midpoint hold every
segment that can touch it). :func:`settle_step_reference` is the plain loop the kernel is
tested against.
"""

from __future__ import annotations

import numba
import numpy as np

#: hash-table slots (a power of two); collisions between cells only add candidates
TABLE_BITS = 22
#: lift passes per segment: a lift can bring the segment near a further hair
PASSES = 4
#: smallest segment parameter a lift is divided by: contacts nearer the laid end lift less
S_MIN = 0.5


class LaidSegments:
    """The segments laid so far, bucketed by their midpoint's cell.

    Args:
        capacity: most segments that will be laid.
        cell: cell width, mm: at least the longest segment plus twice the largest radius.
    """

    def __init__(self, capacity: int, cell: float):
        self.a = np.empty((capacity, 3))
        self.b = np.empty((capacity, 3))
        self.radius = np.empty(capacity)
        self.strand = np.empty(capacity, np.int64)
        self.next = np.empty(capacity, np.int64)
        self.head = np.full(1 << TABLE_BITS, -1, np.int64)
        self.count = np.zeros(1, np.int64)
        self.cell = float(cell)

    def arrays(self):
        return self.a, self.b, self.radius, self.strand, self.next, self.head, self.count, self.cell


@numba.njit(cache=True, inline="always")
def _slot(cx, cy, cz, mask):
    return ((cx * 73856093) ^ (cy * 19349663) ^ (cz * 83492791)) & mask


@numba.njit(cache=True, inline="always")
def _closest_params(p0, p1, q0, q1):
    """Parameters ``(s, t)`` of the closest points of segments p0-p1 and q0-q1 (Ericson 5.1.9)."""
    d1x, d1y, d1z = p1[0] - p0[0], p1[1] - p0[1], p1[2] - p0[2]
    d2x, d2y, d2z = q1[0] - q0[0], q1[1] - q0[1], q1[2] - q0[2]
    rx, ry, rz = p0[0] - q0[0], p0[1] - q0[1], p0[2] - q0[2]
    a = d1x * d1x + d1y * d1y + d1z * d1z
    e = d2x * d2x + d2y * d2y + d2z * d2z
    f = d2x * rx + d2y * ry + d2z * rz
    eps = 1e-12
    if a <= eps and e <= eps:
        return 0.0, 0.0
    if a <= eps:
        return 0.0, min(max(f / e, 0.0), 1.0)
    c = d1x * rx + d1y * ry + d1z * rz
    if e <= eps:
        return min(max(-c / a, 0.0), 1.0), 0.0
    b = d1x * d2x + d1y * d2y + d1z * d2z
    denom = a * e - b * b
    s = min(max((b * f - c * e) / denom, 0.0), 1.0) if denom > eps else 0.0
    t = (b * s + f) / e
    if t < 0.0:
        t = 0.0
        s = min(max(-c / a, 0.0), 1.0)
    elif t > 1.0:
        t = 1.0
        s = min(max((b - c) / a, 0.0), 1.0)
    return s, t


@numba.njit(cache=True, inline="always")
def _lift_needed(a, b, q0, q1, r, fallback, out):
    """How far to move ``b`` for segment a-b to clear q0-q1 by ``r`` (0 if it does), and along
    which unit vector (written to ``out``): away from the other hair's closest point, across
    the segment and never toward the skin (``fallback``, the lift direction of
    :func:`_lift_direction`, gives the skin's side); along ``fallback`` where the two touch too
    closely for a direction."""
    s, t = _closest_params(a, b, q0, q1)
    dx = a[0] + s * (b[0] - a[0]) - (q0[0] + t * (q1[0] - q0[0]))
    dy = a[1] + s * (b[1] - a[1]) - (q0[1] + t * (q1[1] - q0[1]))
    dz = a[2] + s * (b[2] - a[2]) - (q0[2] + t * (q1[2] - q0[2]))
    dist2 = dx * dx + dy * dy + dz * dz
    if dist2 >= r * r:
        return 0.0
    dist = np.sqrt(dist2)
    out[0], out[1], out[2] = fallback[0], fallback[1], fallback[2]
    if dist > 0.25 * r:
        ux, uy, uz = dx / dist, dy / dist, dz / dist
        down = ux * fallback[0] + uy * fallback[1] + uz * fallback[2]
        if down < 0.0:  # drop the part toward the skin
            ux, uy, uz = ux - down * fallback[0], uy - down * fallback[1], uz - down * fallback[2]
        # and the part along the segment itself, which would only stretch it
        tx, ty, tz = b[0] - a[0], b[1] - a[1], b[2] - a[2]
        tt = tx * tx + ty * ty + tz * tz
        if tt > 1e-24:
            along = (ux * tx + uy * ty + uz * tz) / tt
            ux, uy, uz = ux - along * tx, uy - along * ty, uz - along * tz
        un = np.sqrt(ux * ux + uy * uy + uz * uz)
        if un > 0.3:
            out[0], out[1], out[2] = ux / un, uy / un, uz / un
    up = dx * out[0] + dy * out[1] + dz * out[2]
    lateral2 = max(dist2 - up * up, 0.0)
    # the closest point must reach sqrt(r^2 - lateral^2) along ``out`` from the other hair; it
    # moves by s times b's move (a is laid), so b moves that over s (the caller caps a pass's
    # move at a radius sum; capping here would make ties that the candidates' order breaks)
    x = np.sqrt(max(r * r - lateral2, 0.0)) - up
    return x / max(s, S_MIN)


@numba.njit(cache=True, inline="always")
def _lift_direction(a, b, normal):
    """The skin normal without its part along segment a-b, unit: a lift that moves the hair
    sideways off its own line (a lash grows nearly along the normal). Where the two are nearly
    parallel, any unit vector perpendicular to the segment."""
    tx, ty, tz = b[0] - a[0], b[1] - a[1], b[2] - a[2]
    tn = np.sqrt(tx * tx + ty * ty + tz * tz)
    out = np.empty(3)
    if tn < 1e-12:
        out[0], out[1], out[2] = normal[0], normal[1], normal[2]
        return out
    tx, ty, tz = tx / tn, ty / tn, tz / tn
    dot = normal[0] * tx + normal[1] * ty + normal[2] * tz
    ux, uy, uz = normal[0] - dot * tx, normal[1] - dot * ty, normal[2] - dot * tz
    un = np.sqrt(ux * ux + uy * uy + uz * uz)
    if un < 0.2:
        # any perpendicular: cross the segment with the axis it is least along
        if abs(tx) < 0.6:
            ux, uy, uz = 0.0, tz, -ty
        else:
            ux, uy, uz = -tz, 0.0, tx
        un = np.sqrt(ux * ux + uy * uy + uz * uz)
    out[0], out[1], out[2] = ux / un, uy / un, uz / un
    return out


@numba.njit(cache=True)
def _settle(prev, new, normals, radius, active, seg_a, seg_b, seg_r, seg_sid, nxt, head, count, cell, passes):
    mask = head.shape[0] - 1
    u = np.empty(3)
    way = np.empty(3)
    for i in range(prev.shape[0]):
        if not active[i]:
            continue
        a = prev[i]
        b = new[i].copy()
        nrm = _lift_direction(a, b, normals[i])
        for _ in range(passes):
            mx, my, mz = 0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1]), 0.5 * (a[2] + b[2])
            cx, cy, cz = int(np.floor(mx / cell)), int(np.floor(my / cell)), int(np.floor(mz / cell))
            lift = 0.0
            for ox in range(-1, 2):
                for oy in range(-1, 2):
                    for oz in range(-1, 2):
                        j = head[_slot(cx + ox, cy + oy, cz + oz, mask)]
                        while j >= 0:
                            if seg_sid[j] != i:
                                x = _lift_needed(a, b, seg_a[j], seg_b[j], radius[i] + seg_r[j], nrm, u)
                                if x > lift:
                                    lift = x
                                    way[:] = u
                            j = nxt[j]
            if lift <= 1e-9:
                break
            lift = min(lift, 2.0 * radius[i])
            for c in range(3):
                b[c] += lift * way[c]
        new[i] = b
        k = count[0]
        seg_a[k] = a
        seg_b[k] = b
        seg_r[k] = radius[i]
        seg_sid[k] = i
        mx, my, mz = 0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1]), 0.5 * (a[2] + b[2])
        h = _slot(int(np.floor(mx / cell)), int(np.floor(my / cell)), int(np.floor(mz / cell)), mask)
        nxt[k] = head[h]
        head[h] = k
        count[0] = k + 1


def settle_step(
    laid: LaidSegments,
    prev: np.ndarray,  # [N, 3] each strand's last laid point, mm
    new: np.ndarray,  # [N, 3] its next point (lifted in place), mm
    normals: np.ndarray,  # [N, 3] skin normal at the closest skin point to ``new``
    radius: np.ndarray,  # [N] hair radius of the new segment, mm
    active: np.ndarray,  # [N] bool: strands still growing
    passes: int = PASSES,
) -> None:
    """Lift each active strand's new point (in strand order) until its segment clears every
    segment laid by other strands by the two radii, then lay it. The lift is along the skin
    normal's part perpendicular to the new segment (:func:`_lift_direction`). Compiled; see the module."""
    n_active = int(np.count_nonzero(active))
    if int(laid.count[0]) + n_active > len(laid.a):
        raise ValueError("more segments laid than the LaidSegments capacity")
    a, b, r, sid, nxt, head, count, cell = laid.arrays()
    _settle(
        np.ascontiguousarray(prev, np.float64),
        new,
        np.ascontiguousarray(normals, np.float64),
        np.ascontiguousarray(radius, np.float64),
        np.ascontiguousarray(active, np.bool_),
        a,
        b,
        r,
        sid,
        nxt,
        head,
        count,
        cell,
        passes,
    )


def settle_step_reference(
    laid_a: list,
    laid_b: list,
    laid_r: list,
    laid_sid: list,
    prev: np.ndarray,
    new: np.ndarray,
    normals: np.ndarray,
    radius: np.ndarray,
    active: np.ndarray,
    passes: int = PASSES,
) -> None:
    """Plain version of :func:`settle_step`: every laid segment is a candidate (lists of
    ``(3,)`` arrays / floats / ints, appended to), with the same lift rule."""
    for i in range(len(prev)):
        if not active[i]:
            continue
        a, b = prev[i].astype(np.float64), new[i].astype(np.float64).copy()
        nrm = _lift_direction.py_func(a, b, normals[i].astype(np.float64))
        for _ in range(passes):
            lift, way, u = 0.0, np.zeros(3), np.empty(3)
            for q0, q1, rj, j in zip(laid_a, laid_b, laid_r, laid_sid, strict=True):
                if j == i:
                    continue
                x = float(_lift_needed.py_func(a, b, q0, q1, radius[i] + rj, nrm, u))
                if x > lift:
                    lift, way = x, u.copy()
            if lift <= 1e-9:
                break
            b = b + min(lift, 2.0 * radius[i]) * way
        new[i] = b
        laid_a.append(a)
        laid_b.append(b.copy())
        laid_r.append(float(radius[i]))
        laid_sid.append(i)
