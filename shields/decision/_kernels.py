"""numba kernels of the decision block, each beside a plain-numpy twin in :mod:`._reference`.

:func:`sweep` is the volume check of Fig. 4. A square of half side ``h`` (the hull plus a
lateral margin), centred on the vehicle's position ``p`` and perpendicular to the unit motion
direction ``u``, is slid along ``u`` from 0 to the visibility bound ``a``. The square is sampled
on a lateral lattice spaced at most half a cell (so no cell crossing the square is stepped over)
and the slide in steps of ``step``; a first hit between two steps is refined by bisection.

The cells the square already overlaps at the start (the footprint, slide 0) are in the way only
if the motion approaches them: if ``u`` has a positive component toward the cell's point nearest
to the vehicle's centre ``p``, the cell is met at slide 0 (distance 0); otherwise (the motion leaves
it or runs along it, or ``p`` lies inside it) it does not count. So a vehicle that drifted into the
margin of a wall (or whose estimate lies inside an occupied cell) can always back away or slide
along it, but cannot push further into an obstacle that is already under its square: with 1 m
cells the square (0.86 m) overlaps a neighbouring cell whenever the centre is within 0.43 m of its
face, and such a cell is exactly the one a sideways push hits first.

Cells outside the grid take the class ``outside``. No ``fastmath``: distances are ``inf`` when
nothing is hit.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from safeteleop_gym import occupancy_grid

FREE = int(occupancy_grid.FREE)
UNKNOWN = int(occupancy_grid.UNKNOWN)
OCCUPIED = int(occupancy_grid.OCCUPIED)

BISECTIONS = 6
"""Bisection steps refining a first hit: the distance error is at most ``step / 2**BISECTIONS``."""

APPROACH_EPS = 1e-9
"""Cell units: a footprint cell is approached when ``u`` nears it by more than this (rounding)."""


@numba.njit(cache=True)
def lateral_axes(ux, uy, uz):
    """Two unit vectors ``e1``, ``e2`` completing the unit ``u`` to a right-handed frame.

    ``e1`` is horizontal (``u x z``, normalised) unless ``u`` is (nearly) vertical, then ``x``.
    """
    hn = math.sqrt(ux * ux + uy * uy)
    if hn > 1e-6:
        e1x, e1y, e1z = uy / hn, -ux / hn, 0.0
    else:
        e1x, e1y, e1z = 1.0, 0.0, 0.0
    # e2 = e1 x u
    e2x = e1y * uz - e1z * uy
    e2y = e1z * ux - e1x * uz
    e2z = e1x * uy - e1y * ux
    n2 = math.sqrt(e2x * e2x + e2y * e2y + e2z * e2z)
    return e1x, e1y, e1z, e2x / n2, e2y / n2, e2z / n2


@numba.njit(cache=True)
def lattice(half_side, resolution):
    """Lateral sample offsets: ``n`` evenly spaced values over ``[-h, h]``, spacing <= res / 2."""
    if half_side <= 0.0:
        return np.zeros(1)
    n = int(math.ceil(2.0 * half_side / (0.5 * resolution))) + 1
    out = np.empty(n)
    for i in range(n):
        out[i] = -half_side + 2.0 * half_side * i / (n - 1)
    return out


@numba.njit(cache=True)
def cell_key(i, j, k):
    """A unique int64 for cell (i, j, k), |i|, |j|, |k| < 2**20 (cells beyond the grid included)."""
    return ((i + 1048576) * 2097152 + (j + 1048576)) * 2097152 + (k + 1048576)


@numba.njit(cache=True)
def samples(p, origin, res, e1, e2, offs):
    """Lattice points of the square at slide 0, in cell units: ``(p + a e1 + b e2 - origin) / res``."""
    n = offs.shape[0]
    q = np.empty((n * n, 3))
    inv = 1.0 / res
    m = 0
    for a in offs:
        for b in offs:
            for c in range(3):
                q[m, c] = (p[c] + a * e1[c] + b * e2[c] - origin[c]) * inv
            m += 1
    return q


@numba.njit(cache=True)
def _hits_at(data, outside, q, du, s, excluded, n_excluded):
    """Whether the square at slide ``s`` meets an occupied / an unknown cell outside the footprint.

    ``q`` are the lattice points at slide 0 and ``du`` the direction, both in cell units; the
    first ``n_excluded`` keys of ``excluded`` are the footprint's cells.
    """
    nx, ny, nz = data.shape
    hit_occ = False
    hit_unk = False
    for m in range(q.shape[0]):
        i = int(math.floor(q[m, 0] + s * du[0]))
        j = int(math.floor(q[m, 1] + s * du[1]))
        k = int(math.floor(q[m, 2] + s * du[2]))
        if 0 <= i < nx and 0 <= j < ny and 0 <= k < nz:
            c = data[i, j, k]
        else:
            c = outside
        if c == FREE:
            continue
        key = cell_key(i, j, k)
        skip = False
        for e in range(n_excluded):
            if excluded[e] == key:
                skip = True
                break
        if skip:
            continue
        if c == OCCUPIED:
            hit_occ = True
        else:
            hit_unk = True
        if hit_occ and hit_unk:
            return True, True
    return hit_occ, hit_unk


@numba.njit(cache=True)
def approaches(pc, du, i, j, k):
    """Whether motion along ``du`` from ``pc`` (cell units) nears cell (i, j, k)'s nearest point."""
    w0 = min(max(pc[0], i), i + 1.0) - pc[0]
    w1 = min(max(pc[1], j), j + 1.0) - pc[1]
    w2 = min(max(pc[2], k), k + 1.0) - pc[2]
    return du[0] * w0 + du[1] * w1 + du[2] * w2 > APPROACH_EPS


