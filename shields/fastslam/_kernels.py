"""numba kernels of the FastSLAM hot path, each beside a plain-numpy twin in :mod:`.reference`.

Maps live in copy-on-write tiles (:mod:`.tile_map`): particle ``p`` owns a table
``tables[p, tile]`` of slot numbers into a shared ``pool`` of ``TILE**3`` float32 log-odds cells
(``-1``: never written, every cell unknown, log-odds 0); ``tile`` is the flat index of a tile in the
(tx, ty, tz) tile grid, and a cell is named by its tile-major :func:`cell_key`. ``refcount[slot]``
counts the tables that hold a slot; a particle writing into a tile it shares first copies it. Free
slots sit on a stack ``free_stack[:free_top[0]]``. ``seen`` (:func:`seen_table`) is a scratch set of
the cells one reading has updated, so that each cell changes at most once per reading.

Every kernel is deterministic; random numbers are drawn by the caller (``noise``, ``u0``).
No ``fastmath``: the ray traversal relies on ``inf`` for axis-parallel rays.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from safeteleop_gym.geometry import rotation_kernel

TILE_BITS = 3
TILE = 1 << TILE_BITS
TILE_MASK = TILE - 1
TILE_CELLS = TILE**3

HIT_DEPTH = 1e-4
"""The echo point lies at least ``HIT_DEPTH * resolution`` beyond the echo, so that a noise-free
reading that lands on a cell face marks the cell behind the face (the surface's own cell)."""

# Codes of one sonar reading, as the filter hands them to the kernels.
SKIP = 0
ECHO = 1
NO_ECHO = 2

# Motion-model codes.
COMMAND = 0
RANDOM_WALK = 1

# Slots of the float parameter vector ``fp`` given to :func:`filter_step`.
FP_RES = 0
FP_HIT = 1
FP_MISS = 2
FP_LO = 3
FP_HI = 4
FP_SIGMA_DIST = 5
FP_SIGMA_ALT = 6
FP_TAU = 7
FP_VEL_NOISE = 8  # 8, 9, 10
FP_POS_NOISE = 11  # 11, 12, 13
FP_RW_SIGMA = 14  # 14, 15, 16
FP_RESAMPLE = 17
FP_GROUND_Z = 18
FP_ECHO_MARGIN = 19
FP_CLEAR_COVERED = (
    20  # a miss lowers an occupied cell only if the cone covers all of it (1) or its centre (2)
)
FP_COVER_HALF_ANGLE = 21  # rad, the cone half-angle that covering is judged with
FP_DETECTION_RANGE = 22  # m: misses of cells whose centre lies farther only weakly free them (inf: off)
FP_NO_ECHO_RINGS = 23  # rings of a cone whose no-echo rays free at full weight (inf: every ring)
FP_SIZE = 24

# Slots of the integer parameter vector ``ip``.
IP_MOTION = 0
IP_MEASURE = 1
IP_START = 2
IP_CAPACITY = 3
IP_SIZE = 4

_LOG_SQRT_2PI = 0.5 * math.log(2.0 * math.pi)


# --------------------------------------------------------------------------- ray traversal


@numba.njit(cache=True, inline="always")
def cell_key(ix, iy, iz, ty, tz):
    """Tile-major key of cell (ix, iy, iz): ``tile << 9 | offset``, ``tile`` the flat index of its tile
    in a (tx, ty, tz) tile grid and ``offset`` its place in the tile. Unique per cell."""
    tile = ((ix >> TILE_BITS) * ty + (iy >> TILE_BITS)) * tz + (iz >> TILE_BITS)
    off = ((ix & TILE_MASK) << (2 * TILE_BITS)) | ((iy & TILE_MASK) << TILE_BITS) | (iz & TILE_MASK)
    return (np.int64(tile) << (3 * TILE_BITS)) | off


@numba.njit(cache=True)
def traverse(ox, oy, oz, dx, dy, dz, length, gx, gy, gz, res, nx, ny, nz, keys, t_enter):
    """Amanatides & Woo 3D DDA: the cells a ray crosses, origin cell first.

    Parameters
    ----------
    ox, oy, oz : float
        Ray origin, world frame, m.
    dx, dy, dz : float
        Ray direction (any length; the ray parameter ``t`` is in units of it, m for a unit vector).
    length : float
        Cells entered at ``t >= length`` are not visited (the origin cell always is).
    gx, gy, gz : float
        World coordinates of the min corner of cell (0, 0, 0); ``res`` the cell edge, m.
    nx, ny, nz : int
        Grid shape, multiples of ``TILE``; the traversal ends where the ray leaves the grid.
    keys : int64 array (m,)
        Output: :func:`cell_key` of the visited cells, in order.
    t_enter : float64 array (m,)
        Output: the ray parameter at which each cell is entered (0 for the origin cell).

    Returns
    -------
    count : int
        Number of cells written (0 when the origin lies outside the grid).
    t_exit : float
        Ray parameter at which the last cell is left: ``>= length`` when the ray ended inside
        the grid, less when it left the grid first.

    Notes
    -----
    Plane crossings are computed afresh from the plane index, ``((g + b * res) - o) * (1 / d)``, not
    accumulated, so the numpy reference reproduces them bit for bit; when two planes are crossed at
    the same ``t`` (a ray through an edge or corner) both axes step together, so only cells the ray
    passes through for a positive length are visited. The axis to step is chosen by nested
    comparisons (two unpredictable branches per cell, the DDA's real cost).
    """
    m = keys.shape[0]
    ty = ny >> TILE_BITS
    tz = nz >> TILE_BITS
    ix = int(math.floor((ox - gx) / res))
    iy = int(math.floor((oy - gy) / res))
    iz = int(math.floor((oz - gz) / res))
    if ix < 0 or ix >= nx or iy < 0 or iy >= ny or iz < 0 or iz >= nz:
        return 0, 0.0
    inf = np.inf
    ivx = 0.0
    ivy = 0.0
    ivz = 0.0
    sx = 0
    sy = 0
    sz = 0
    bx = 0
    by = 0
    bz = 0
    tmx = inf
    tmy = inf
    tmz = inf
    if dx != 0.0:
        ivx = 1.0 / dx
        sx = 1 if dx > 0.0 else -1
        bx = ix + 1 if dx > 0.0 else ix
        tmx = ((gx + bx * res) - ox) * ivx
    if dy != 0.0:
        ivy = 1.0 / dy
        sy = 1 if dy > 0.0 else -1
        by = iy + 1 if dy > 0.0 else iy
        tmy = ((gy + by * res) - oy) * ivy
    if dz != 0.0:
        ivz = 1.0 / dz
        sz = 1 if dz > 0.0 else -1
        bz = iz + 1 if dz > 0.0 else iz
        tmz = ((gz + bz * res) - oz) * ivz
    t = 0.0
    n = 0
    while n < m:
        keys[n] = cell_key(ix, iy, iz, ty, tz)
        t_enter[n] = t
        n += 1
        if tmx <= tmy:
            if tmx <= tmz:
                tn = tmx
                if tn >= length:
                    return n, tn
                ix += sx
                if ix < 0 or ix >= nx:
                    return n, tn
                bx += sx
                tmx = ((gx + bx * res) - ox) * ivx
                if tmy == tn:
                    iy += sy
                    if iy < 0 or iy >= ny:
                        return n, tn
                    by += sy
                    tmy = ((gy + by * res) - oy) * ivy
                if tmz == tn:
                    iz += sz
                    if iz < 0 or iz >= nz:
                        return n, tn
                    bz += sz
                    tmz = ((gz + bz * res) - oz) * ivz
            else:
                tn = tmz
                if tn >= length:
                    return n, tn
                iz += sz
                if iz < 0 or iz >= nz:
                    return n, tn
                bz += sz
                tmz = ((gz + bz * res) - oz) * ivz
        elif tmy <= tmz:
            tn = tmy
            if tn >= length:
                return n, tn
            iy += sy
            if iy < 0 or iy >= ny:
                return n, tn
            by += sy
            tmy = ((gy + by * res) - oy) * ivy
            if tmz == tn:
                iz += sz
                if iz < 0 or iz >= nz:
                    return n, tn
                bz += sz
                tmz = ((gz + bz * res) - oz) * ivz
        else:
            tn = tmz
            if tn >= length:
                return n, tn
            iz += sz
            if iz < 0 or iz >= nz:
                return n, tn
            bz += sz
            tmz = ((gz + bz * res) - oz) * ivz
        t = tn
    return n, t


def max_cells_per_ray(length: float, res: float) -> int:
    """Bound on the cells a ray of ``length`` m visits on a grid of ``res`` m cells (buffer size)."""
    return 3 * (int(math.ceil(length / res)) + 1) + 2


def max_tiles_per_ray(length: float, res: float) -> int:
    """Bound on the tiles a ray of ``length`` m visits (copy-on-write allocation headroom)."""
    return 3 * (int(math.ceil(length / (res * TILE))) + 1) + 2


_SEEN_MUL = np.int64(-7046029254386353131)  # 0x9E3779B97F4A7C15 (Fibonacci hashing), as int64


def seen_table(n_rays: int, cells_per_ray: int) -> np.ndarray:
    """The scratch set of :func:`observe_particle`: the cells one reading (one particle's cone) has
    updated, an open-addressing hash table of ``(reading id, cell key)`` rows, int64.

    A row belongs to the set of reading ``cid`` when its id is ``cid``; ids only grow, so the table is
    never cleared. Its size is a power of two at least twice the cells a cone can visit
    (``n_rays * cells_per_ray``): it is at most half full, so a probe ends. The set stays in L1 cache;
    it replaced a per-cell stamp beside each log-odds in the tile pool (which doubled the pool and cost
    a cache miss per written cell).
    """
    size = 1
    while size < 2 * n_rays * cells_per_ray:
        size *= 2
    return np.zeros((size, 2), dtype=np.int64)


# --------------------------------------------------------------------------- tile access


@numba.njit(cache=True)
def own_tile(tables, p, tile, pool, refcount, free_stack, free_top):
    """Give particle ``p`` a tile of its own at ``tile`` and return its slot.

    A tile never written is allocated zeroed (unknown); a shared tile is copied (copy on write).
    The caller guarantees a free slot is on the stack (see ``IP_CAPACITY``). This is the rare path
    of a write; :func:`observe_particle` inlines the common one (set check, add, clamp) by hand,
    since a numba call with array arguments costs reference counting on every cell.
    """
    slot = tables[p, tile]
    top = free_top[0] - 1
    free_top[0] = top
    new = free_stack[top]
    if slot < 0:
        for j in range(TILE_CELLS):
            pool[new, j] = 0.0
    else:
        for j in range(TILE_CELLS):
            pool[new, j] = pool[slot, j]
        refcount[slot] -= 1
    refcount[new] = 1
    tables[p, tile] = new
    return new


@numba.njit(cache=True)
def release_row(tables, p, refcount, free_stack, free_top):
    """Drop every tile reference of particle ``p`` (slots reaching zero go back on the stack)."""
    for t in range(tables.shape[1]):
        slot = tables[p, t]
        if slot >= 0:
            refcount[slot] -= 1
            if refcount[slot] == 0:
                free_stack[free_top[0]] = slot
                free_top[0] += 1
            tables[p, t] = -1


@numba.njit(cache=True)
def share_row(tables, dst, src, refcount):
    """Make particle ``dst``'s (empty) table a copy of ``src``'s: copies slot numbers, not cells."""
    for t in range(tables.shape[1]):
        slot = tables[src, t]
        tables[dst, t] = slot
        if slot >= 0:
            refcount[slot] += 1


@numba.njit(cache=True)
def _gather(tables, p, pool, tile_shape, lo_x, lo_y, lo_z, out, classes):
    ty = tile_shape[1]
    tz = tile_shape[2]
    nx = tile_shape[0] * TILE
    ny = ty * TILE
    nz = tz * TILE
    ax = max(lo_x, 0)
    ay = max(lo_y, 0)
    az = max(lo_z, 0)
    bx = min(lo_x + out.shape[0], nx)
    by = min(lo_y + out.shape[1], ny)
    bz = min(lo_z + out.shape[2], nz)
    out[:] = 0
    if ax >= bx or ay >= by or az >= bz:
        return
    for tx in range(ax >> TILE_BITS, ((bx - 1) >> TILE_BITS) + 1):
        x0 = max(ax, tx * TILE)
        x1 = min(bx, (tx + 1) * TILE)
        for tyi in range(ay >> TILE_BITS, ((by - 1) >> TILE_BITS) + 1):
            y0 = max(ay, tyi * TILE)
            y1 = min(by, (tyi + 1) * TILE)
            for tzi in range(az >> TILE_BITS, ((bz - 1) >> TILE_BITS) + 1):
                slot = tables[p, (tx * ty + tyi) * tz + tzi]
                if slot < 0:
                    continue
                z0 = max(az, tzi * TILE)
                z1 = min(bz, (tzi + 1) * TILE)
                for ix in range(x0, x1):
                    for iy in range(y0, y1):
                        base = ((ix & TILE_MASK) << (2 * TILE_BITS)) | ((iy & TILE_MASK) << TILE_BITS)
                        for iz in range(z0, z1):
                            v = pool[slot, base | (iz & TILE_MASK)]
                            if classes:
                                if v > 0.0:
                                    out[ix - lo_x, iy - lo_y, iz - lo_z] = 1
                                elif v < 0.0:
                                    out[ix - lo_x, iy - lo_y, iz - lo_z] = -1
                            else:
                                out[ix - lo_x, iy - lo_y, iz - lo_z] = v


@numba.njit(cache=True)
def gather_log_odds(tables, p, pool, tile_shape, lo_x, lo_y, lo_z, out):
    """Copy the log-odds of cells ``lo + [0, out.shape)`` of particle ``p`` into ``out`` (float32).

    Cells outside the map's extent read 0 (unknown). Works tile by tile, so untouched tiles cost
    one table read.
    """
    _gather(tables, p, pool, tile_shape, lo_x, lo_y, lo_z, out, False)


@numba.njit(cache=True)
def gather_classes(tables, p, pool, tile_shape, lo_x, lo_y, lo_z, out):
    """Like :func:`gather_log_odds` but writes int8 classes, the sign of the log-odds (paper eq. 6)."""
    _gather(tables, p, pool, tile_shape, lo_x, lo_y, lo_z, out, True)


@numba.njit(cache=True)
def window_classes(tables, p, pool, tile_shape, origin, res, cx, cy, cz, m):
    """The int8 classes of particle ``p``'s cube of ``2 m + 1`` cells per axis centred on the cell
    holding ``(cx, cy, cz)``, and the world position of its min corner (``FastSLAM._window``'s
    arithmetic, then :func:`gather_classes`): returns ``(classes, corner)``."""
    lo_x = math.floor((cx - origin[0]) / res) - m
    lo_y = math.floor((cy - origin[1]) / res) - m
    lo_z = math.floor((cz - origin[2]) / res) - m
    corner = np.empty(3)
    corner[0] = origin[0] + lo_x * res
    corner[1] = origin[1] + lo_y * res
    corner[2] = origin[2] + lo_z * res
    n = 2 * m + 1
    out = np.empty((n, n, n), dtype=np.int8)
    _gather(tables, p, pool, tile_shape, lo_x, lo_y, lo_z, out, True)
    return out, corner


# --------------------------------------------------------------------------- motion models


@numba.njit(cache=True)
def predict_command(pos, vel, control, dt, tau, vel_noise, pos_noise, noise):
    """Command-driven predict step: the onboard velocity loop as a first-order lag, plus noise.

    Per axis, with ``u`` the commanded velocity, ``a = exp(-dt / tau)``::

        x' = x + u dt + (v - u) tau (1 - a) + pos_noise sqrt(dt) n0
        v' = u + (v - u) a                 + vel_noise sqrt(dt) n1

    the exact solution of ``dv/dt = (u - v) / tau`` over one period, with white noise of density
    ``pos_noise`` (m/sqrt(s)) on position and ``vel_noise`` (m/s/sqrt(s)) on velocity.
    ``noise`` (N, 6) holds standard normals: columns 0-2 position, 3-5 velocity.
    """
    a = math.exp(-dt / tau)
    g = tau * (1.0 - a)
    sq = math.sqrt(dt)
    for p in range(pos.shape[0]):
        for k in range(3):
            u = control[k]
            v = vel[p, k]
            pos[p, k] = pos[p, k] + u * dt + (v - u) * g + pos_noise[k] * sq * noise[p, k]
            vel[p, k] = u + (v - u) * a + vel_noise[k] * sq * noise[p, 3 + k]


@numba.njit(cache=True)
def predict_random_walk(pos, vel, dt, sigma, noise):
    """The paper's predict step without a motion model (eq. 7-8): ``x' = x + w``, ``w ~ N(0, Q)``.

    ``Q = diag(sigma_x^2, sigma_y^2, sigma_z^2)`` per update; ``noise`` (N, 6) standard normals of
    which columns 0-2 are used. The velocity state becomes the displacement over ``dt``.
    """
    for p in range(pos.shape[0]):
        for k in range(3):
            step = sigma[k] * noise[p, k]
            pos[p, k] = pos[p, k] + step
            vel[p, k] = step / dt


# --------------------------------------------------------------------------- measurement and map


@numba.njit(cache=True)
def rotate_layout(attitude, dirs_body, offsets_body, dirs_world, offsets_world):
    """Rotate the cone rays (S, K, 3) and sonar mounting offsets (S, 3) into the world frame."""
    r = rotation_kernel(attitude[0], attitude[1], attitude[2])
    for s in range(dirs_body.shape[0]):
        for i in range(3):
            offsets_world[s, i] = (
                r[i, 0] * offsets_body[s, 0] + r[i, 1] * offsets_body[s, 1] + r[i, 2] * offsets_body[s, 2]
            )
        for k in range(dirs_body.shape[1]):
            for i in range(3):
                dirs_world[s, k, i] = (
                    r[i, 0] * dirs_body[s, k, 0] + r[i, 1] * dirs_body[s, k, 1] + r[i, 2] * dirs_body[s, k, 2]
                )


@numba.njit(cache=True)
def _gauss_log(z, d, sigma):
    e = (z - d) / sigma
    return -0.5 * e * e - math.log(sigma) - _LOG_SQRT_2PI


@numba.njit(cache=True, inline="always")
def _gap(z, near, far):
    """Distance from ``z`` to the interval ``[near, far]`` of echo distances the map allows."""
    if z < near:
        return near - z
    if z > far:
        return z - far
    return 0.0


@numba.njit(cache=True, inline="always")
def _ring(k):
    """Ring of ray ``k`` in a cone laid out by :func:`shields.fastslam.cone.cone_directions`."""
    r = 0
    while 3 * r * (r + 1) < k:
        r += 1
    return r


@numba.njit(cache=True)
def prepare_readings(sonar_range, sonar_status, attitude, max_range, codes, ranges):
    """Turn a frame's sonar readings into kernel codes; returns whether the attitude is usable.

    ``VALID`` with a range in ``[0, max_range]`` -> ``ECHO`` (a NaN range fails the test);
    ``NO_ECHO`` -> ``NO_ECHO`` at ``max_range``; anything else, or every sonar of a frame whose
    attitude is not finite -> ``SKIP``.
    """
    ok = math.isfinite(attitude[0]) and math.isfinite(attitude[1]) and math.isfinite(attitude[2])
    for s in range(codes.shape[0]):
        r = sonar_range[s]
        st = sonar_status[s]
        ranges[s] = max_range[s]
        if not ok:
            codes[s] = SKIP
        elif st == 0 and r >= 0.0 and r <= max_range[s]:
            codes[s] = ECHO
            ranges[s] = r
        elif st == 1:
            codes[s] = NO_ECHO
        else:
            codes[s] = SKIP
    return ok


@numba.njit(cache=True)
def covers(sx, sy, sz, ax, ay, az, half_angle, limit, cx, cy, cz, radius):
    """Whether the cone from ``(sx, sy, sz)`` along unit ``a`` (half-angle ``half_angle``, rad),
    cut at ``limit`` m, holds the whole ball of ``radius`` about ``(cx, cy, cz)``.

    The ball of a cell (its half diagonal) stands for the cell: a reading is evidence of empty space
    only where the cone looked, so a cell known to hold a surface is cleared only by a cone that
    looked at all of it.
    """
    wx = cx - sx
    wy = cy - sy
    wz = cz - sz
    dist = math.sqrt(wx * wx + wy * wy + wz * wz)
    if dist <= radius or dist + radius > limit:
        return False
    c = (wx * ax + wy * ay + wz * az) / dist
    c = min(1.0, max(-1.0, c))
    return math.acos(c) + math.asin(radius / dist) <= half_angle


@numba.njit(cache=True)
def cell_center(key, ty, tz, gx, gy, gz, res):
    """World coordinates of the centre of the cell named by :func:`cell_key` ``key``."""
    tile = key >> (3 * TILE_BITS)
    off = key & (TILE_CELLS - 1)
    tzi = tile % tz
    tyi = (tile // tz) % ty
    txi = tile // (tz * ty)
    ix = txi * TILE + (off >> (2 * TILE_BITS))
    iy = tyi * TILE + ((off >> TILE_BITS) & TILE_MASK)
    iz = tzi * TILE + (off & TILE_MASK)
    return gx + (ix + 0.5) * res, gy + (iy + 0.5) * res, gz + (iz + 0.5) * res


@numba.njit(cache=True)
def observe_particle(
    p,
    pos,
    tables,
    pool,
    seen,
    refcount,
    free_stack,
    free_top,
    grid_origin,
    shape,
    res,
    dirs_w,
    offs_w,
    max_range,
    ranges,
    codes,
    altitude,
    fp,
    do_likelihood,
    key_buf,
    t_buf,
    count_buf,
    exit_buf,
    stamp,
    refuted,
):
    """One particle's measurement log-likelihood (eq. 2-4) and inverse-sensor map update.

    Every ray is traversed once; the likelihood reads the map as it was before this frame, then
    each sonar's cone is written. Returns the log-likelihood (0 when ``do_likelihood`` is false).

    Likelihood (eq. 2, per sonar). Along the rays of the cone, within ``max_range``, let ``far`` be
    the distance to the nearest known-occupied cell (log-odds > 0; ``max_range`` if none) and
    ``near`` the distance to the nearest cell not known free (occupied or unknown; ``near <= far``).
    The map allows any echo in ``[near, far]``: an unknown cell may hold the surface, a free one may
    not, and an occupied one must echo. The reading (an echo ``z``, or ``z = max_range`` for no echo)
    scores ``log N(e; 0, sigma_dist)`` with ``e`` the distance from ``z`` to that interval. On a
    fully known map ``near = far = d``, the distance to the first occupied cell, and this is eq. 2
    as written; where the map is unknown it neither rewards nor punishes a particle, so weights
    measure agreement with what the particle has mapped, not how much it has mapped.
    Altimeter (eq. 3): the altitude against the particle's height above the ground plane
    ``z = ground_z``, scored with ``sigma_alt``. The map is not consulted: a particle's own map is
    built from its own heights, so only the plane pins z absolutely, which is what the paper uses
    the altimeter for. The terms add in log space (eq. 4).

    Map update (inverse sonar model, per cone). An echo at ``z`` says the cone is empty closer than
    ``z`` and that some surface lies at ``z``, give or take ``echo_margin`` (m, ``fp[FP_ECHO_MARGIN]``):
    every cell a ray leaves before ``z - echo_margin`` is free (miss); the cell holding a ray's echo
    point ``z + max(echo_margin, HIT_DEPTH * res)`` is a candidate for the surface (a margin because
    range noise would otherwise put the echo on either side of a surface lying on a cell face, and
    mark the free side occupied half the time); cells in between are left alone. The echo is
    attributed to the candidates the map explains best, those of largest
    log-odds (already occupied beats unknown beats free); ties go to the most central ring of rays
    among them (a sonar is most sensitive on its axis), and the ``m`` cells chosen share one hit,
    ``log_odds_hit / m`` each. The other candidates are left as they are (the surface may lie in
    them, just beyond ``z``). Without the attribution the arc of a wide cone marks free cells beside
    every pillar, in front of every wall met obliquely and in mid-air wherever a tilted cone's edge
    reaches the floor; with it, a surface seen again collects the hits while arc cells get freed by
    the rays that cross them. A no-echo reading frees every cell entered
    before ``max_range``. Each cell changes at most once per reading (the set ``seen`` of
    :func:`seen_table`, with ``stamp[0]`` as the reading's id); candidates are entered first, so no
    other ray of the reading frees them.

    ``refuted`` (S, R bool): rays whose candidate does not take the echo, because an earlier pose
    rules out that the echo comes from them (:mod:`shields.fastslam.echo_history`); all False is
    the attribution above. When every candidate's ray is ruled out, the echo marks no cell (its
    free part still frees).

    With ``fp[FP_CLEAR_COVERED]`` 1 ("covered"), a miss lowers a cell of positive log-odds (one that
    holds a surface) only if the cone covers the whole cell before the free range ends (:func:`covers`,
    with the cell's half diagonal and ``fp[FP_COVER_HALF_ANGLE]``): rays grazing a pillar's cell,
    or a no-echo reading through the gap beside a door jamb, leave it occupied; with 2 ("centre"),
    only if the cone holds the cell's centre (a ball of radius 0) before the free range ends and
    within the detection range. Unknown and free cells are freed by any ray as before.

    With a finite ``fp[FP_DETECTION_RANGE]`` (``R``, m), a miss of a cell whose centre lies farther
    than ``R`` from the sonar lowers it at most to ``log_odds_miss``: beyond the range within which
    the sonar surely echoes the thinnest obstacle, a reading without an echo there is weak
    evidence, so such a cell reads free but one echo makes it occupied again (a thin pillar the
    cone's rays slipped past from afar is not held free at full weight when it is met).

    With a finite ``fp[FP_NO_ECHO_RINGS]`` (``J``), a no-echo reading is weak evidence along the
    rays of the rings beyond ``J`` (the cone's rim, where the lobe is weakest and a surface met
    obliquely returns no echo: specular loss at grazing incidence): a cell only such rays cross
    is lowered at most to ``log_odds_miss`` (it may read free, but one echo makes it occupied
    again). A cell a ray of ring ``J`` or less crosses is freed as before (rays are visited core
    first, so it is stamped by the core ray).
    """
    nx = shape[0]
    ny = shape[1]
    nz = shape[2]
    gx = grid_origin[0]
    gy = grid_origin[1]
    gz = grid_origin[2]
    px = pos[p, 0]
    py = pos[p, 1]
    pz = pos[p, 2]
    n_sonar = dirs_w.shape[0]
    n_rays = dirs_w.shape[1]
    margin = fp[FP_ECHO_MARGIN]
    eps = max(margin, HIT_DEPTH * res)  # the echo point lies eps beyond the echo
    ll = 0.0
    # Pass 1: traverse every ray of every reading and score it against the map before this frame.
    for s in range(n_sonar):
        code = codes[s]
        if code == SKIP:
            continue
        rmax = max_range[s]
        z = ranges[s]
        # An echo's rays need tracing only to the echo point: beyond it only the first cell not
        # known free matters, and only when every cell before it is free (then traced again).
        length = z + eps if code == ECHO else rmax
        sx = px + offs_w[s, 0]
        sy = py + offs_w[s, 1]
        sz = pz + offs_w[s, 2]
        near = rmax  # nearest cell along the cone that is not known free (occupied or unknown)
        far = rmax  # nearest known-occupied cell
        for _ in range(2):
            for k in range(n_rays):
                keys = key_buf[s, k]
                ts = t_buf[s, k]
                cnt, t_exit = traverse(
                    sx,
                    sy,
                    sz,
                    dirs_w[s, k, 0],
                    dirs_w[s, k, 1],
                    dirs_w[s, k, 2],
                    length,
                    gx,
                    gy,
                    gz,
                    res,
                    nx,
                    ny,
                    nz,
                    keys,
                    ts,
                )
                count_buf[s, k] = cnt
                exit_buf[s, k] = t_exit
                if do_likelihood:
                    last_tile = np.int64(-1)
                    slot = np.int32(-1)
                    for c in range(cnt):
                        t = ts[c]
                        if t >= far:
                            break
                        key = keys[c]
                        tile = key >> (3 * TILE_BITS)
                        if tile != last_tile:  # the ray's cells run through a tile at a time
                            last_tile = tile
                            slot = tables[p, tile]
                        v = pool[slot, key & (TILE_CELLS - 1)] if slot >= 0 else np.float32(0.0)
                        if v >= 0.0 and t < near:
                            near = t
                        if v > 0.0:
                            far = t
                            break
            if not (do_likelihood and code == ECHO and near >= length and length < rmax):
                break
            length = rmax  # every cell up to the echo point is free: look further for `near`
            near = rmax
            far = rmax
        if do_likelihood:
            ll += _gauss_log(_gap(z, near, far), 0.0, fp[FP_SIGMA_DIST])  # eq. 2
    if do_likelihood and not math.isnan(altitude):
        ll += _gauss_log(altitude, pz - fp[FP_GROUND_Z], fp[FP_SIGMA_ALT])  # eq. 3; the sum is eq. 4
    # Pass 2: the inverse sensor model, one cone at a time.
    cand = np.empty(n_rays, dtype=np.int64)
    cand_value = np.zeros(n_rays, dtype=np.float32)
    cand_best = np.zeros(n_rays, dtype=np.bool_)
    free_end = np.empty(n_rays, dtype=np.int64)
    hit = np.float32(fp[FP_HIT])
    miss = np.float32(fp[FP_MISS])
    lo = np.float32(fp[FP_LO])
    hi = np.float32(fp[FP_HI])
    keep = fp[FP_CLEAR_COVERED] != 0.0
    half_angle = fp[FP_COVER_HALF_ANGLE]
    detect = fp[FP_DETECTION_RANGE]
    weak = math.isfinite(detect)
    detect2 = detect * detect
    core_rings = fp[FP_NO_ECHO_RINGS]
    # The ball that stands for a cell: its half diagonal ("covered"), or its centre alone ("centre").
    ball = 0.5 * math.sqrt(3.0) * res if fp[FP_CLEAR_COVERED] == 1.0 else 0.0
    ty = ny >> TILE_BITS
    tz = nz >> TILE_BITS
    seen_mask = seen.shape[0] - 1
    for s in range(n_sonar):
        code = codes[s]
        if code == SKIP:
            continue
        end = ranges[s] + eps if code == ECHO else max_range[s]
        clear_to = min(ranges[s] - margin if code == ECHO else max_range[s], detect)
        ox = px + offs_w[s, 0]
        oy = py + offs_w[s, 1]
        oz = pz + offs_w[s, 2]
        free_to = ranges[s] - margin  # an echo frees the cells it leaves before z - margin
        stamp[0] += 1
        cid = stamp[0]
        # Echo cells first: each ray's endpoint cell is a candidate; the echo is attributed to the
        # candidates with the largest log-odds (the map's best explanation), sharing one hit.
        n_best = 0
        if code == ECHO:
            v_best = -np.inf
            for k in range(n_rays):
                cnt = count_buf[s, k]
                ts = t_buf[s, k]
                # Entry times never decrease along a ray (each axis's plane crossings are monotone in
                # the plane index, rounding included), nor do exit times, so both counts are found
                # from the far end: the first cell entered at or after `end` (none, unless retraced
                # to max_range), and the cells left by free_to (all but the last one or two).
                c_end = cnt
                while c_end > 0 and ts[c_end - 1] >= end:
                    c_end -= 1
                c_free = c_end  # cells left (t_exit) by free_to
                while c_free > 0 and (ts[c_free] if c_free < cnt else exit_buf[s, k]) > free_to:
                    c_free -= 1
                free_end[k] = c_free
                cand[k] = -1
                # Cell c_end-1 holds the echo point unless the ray left the grid before it.
                if c_end == 0:
                    continue
                t_out = ts[c_end] if c_end < cnt else exit_buf[s, k]
                if t_out < end:
                    continue
                cand[k] = c_end - 1
                key = key_buf[s, k, c_end - 1]
                slot = tables[p, key >> (3 * TILE_BITS)]
                v = pool[slot, key & (TILE_CELLS - 1)] if slot >= 0 else np.float32(0.0)
                cand_value[k] = v
            for k in range(n_rays):
                if cand[k] >= 0 and not refuted[s, k] and cand_value[k] > v_best:
                    v_best = cand_value[k]
            # Ties go to the most central ring holding the best value (a sonar's lobe is strongest on
            # its axis): otherwise an unknown wall seen head-on would share the hit with the arc
            # cells in front of it, and the tie would repeat on every reading.
            ring_best = n_rays
            for k in range(n_rays):
                if refuted[s, k]:
                    continue
                if cand[k] >= 0 and cand_value[k] == v_best and _ring(k) < ring_best:
                    ring_best = _ring(k)
            # Those candidates, each cell counted once.
            for k in range(n_rays):
                if cand[k] < 0 or cand_value[k] != v_best or _ring(k) != ring_best or refuted[s, k]:
                    cand_best[k] = False
                    continue
                key = key_buf[s, k, cand[k]]
                first = True
                for j in range(k):
                    if cand_best[j] and key_buf[s, j, cand[j]] == key:
                        first = False
                        break
                cand_best[k] = first
                if first:
                    n_best += 1
        else:
            for k in range(n_rays):
                free_end[k] = count_buf[s, k]
                cand[k] = -1
        shared_hit = np.float32(hit / n_best) if n_best > 0 else hit
        # Phases: the candidates the echo is attributed to, the other candidates (stamped only: no
        # evidence either way; after the first, so a cell two rays reach takes its hit), the misses.
        for phase in range(3):
            delta = shared_hit if phase == 0 else miss
            for k in range(n_rays):
                if phase < 2:
                    if cand[k] < 0 or cand_best[k] != (phase == 0):
                        continue
                    c_start = cand[k]
                    c_stop = c_start + 1
                else:
                    c_start = 0
                    c_stop = free_end[k]
                keys = key_buf[s, k]
                rim = phase == 2 and code == NO_ECHO and _ring(k) > core_rings
                # The tile of the last cell looked up on this ray and its slot, which is this
                # particle's own from then on (own_tile made it so, or it already was).
                last_tile = np.int64(-1)
                slot = np.int32(-1)
                for c in range(c_start, c_stop):
                    key = keys[c]
                    h = ((key * _SEEN_MUL) >> 40) & seen_mask
                    while seen[h, 0] == cid and seen[h, 1] != key:
                        h = (h + 1) & seen_mask
                    if seen[h, 0] == cid:
                        continue  # a candidate echo cell, or a cell another ray of this reading freed
                    seen[h, 0] = cid
                    seen[h, 1] = key
                    tile = key >> (3 * TILE_BITS)
                    off = key & (TILE_CELLS - 1)
                    if tile != last_tile:
                        last_tile = tile
                        slot = tables[p, tile]
                        if slot < 0 or refcount[slot] > 1:
                            slot = own_tile(tables, p, tile, pool, refcount, free_stack, free_top)
                    if phase == 1:
                        continue  # a candidate the echo is not attributed to
                    if phase == 2 and keep and pool[slot, off] > 0.0:
                        cx, cy, cz = cell_center(key, ty, tz, gx, gy, gz, res)
                        if not covers(
                            ox,
                            oy,
                            oz,
                            dirs_w[s, 0, 0],
                            dirs_w[s, 0, 1],
                            dirs_w[s, 0, 2],
                            half_angle,
                            clear_to,
                            cx,
                            cy,
                            cz,
                            ball,
                        ):
                            continue  # seen only in part: the surface may lie in the part unseen
                    v = pool[slot, off] + delta
                    if v < lo:
                        v = lo
                    elif v > hi:
                        v = hi
                    if phase == 2 and weak and v < miss:
                        cx, cy, cz = cell_center(key, ty, tz, gx, gy, gz, res)
                        if (cx - ox) ** 2 + (cy - oy) ** 2 + (cz - oz) ** 2 > detect2:
                            v = max(v, min(pool[slot, off], miss))  # seen free from afar: weakly
                    if rim:
                        v = max(v, min(pool[slot, off], miss))  # seen free by the rim alone: weakly
                    pool[slot, off] = v
    return ll


# --------------------------------------------------------------------------- weights and resampling


@numba.njit(cache=True)
def normalise_log_weights(logw):
    """Shift log-weights so their max is 0 (the max trick); return ``N_eff = (sum w)^2 / sum w^2``."""
    m = logw.max()
    s = 0.0
    s2 = 0.0
    for i in range(logw.shape[0]):
        logw[i] -= m
        w = math.exp(logw[i])
        s += w
        s2 += w * w
    return s * s / s2


@numba.njit(cache=True)
def best_particle(logw, previous):
    """Index of the largest weight (paper eq. 5); ties keep ``previous``, then the lowest index."""
    m = logw.max()
    if 0 <= previous < logw.shape[0] and logw[previous] == m:
        return previous
    return int(np.argmax(logw))


@numba.njit(cache=True)
def low_variance_indices(logw, u0):
    """Systematic (low-variance) resampling: ``idx[k]`` is the particle whose cumulative weight
    interval holds ``u0 + k / N``; ``u0`` is drawn by the caller from ``U[0, 1/N)``.

    The cumulative sum is divided by its total and its last entry forced to 1, so round-off can
    never run past the last particle.
    """
    n = logw.shape[0]
    c = np.empty(n)
    acc = 0.0
    for i in range(n):
        acc += math.exp(logw[i])
        c[i] = acc
    for i in range(n):
        c[i] /= acc
    c[n - 1] = 1.0
    idx = np.empty(n, dtype=np.int64)
    j = 0
    for k in range(n):
        u = u0 + k / n
        while c[j] <= u:
            j += 1
        idx[k] = j
    return idx


@numba.njit(cache=True)
def resample_assignment(idx):
    """In-place form of a resampling draw: ``src[i]`` is the particle slot ``i`` takes its state from.

    A particle drawn at least once keeps its own slot (``src[i] = i``); extra copies fill the slots of
    particles not drawn, in increasing order. The multiset of ``src`` equals that of ``idx``, and no
    surviving particle is overwritten, so resampling copies only the tables of the dropped.
    """
    n = idx.shape[0]
    counts = np.zeros(n, dtype=np.int64)
    for k in range(n):
        counts[idx[k]] += 1
    src = np.empty(n, dtype=np.int64)
    empty = np.empty(n, dtype=np.int64)
    n_empty = 0
    for i in range(n):
        if counts[i] > 0:
            src[i] = i
        else:
            empty[n_empty] = i
            n_empty += 1
    e = 0
    for j in range(n):
        for _ in range(counts[j] - 1):
            src[empty[e]] = j
            e += 1
    return src


@numba.njit(cache=True)
def apply_resampling(src, pos, vel, tables, refcount, free_stack, free_top):
    """Give slot ``i`` the pose, velocity and map of particle ``src[i]`` (maps by reference)."""
    for i in range(src.shape[0]):
        j = src[i]
        if j == i:
            continue
        release_row(tables, i, refcount, free_stack, free_top)
        share_row(tables, i, j, refcount)
        for k in range(3):
            pos[i, k] = pos[j, k]
            vel[i, k] = vel[j, k]


# --------------------------------------------------------------------------- one filter update


@numba.njit(cache=True)
def filter_step(
    pos,
    vel,
    logw,
    loglik,
    best,
    resampled,
    source,
    control,
    dt,
    noise,
    u0,
    tables,
    pool,
    seen,
    refcount,
    free_stack,
    free_top,
    grid_origin,
    shape,
    dirs_body,
    offs_body,
    dirs_w,
    offs_w,
    max_range,
    sonar_range,
    sonar_status,
    attitude,
    altitude,
    codes,
    ranges,
    fp,
    ip,
    key_buf,
    t_buf,
    count_buf,
    exit_buf,
    stamp,
    refuted,
):
    """One FastSLAM update: predict, weight (eq. 2-4), map update, best particle (eq. 5), resample.

    Works on particles ``ip[IP_START]`` onward; the predict step and the reading preparation run
    only when that is 0. Before each particle it checks that ``ip[IP_CAPACITY]`` free tile slots
    remain; if not it returns that particle's index so the caller can grow the pool and call again
    from there. Returns ``N`` when the update is complete. ``best[0]`` is updated; ``resampled[0]``
    is set to 1 if it resampled, and ``source[i]`` to the slot whose particle slot ``i`` now holds
    (``i`` itself when not resampled). ``altitude`` is NaN when the altimeter is not to be used.
    """
    n = pos.shape[0]
    start = ip[IP_START]
    measure = ip[IP_MEASURE] != 0
    res = fp[FP_RES]
    if start == 0:
        resampled[0] = 0
        for i in range(n):
            source[i] = i
        if ip[IP_MOTION] == COMMAND:
            predict_command(
                pos,
                vel,
                control,
                dt,
                fp[FP_TAU],
                fp[FP_VEL_NOISE : FP_VEL_NOISE + 3],
                fp[FP_POS_NOISE : FP_POS_NOISE + 3],
                noise,
            )
        else:
            predict_random_walk(pos, vel, dt, fp[FP_RW_SIGMA : FP_RW_SIGMA + 3], noise)
        if prepare_readings(sonar_range, sonar_status, attitude, max_range, codes, ranges):
            rotate_layout(attitude, dirs_body, offs_body, dirs_w, offs_w)
        else:
            altitude = np.nan
    elif not (math.isfinite(attitude[0]) and math.isfinite(attitude[1]) and math.isfinite(attitude[2])):
        altitude = np.nan
    if not measure:
        altitude = np.nan
    any_reading = not math.isnan(altitude)
    for s in range(codes.shape[0]):
        if codes[s] != SKIP:
            any_reading = True
    if not any_reading:
        return n
    for p in range(start, n):
        if free_top[0] < ip[IP_CAPACITY]:
            return p
        loglik[p] = observe_particle(
            p,
            pos,
            tables,
            pool,
            seen,
            refcount,
            free_stack,
            free_top,
            grid_origin,
            shape,
            res,
            dirs_w,
            offs_w,
            max_range,
            ranges,
            codes,
            altitude,
            fp,
            measure,
            key_buf,
            t_buf,
            count_buf,
            exit_buf,
            stamp,
            refuted,
        )
    if not measure:
        return n
    for p in range(n):
        logw[p] += loglik[p]
    n_eff = normalise_log_weights(logw)
    best[0] = best_particle(logw, best[0])
    if n_eff < fp[FP_RESAMPLE] * n:
        idx = low_variance_indices(logw, u0)
        src = resample_assignment(idx)
        apply_resampling(src, pos, vel, tables, refcount, free_stack, free_top)
        source[:] = src
        b = best[0]
        if src[b] != b:
            # Rounding starved the best particle (its weight is >= 1/N): take its first copy.
            for i in range(n):
                if src[i] == b:
                    best[0] = i
                    break
        logw[:] = 0.0
        resampled[0] = 1
    return n