@numba.njit(cache=True)
def _footprint(data, outside, q, pc, du, excluded):
    """Sort the non-free cells under the square at slide 0 (see the module docstring).

    Records the keys of those the motion does not approach in ``excluded``; returns their count
    and whether an approached one is occupied / unknown (met at slide 0).
    """
    nx, ny, nz = data.shape
    n = 0
    occ0 = False
    unk0 = False
    for m in range(q.shape[0]):
        i = int(math.floor(q[m, 0]))
        j = int(math.floor(q[m, 1]))
        k = int(math.floor(q[m, 2]))
        c = data[i, j, k] if (0 <= i < nx and 0 <= j < ny and 0 <= k < nz) else outside
        if c == FREE:
            continue
        if approaches(pc, du, i, j, k):
            if c == OCCUPIED:
                occ0 = True
            else:
                unk0 = True
        else:
            excluded[n] = cell_key(i, j, k)
            n += 1
    return n, occ0, unk0


@numba.njit(cache=True)
def _refine(data, outside, q, du, excluded, n_excluded, lo, hi, occupied):
    """Bisect ``(lo, hi]`` (no hit at ``lo``, a hit at ``hi``) for the first hit; returns the lower end."""
    for _ in range(BISECTIONS):
        mid = 0.5 * (lo + hi)
        ho, hu = _hits_at(data, outside, q, du, mid, excluded, n_excluded)
        hit = ho if occupied else hu
        if hit:
            hi = mid
        else:
            lo = mid
    return lo


@numba.njit(cache=True)
def sweep(data, origin, res, outside, p, u, half_side, length, step):
    """Volume check (Fig. 4): distances to the first occupied and the first unknown cell.

    Parameters
    ----------
    data : int8 array (nx, ny, nz)
        Cell classes FREE (-1), UNKNOWN (0), OCCUPIED (1).
    origin : float64 array (3,)
        World coordinates of the min corner of cell (0, 0, 0), m.
    res : float
        Cell edge, m.
    outside : int
        Class of cells beyond the grid.
    p : float64 array (3,)
        Vehicle position, m.
    u : float64 array (3,)
        Unit motion direction.
    half_side : float
        Half the side ``b`` of the square, m.
    length : float
        Visibility bound ``a``: how far the square slides, m.
    step : float
        Slide step, m (> 0).

    Returns
    -------
    (float, float)
        Slide distance at which the square first meets an occupied cell, and an unknown cell, m;
        ``inf`` when none is met within ``length``.
    """
    e1x, e1y, e1z, e2x, e2y, e2z = lateral_axes(u[0], u[1], u[2])
    e1 = np.array([e1x, e1y, e1z])
    e2 = np.array([e2x, e2y, e2z])
    q = samples(p, origin, res, e1, e2, lattice(half_side, res))
    inv = 1.0 / res
    du = np.array([u[0] * inv, u[1] * inv, u[2] * inv])
    excluded = np.empty(q.shape[0], dtype=np.int64)
    pc = np.array([(p[0] - origin[0]) * inv, (p[1] - origin[1]) * inv, (p[2] - origin[2]) * inv])
    n_ex, occ0, unk0 = _footprint(data, outside, q, pc, du, excluded)
    d_occ = 0.0 if occ0 else math.inf
    d_unk = 0.0 if unk0 else math.inf
    if occ0 and unk0:
        return d_occ, d_unk
    n = int(math.ceil(length / step))
    s_prev = 0.0
    for m in range(1, n + 1):
        s = min(m * step, length)
        ho, hu = _hits_at(data, outside, q, du, s, excluded, n_ex)
        if ho and d_occ == math.inf:
            d_occ = _refine(data, outside, q, du, excluded, n_ex, s_prev, s, True)
        if hu and d_unk == math.inf:
            d_unk = _refine(data, outside, q, du, excluded, n_ex, s_prev, s, False)
        if d_occ < math.inf and d_unk < math.inf:
            break
        s_prev = s
    return d_occ, d_unk


# --------------------------------------------------------------------------- swept hull


@numba.njit(cache=True)
def _slab(p, u, lo, hi):
    """Entry and exit parameters of the ray ``p + t u`` through the box ``[lo, hi]`` (``t0 > t1``: misses)."""
    t0 = -math.inf
    t1 = math.inf
    for c in range(3):
        if u[c] != 0.0:
            inv = 1.0 / u[c]
            a = (lo[c] - p[c]) * inv
            b = (hi[c] - p[c]) * inv
            if a > b:
                a, b = b, a
            t0 = max(t0, a)
            t1 = min(t1, b)
        elif p[c] < lo[c] or p[c] > hi[c]:
            return math.inf, -math.inf
    return t0, t1


@numba.njit(cache=True)
def box_distance(x, lo, hi):
    """Distance from point ``x`` to the box ``[lo, hi]`` (0 inside), m."""
    d2 = 0.0
    for c in range(3):
        e = max(lo[c] - x[c], 0.0, x[c] - hi[c])
        d2 += e * e
    return math.sqrt(d2)


@numba.njit(cache=True)
def closest_approach(p, u, t_lo, t_hi, lo, hi):
    """``min over t in [t_lo, t_hi]`` of the distance from ``p + t u`` to the box ``[lo, hi]``, m.

    Exact: the squared distance is a convex piecewise quadratic in ``t`` whose pieces end where a
    coordinate crosses a face plane; each piece's minimum is its vertex clamped to the piece.
    """
    ts = np.empty(8)
    n = 0
    ts[n] = t_lo
    n += 1
    for c in range(3):
        if u[c] != 0.0:
            for b in (lo[c], hi[c]):
                t = (b - p[c]) / u[c]
                if t_lo < t < t_hi:
                    ts[n] = t
                    n += 1
    ts[n] = t_hi
    n += 1
    ts[:n].sort()
    x = np.empty(3)
    best = math.inf
    for m in range(n - 1):
        a = ts[m]
        b = ts[m + 1]
        mid = 0.5 * (a + b)
        # On this piece each axis is below, within or above its slab throughout: f^2 = sum (q + r t)^2.
        qr = 0.0
        rr = 0.0
        for c in range(3):
            xc = p[c] + mid * u[c]
            if xc < lo[c]:
                q, r = p[c] - lo[c], u[c]
            elif xc > hi[c]:
                q, r = p[c] - hi[c], u[c]
            else:
                continue
            qr += q * r
            rr += r * r
        t = a if rr == 0.0 else min(max(-qr / rr, a), b)
        for c in range(3):
            x[c] = p[c] + t * u[c]
        best = min(best, box_distance(x, lo, hi))
    return best


@numba.njit(cache=True)
def sweep_hull(data, origin, res, outside, p, u, radius, length):
    """Volume check against cell boxes: the hull (a ball of ``radius``) swept along ``u`` for ``length``.

    A non-free cell is met at the first slide ``s`` at which the ball centred on ``p + s u``
    reaches the cell's box grown by ``radius`` on every side (the ray ``p + s u`` enters it). The
    grown box holds the ball's true reach (a box with rounded edges) and exceeds it only at the
    cell's edges and corners, by at most ``radius (sqrt(3) - 1)``: a wall alongside is seen exactly
    where it is, never a cell's width nearer. The distance reported is ``s + radius``, measured
    from the vehicle's centre like :func:`sweep`'s (the square's slide to a face ahead is the
    ball's slide plus its radius), so the classifier's thresholds mean the same; cells are visited
    up to ``s = length - radius``.

    Cells the ball already touches at ``s = 0`` count as in :func:`sweep`: met at 0 if the motion
    approaches them, ignored otherwise. Those ignored set the clearance the vehicle already has,
    ``c`` (the distance from ``p`` to the nearest of them, the cell holding ``p`` aside, which
    says nothing of where the surface is): a cell met later counts only if the
    motion brings the centre nearer to it than ``c`` (:func:`closest_approach`), so a vehicle inside
    the margin of a wall may slide along the wall's next cells, not only its first. Only the cells
    in the bounding box of the swept ball are visited. Same arguments and result as :func:`sweep`
    (``radius`` replaces ``half_side``; no slide step: the distances are exact).
    """
    reach = length - radius
    inv = 1.0 / res
    nx, ny, nz = data.shape
    lo_i = np.empty(3, dtype=np.int64)
    hi_i = np.empty(3, dtype=np.int64)
    for c in range(3):
        e = p[c] + reach * u[c]
        a = min(p[c], e) - radius
        b = max(p[c], e) + radius
        lo_i[c] = int(math.floor((a - origin[c]) * inv))
        hi_i[c] = int(math.floor((b - origin[c]) * inv))
    pc = np.array([(p[0] - origin[0]) * inv, (p[1] - origin[1]) * inv, (p[2] - origin[2]) * inv])
    du = np.array([u[0] * inv, u[1] * inv, u[2] * inv])
    lo = np.empty(3)
    hi = np.empty(3)
    cell_lo = np.empty(3)
    cell_hi = np.empty(3)
    # Pass 1: the clearance held now, from the cells touched at the start that the motion leaves.
    clearance = math.inf
    for i in range(lo_i[0], hi_i[0] + 1):
        for j in range(lo_i[1], hi_i[1] + 1):
            for k in range(lo_i[2], hi_i[2] + 1):
                inside = 0 <= i < nx and 0 <= j < ny and 0 <= k < nz
                cls = data[i, j, k] if inside else outside
                if cls == FREE:
                    continue
                cell_lo[0] = origin[0] + i * res
                cell_lo[1] = origin[1] + j * res
                cell_lo[2] = origin[2] + k * res
                for c in range(3):
                    cell_hi[c] = cell_lo[c] + res
                d = box_distance(p, cell_lo, cell_hi)
                if 0.0 < d <= radius and not approaches(pc, du, i, j, k):
                    clearance = min(clearance, d)
    d_occ = math.inf
    d_unk = math.inf
    for i in range(lo_i[0], hi_i[0] + 1):
        for j in range(lo_i[1], hi_i[1] + 1):
            for k in range(lo_i[2], hi_i[2] + 1):
                if 0 <= i < nx and 0 <= j < ny and 0 <= k < nz:
                    cls = data[i, j, k]
                else:
                    cls = outside
                if cls == FREE:
                    continue
                best = d_occ if cls == OCCUPIED else d_unk
                if best == 0.0:
                    continue
                cell_lo[0] = origin[0] + i * res
                cell_lo[1] = origin[1] + j * res
                cell_lo[2] = origin[2] + k * res
                for c in range(3):
                    cell_hi[c] = cell_lo[c] + res
                    lo[c] = cell_lo[c] - radius
                    hi[c] = cell_hi[c] + radius
                t0, t1 = _slab(p, u, lo, hi)
                if t0 > t1 or t1 < 0.0 or t0 > reach:
                    continue
                if t0 <= 0.0:  # touched at the start: only if the motion approaches the cell
                    if not approaches(pc, du, i, j, k):
                        continue
                    t0 = 0.0
                else:
                    if clearance < math.inf:
                        t_end = min(t1, reach)
                        if closest_approach(p, u, t0, t_end, cell_lo, cell_hi) >= clearance:
                            continue  # no nearer than what the vehicle already slides along
                    t0 += radius
                if t0 < best:
                    if cls == OCCUPIED:
                        d_occ = t0
                    else:
                        d_unk = t0
    return d_occ, d_unk


# --------------------------------------------------------------------------- one step of the block

# Fields of ``decide_square``'s parameter vector (``DecisionBlock._square_params``).
DP_HALF_SIDE = 0
DP_VISIBILITY = 1
DP_TH = 2
DP_COVER = 3
DP_TAU = 4
DP_MAX_YAW_RATE = 5
DP_EVASIVE_SPEED = 6
DP_REST_SPEED = 7
DP_HULL = 8
DP_MARGIN = 9
DP_SLOW_HORIZON = 10
DP_DV = 11
DP_TOP_SPEED = 12
DP_MIN_SPEED = 13
DP_MIN_HORIZONTAL = 14
DP_MAX_SPEED = 15
DP_MAX_VERTICAL_SPEED = 16
DP_SIZE = 17

_NONE, _SLOW, _STOP, _EVASIVE = 0, 1, 2, 3


@numba.njit(cache=True)
def _pmin(a, b):
    """Python's ``min(a, b)``: ``a`` unless ``b < a``."""
    return b if b < a else a


@numba.njit(cache=True)
def _pmax(a, b):
    """Python's ``max(a, b)``: ``a`` unless ``b > a``."""
    return b if b > a else a


@numba.njit(cache=True)
def _obstacle(d_occ, d_unk, th):
    """``VolumeHit.obstacle``: the occupied distance, or the unknown one within ``th``."""
    return _pmin(d_occ, d_unk if d_unk <= th else math.inf)


@numba.njit(cache=True)
def _braking(distances, dv, v):
    """``StoppingModel.distance`` for ``v >= 0`` on the table; NaN beyond it (the caller falls back)."""
    x = v / dv
    i = int(x)
    if i >= distances.shape[0] - 1:
        return math.nan
    return distances[i] + (distances[i + 1] - distances[i]) * (x - i)


@numba.njit(cache=True)
def _allowed(speeds, distances, fp, distance):
    """``ThreatClassifier.allowed_speed`` (``StoppingModel.max_speed`` on ``d - r - m``)."""
    if distance == math.inf:
        return math.inf
    d = distance - fp[DP_HULL] - fp[DP_MARGIN]
    if not d > 0.0:
        return 0.0
    n = distances.shape[0]
    if d >= distances[n - 1]:
        return fp[DP_TOP_SPEED]
    lo, hi = 0, n  # bisect.bisect_right
    while lo < hi:
        mid = (lo + hi) // 2
        if d < distances[mid]:
            hi = mid
        else:
            lo = mid + 1
    i = lo
    d0, d1 = distances[i - 1], distances[i]
    v0, v1 = speeds[i - 1], speeds[i]
    v = v0 + (v1 - v0) * (d - d0) / (d1 - d0) if d1 > d0 else v0
    return _pmax(0.0, v - 1e-9)


@numba.njit(cache=True)
def _sweep_along(data, origin, res, outside, p, ux, uy, uz, fp, step):
    u = np.empty(3)
    u[0], u[1], u[2] = ux, uy, uz
    return sweep(data, origin, res, outside, p, u, fp[DP_HALF_SIDE], fp[DP_VISIBILITY], step)


@numba.njit(cache=True)
def _governed(data, origin, res, outside, p, fp, step, speeds, distances, vx, vy, vz):
    """``arbitrate``'s ``governed``: ``v`` capped by ``v_allow`` of the obstacle along itself."""
    n = math.sqrt(vx * vx + vy * vy + vz * vz)
    if n <= fp[DP_MIN_SPEED]:
        return 0.0, 0.0, 0.0
    ux, uy, uz = vx / n, vy / n, vz / n
    d_occ, d_unk = _sweep_along(data, origin, res, outside, p, ux, uy, uz, fp, step)
    s = _pmin(n, _allowed(speeds, distances, fp, _obstacle(d_occ, d_unk, fp[DP_TH])))
    return ux * s, uy * s, uz * s


@numba.njit(cache=True)
def _f32(x):
    """``x`` rounded to the nearest float32 (``ActionScales.float32_rounded`` of one value)."""
    return float(np.float32(x))


@numba.njit(cache=True)
def _clip1(x):
    return 1.0 if x > 1.0 else -1.0 if x < -1.0 else x


_T27 = 134217729.0  # 2**27 + 1: Veltkamp's split of a double into two halves
_DBL_MIN = 2.2250738585072014e-308


@numba.njit(cache=True)
def _hypot_scaled(a, b, largest):
    _, e = math.frexp(largest)
    scale = math.ldexp(1.0, -e)
    csum, f1, f2, f3 = 1.0, 0.0, 0.0, 0.0
    for x in (a * scale, b * scale):
        t = x * _T27
        hi = t - (t - x)
        lo = x - hi
        y = hi * hi
        old = csum
        csum += y
        f1 += (old - csum) + y
        y = 2.0 * hi * lo
        old = csum
        csum += y
        f2 += (old - csum) + y
        f3 += lo * lo
    h = math.sqrt(csum - 1.0 + (f1 + f2 + f3))
    t = h * _T27
    hi = t - (t - h)
    lo = h - hi
    y = -hi * hi
    old = csum
    csum += y
    f1 += (old - csum) + y
    y = -2.0 * hi * lo
    old = csum
    csum += y
    f2 += (old - csum) + y
    y = -lo * lo
    old = csum
    csum += y
    f3 += (old - csum) + y
    y = csum - 1.0 + (f1 + f2 + f3)
    return (h + y / (2.0 * h)) / scale


@numba.njit(cache=True)
def hypot(a, b):
    """``math.hypot(a, b)`` as CPython 3.8-3.11 computes it (not the C library's ``hypot``, which
    differs in the last bit on ~0.6 % of pairs): the squares summed exactly in pieces, then one
    correction of the square root. :func:`hypot_is_python`'s check guards its use."""
    a, b = abs(a), abs(b)
    if a == math.inf or b == math.inf:
        return math.inf
    if a != a or b != b:
        return math.nan
    largest = b if b > a else a
    if largest == 0.0:
        return largest
    _, e = math.frexp(largest)
    if e < -1023:
        return _DBL_MIN * _hypot_scaled(a / _DBL_MIN, b / _DBL_MIN, largest / _DBL_MIN)
    return _hypot_scaled(a, b, largest)


_HYPOT_CHECKED: list = []


def hypot_is_python() -> bool:
    """Whether :func:`hypot` equals this interpreter's ``math.hypot`` on a fixed sample of 20 000
    pairs over 1e-6..1e6 (checked once; another interpreter may compute it otherwise)."""
    if not _HYPOT_CHECKED:
        rng = np.random.default_rng(20261218)
        pairs = rng.standard_normal((20000, 2)) * 10.0 ** rng.uniform(-6.0, 6.0, (20000, 1))
        pairs[:50, 1] = 0.0
        ok = all(hypot(a, b) == math.hypot(a, b) for a, b in pairs.tolist())
        _HYPOT_CHECKED.append(ok)
    return _HYPOT_CHECKED[0]


@numba.njit(cache=True)
def decide_square(
    data,
    origin,
    res,
    outside,
    px,
    py,
    pz,
    vcx,
    vcy,
    vcz,
    yaw,
    ax,
    ay,
    az,
    ar,
    fp,
    step,
    speeds,
    distances,
    azimuth,
    half_fov,
):
    """The decision block's step (``DecisionBlock.decide``) for the square volume with no options
    (no vertical governor, slide, blocking-cell look or evasive filter) and a finite pilot action.

    The same operations in the same order as the Python of :mod:`shields.decision.block` and
    :meth:`ActionScales.pilot <safeteleop_gym.action_scales.ActionScales.pilot>` (``decide``,
    ``active_perception``, ``arbitrate``, ``ThreatClassifier``, ``finish``), its twin; ``math.hypot``
    is CPython's (:func:`hypot`). ``(px, py, pz)``: position, ``(vcx, vcy, vcz)``: current
    velocity, ``(ax, ay, az, ar)``: the pilot's action as given.

    Returns ``(ok, p, v, applied, overridden, level, level_c, level_p, ttc, distance, cell,
    active, ttc_c, ttc_p, speed_limit, yaw_error, po, pu, co, cu)``: ``ok`` False when the braking
    table does not reach the current speed (the caller then runs the Python); ``p``, ``v`` the
    position and velocity as new arrays, ``applied`` the action (float32 (4,)); ``cell`` 0 free,
    1 occupied, 2 unknown; the hits along the command (``po``, ``pu``) and the current motion.
    """
    inf = math.inf
    min_speed = fp[DP_MIN_SPEED]
    th = fp[DP_TH]
    ms, mvs, myr = fp[DP_MAX_SPEED], fp[DP_MAX_VERTICAL_SPEED], fp[DP_MAX_YAW_RATE]
    p = np.empty(3)
    p[0], p[1], p[2] = px, py, pz
    v_out = np.empty(3)
    v_out[0], v_out[1], v_out[2] = vcx, vcy, vcz
    applied = np.zeros(4, dtype=np.float32)

    # ActionScales.pilot: clipped into the box, rounded through float32, the horizontal norm capped.
    c0, c1, c2, c3 = _f32(_clip1(ax)), _f32(_clip1(ay)), _f32(_clip1(az)), _f32(_clip1(ar))
    vpx, vpy = c0 * ms, c1 * ms
    h = hypot(vpx, vpy)
    if h > ms:
        vpx, vpy = vpx * ms / h, vpy * ms / h
    vpz = c2 * mvs

    sp = math.sqrt(vpx * vpx + vpy * vpy + vpz * vpz)
    po, pu = inf, inf
    active, rate, yaw_error = False, 0.0, 0.0
    if sp > min_speed:
        ux, uy, uz = vpx / sp, vpy / sp, vpz / sp
        po, pu = _sweep_along(data, origin, res, outside, p, ux, uy, uz, fp, step)
        n_ring = azimuth.shape[0]
        if not (hypot(ux, uy) < fp[DP_MIN_HORIZONTAL] or n_ring == 0):
            azu = math.atan2(uy, ux)
            best, err = -1, inf
            for j in range(n_ring):
                e = (azu - yaw - azimuth[j] + math.pi) % (2.0 * math.pi) - math.pi
                if abs(e) < abs(err):
                    best, err = j, e
            yaw_error = err
            covered = abs(err) <= fp[DP_COVER] * half_fov[best]
            if not (covered or not pu < po):
                active, rate = True, _pmax(-myr, _pmin(myr, err / fp[DP_TAU]))
    sc = math.sqrt(vcx * vcx + vcy * vcy + vcz * vcz)
    co, cu = inf, inf
    if sc > min_speed:
        co, cu = _sweep_along(data, origin, res, outside, p, vcx / sc, vcy / sc, vcz / sc, fp, step)
    d_p = _obstacle(po, pu, th)
    d_c = _obstacle(co, cu, th)

    # arbitrate(...), evasive_distance None
    hull = fp[DP_HULL]
    if sc > fp[DP_REST_SPEED]:
        # ThreatClassifier.classify(d_c, sc)
        if not (sc > 0.0) or d_c == inf:
            level_c, k, ttc_c = _NONE, 1.0, inf
        else:
            ttc_c = d_c / sc
            braking = _braking(distances, fp[DP_DV], sc)
            if math.isnan(braking):
                return (
                    False, p, v_out, applied, False, 0, 0, 0, 0.0, 0.0, 0, False, 0.0, 0.0, 0.0, 0.0,
                    po, pu, co, cu,
                )  # fmt: skip
            if d_c < hull + braking:
                level_c, k = _EVASIVE, 0.0
            else:
                d_stop = hull + fp[DP_MARGIN] + braking
                if d_c < d_stop:
                    level_c, k = _STOP, 0.0
                else:
                    excess = d_c - d_stop
                    band = sc * fp[DP_SLOW_HORIZON]
                    if excess < band:
                        level_c, k = _SLOW, excess / band
                    else:
                        level_c, k = _NONE, 1.0
    else:
        level_c, k, ttc_c = _NONE, 1.0, inf
    if sp > min_speed:
        allow = _allowed(speeds, distances, fp, d_p)
        ttc_p = d_p / sp
        if sp <= allow:
            level_p = _NONE
        else:
            level_p = _SLOW if allow > 0.0 else _STOP
    else:
        allow, ttc_p, level_p = inf, inf, _NONE
    level = _pmax(level_c, level_p)

    if level_c == _EVASIVE:
        es = fp[DP_EVASIVE_SPEED]
        vx, vy, vz = _governed(
            data, origin, res, outside, p, fp, step, speeds, distances,
            -vcx / sc * es, -vcy / sc * es, -vcz / sc * es,
        )  # fmt: skip
        kept = False
    elif sp <= min_speed:
        vx, vy, vz, kept = 0.0, 0.0, 0.0, True
    else:
        cut_done = False
        vx, vy, vz, kept = 0.0, 0.0, 0.0, False
        if level_c != _NONE:
            ucx, ucy, ucz = vcx / sc, vcy / sc, vcz / sc
            along = vpx * ucx + vpy * ucy + vpz * ucz
            keep = 0.0 if level_c == _STOP else k * sc
            if along > keep:
                cut = along - keep
                vx, vy, vz = _governed(
                    data, origin, res, outside, p, fp, step, speeds, distances,
                    vpx - cut * ucx, vpy - cut * ucy, vpz - cut * ucz,
                )  # fmt: skip
                cut_done = True
        if not cut_done:
            if sp <= allow:
                vx, vy, vz, kept = vpx, vpy, vpz, True
            else:
                s = _pmax(0.0, allow) / sp
                vx, vy, vz = vpx * s, vpy * s, vpz * s

    # finish(...): the outcome as an action.
    if kept:
        a0, a1, a2, a3 = c0, c1, c2, c3
    else:
        # fit_to_limits, then ActionScales.action(vx, vy, vz, 0.0) with the pilot's yaw rate
        h = hypot(vx, vy)
        scale = 1.0
        if h > ms:
            scale = ms / h
        if abs(vz) * scale > mvs:
            scale = mvs / abs(vz)
        vx, vy, vz = vx * scale, vy * scale, vz * scale
        a0, a1, a2 = vx / ms, vy / ms, vz / mvs
        a0 = _f32(_clip1(a0)) if math.isfinite(a0) else 0.0
        a1 = _f32(_clip1(a1)) if math.isfinite(a1) else 0.0
        a2 = _f32(_clip1(a2)) if math.isfinite(a2) else 0.0
        a3 = c3
    if active:
        a3 = _f32(_clip1(rate / myr))
    applied[0], applied[1], applied[2], applied[3] = a0, a1, a2, a3
    overridden = not (a0 == c0 and a1 == c1 and a2 == c2 and a3 == c3)
    if sp > min_speed:
        so, su = po, pu
    else:
        so, su = co, cu
    if so == inf and su == inf:
        cell = 0
    else:
        cell = 1 if so <= su else 2
    return (
        True, p, v_out, applied, overridden, level, level_c, level_p, _pmin(ttc_c, ttc_p),
        _pmin(so, su), cell, active, ttc_c, ttc_p, allow, yaw_error, po, pu, co, cu,
    )  # fmt: skip
