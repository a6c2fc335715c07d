"""Plain-numpy references of the kernels in :mod:`._kernels`, on dense per-particle maps.

Each function here computes what its namesake kernel computes, by a different route where one
exists (the ray traversal merges per-axis plane crossings instead of stepping a DDA; maps are
dense float32 arrays, not shared tiles; cell sets are Python sets, not a hash table). The tests
hold the two equal. Slow: for tests and for reading, not for flying.
"""

from __future__ import annotations

import math

import numpy as np

from safeteleop_gym.geometry import rotation
from shields.fastslam._kernels import (
    COMMAND,
    ECHO,
    FP_CLEAR_COVERED,
    FP_COVER_HALF_ANGLE,
    FP_DETECTION_RANGE,
    FP_ECHO_MARGIN,
    FP_GROUND_Z,
    FP_HI,
    FP_HIT,
    FP_LO,
    FP_MISS,
    FP_NO_ECHO_RINGS,
    FP_POS_NOISE,
    FP_RES,
    FP_RESAMPLE,
    FP_RW_SIGMA,
    FP_SIGMA_ALT,
    FP_SIGMA_DIST,
    FP_TAU,
    FP_VEL_NOISE,
    HIT_DEPTH,
    NO_ECHO,
    SKIP,
)

_LOG_SQRT_2PI = 0.5 * math.log(2.0 * math.pi)


def traverse(origin, direction, length, grid_origin, res, shape):
    """Cells a ray crosses (see :func:`._kernels.traverse`), from the sorted plane crossings.

    Crossing times use the kernel's formula ``((g + b * res) - o) * (1 / d)``, so both agree bit for bit.

    Returns ``(cells (k, 3) int64, t_enter (k,), t_exit)``.
    """
    o = [float(v) for v in origin]
    d = [float(v) for v in direction]
    g = [float(v) for v in grid_origin]
    n = [int(v) for v in shape]
    start = [math.floor((o[a] - g[a]) / res) for a in range(3)]
    if any(start[a] < 0 or start[a] >= n[a] for a in range(3)):
        return np.zeros((0, 3), dtype=np.int64), np.zeros(0), 0.0
    # Every plane crossing per axis (time, axis), enough of them to leave the grid.
    events = []
    for a in range(3):
        if d[a] == 0.0:
            continue
        step = 1 if d[a] > 0 else -1
        first = start[a] + 1 if step > 0 else start[a]
        planes = first + step * np.arange(n[a] + 1)
        times = ((g[a] + planes * res) - o[a]) * (1.0 / d[a])
        events.extend((float(t), a) for t in times)
    events.sort()
    times = sorted({t for t, _ in events})
    by_time: dict[float, list[int]] = {}
    for t, a in events:
        by_time.setdefault(t, []).append(a)
    cell = list(start)
    cells = [tuple(cell)]
    t_enter = [0.0]
    for t in times:
        if t >= length:
            return np.array(cells, dtype=np.int64), np.array(t_enter), t
        for a in sorted(by_time[t]):
            cell[a] += 1 if d[a] > 0 else -1
            if cell[a] < 0 or cell[a] >= n[a]:
                return np.array(cells, dtype=np.int64), np.array(t_enter), t
        cells.append(tuple(cell))
        t_enter.append(t)
    return np.array(cells, dtype=np.int64), np.array(t_enter), math.inf


def rotate(r: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``r @ v`` over the last axis of ``v``, summed left to right (as the kernel sums)."""
    v = np.asarray(v, dtype=np.float64)
    rows = [r[i, 0] * v[..., 0] + r[i, 1] * v[..., 1] + r[i, 2] * v[..., 2] for i in range(3)]
    return np.stack(rows, axis=-1)


def predict_command(pos, vel, control, dt, tau, vel_noise, pos_noise, noise):
    """First-order velocity lag plus noise (see :func:`._kernels.predict_command`); new arrays."""
    u = np.asarray(control, dtype=np.float64)[:3]
    a = math.exp(-dt / tau)
    sq = math.sqrt(dt)
    new_pos = pos + u * dt + (vel - u) * (tau * (1.0 - a)) + np.asarray(pos_noise) * sq * noise[:, :3]
    new_vel = u + (vel - u) * a + np.asarray(vel_noise) * sq * noise[:, 3:]
    return new_pos, new_vel


def predict_random_walk(pos, vel, dt, sigma, noise):
    """Eq. 7-8: ``x' = x + N(0, diag(sigma^2))``; velocity = displacement / dt; new arrays."""
    step = np.asarray(sigma) * noise[:, :3]
    return pos + step, step / dt


def gauss_log(z, d, sigma):
    """``log N(z; d, sigma^2)`` (paper eq. 2 and 3 in log space)."""
    e = (z - d) / sigma
    return -0.5 * e * e - math.log(sigma) - _LOG_SQRT_2PI


def gap(z, near, far):
    """Distance from ``z`` to ``[near, far]``."""
    return near - z if z < near else (z - far if z > far else 0.0)


def allowed_interval(values, t_enter, near, far):
    """Fold one ray's cells (map values, entry distances) into ``(near, far)``."""
    for v, t in zip(values, t_enter, strict=True):
        if t >= far:
            break
        if v >= 0 and t < near:
            near = float(t)
        if v > 0:
            far = float(t)
            break
    return near, far


def ring_of(k: int) -> int:
    """Ring of ray ``k`` of a cone: 0 the boresight, then rings of 6, 12, 18, ... rays."""
    return 0 if k == 0 else int(math.ceil((math.sqrt(9 + 12 * k) - 3) / 6 - 1e-12))


def covers(origin, axis, half_angle, limit, center, radius) -> bool:
    """Whether the cone (apex ``origin``, unit ``axis``, ``half_angle``, cut at ``limit``) holds the ball."""
    w = [float(center[i]) - float(origin[i]) for i in range(3)]
    dist = math.sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2])
    if dist <= radius or dist + radius > limit:
        return False
    c = (w[0] * axis[0] + w[1] * axis[1] + w[2] * axis[2]) / dist
    return math.acos(min(1.0, max(-1.0, c))) + math.asin(radius / dist) <= half_angle


def observe_particle(
    dense,
    position,
    grid_origin,
    res,
    dirs_w,
    offs_w,
    max_range,
    ranges,
    codes,
    altitude,
    fp,
    do_likelihood,
    refuted=None,
):
    """Log-likelihood of one frame and the inverse-sensor update, on a dense float32 map (in place).

    Same semantics as :func:`._kernels.observe_particle` (``refuted`` None: no ray refuted).
    """
    shape = dense.shape
    margin = float(fp[FP_ECHO_MARGIN])
    eps = max(margin, HIT_DEPTH * res)
    position = np.asarray(position, dtype=np.float64)
    ll = 0.0
    rays = []
    for s in range(dirs_w.shape[0]):
        if codes[s] == SKIP:
            rays.append(None)
            continue
        rmax = float(max_range[s])
        z = float(ranges[s])
        length = max(z + eps, rmax) if codes[s] == ECHO else rmax
        origin = position + offs_w[s]
        traced = [traverse(origin, ray, length, grid_origin, res, shape) for ray in dirs_w[s]]
        rays.append((z, traced))
        if do_likelihood:
            near = far = rmax
            for cells, t_enter, _ in traced:
                near, far = allowed_interval(dense[cells[:, 0], cells[:, 1], cells[:, 2]], t_enter, near, far)
            ll += gauss_log(gap(z, near, far), 0.0, fp[FP_SIGMA_DIST])
    if do_likelihood and not math.isnan(altitude):
        ll += gauss_log(altitude, float(position[2]) - fp[FP_GROUND_Z], fp[FP_SIGMA_ALT])
    hit, miss = np.float32(fp[FP_HIT]), np.float32(fp[FP_MISS])
    lo, hi = np.float32(fp[FP_LO]), np.float32(fp[FP_HI])
    detect = float(fp[FP_DETECTION_RANGE])
    weak = math.isfinite(detect)
    core_rings = float(fp[FP_NO_ECHO_RINGS])
    for s, item in enumerate(rays):
        if item is None:
            continue
        z, traced = item
        echo = codes[s] == ECHO
        end = z + eps if echo else float(max_range[s])
        by_ray: dict[int, tuple[int, int, int]] = {}  # ray -> its candidate cell
        free: set[tuple[int, int, int]] = set()
        rim: set[tuple[int, int, int]] = set()  # cells a no-echo reading's rim rays cross
        for k, (cells, t_enter, t_exit) in enumerate(traced):
            exits = np.append(t_enter[1:], t_exit)
            if echo:
                inside = t_enter < end
                if inside.any() and exits[inside][-1] >= end:  # the ray reached its echo point
                    by_ray[k] = tuple(int(v) for v in cells[inside][-1])
                free.update(tuple(int(v) for v in c) for c in cells[exits <= z - margin])
            else:
                (rim if ring_of(k) > core_rings else free).update(tuple(int(v) for v in c) for c in cells)
        free -= set(by_ray.values())
        rim -= free  # cells the rim alone crosses
        open_rays = [k for k in by_ray if refuted is None or not refuted[s][k]]
        candidates: dict[tuple[int, int, int], tuple[float, int]] = {}  # cell -> (value, ring)
        for k in open_rays:
            c, ring = by_ray[k], ring_of(k)
            candidates[c] = (float(dense[c]), min(ring, candidates.get(c, (0.0, ring))[1]))
        if fp[FP_CLEAR_COVERED] != 0.0:  # occupied cells only where the cone saw all of them (or the centre)
            cone = (
                position + offs_w[s],
                dirs_w[s][0],
                fp[FP_COVER_HALF_ANGLE],
                min(z - margin if echo else float(max_range[s]), detect),
            )
            ball = 0.5 * math.sqrt(3.0) * res if fp[FP_CLEAR_COVERED] == 1.0 else 0.0
            free, rim = (
                {
                    c
                    for c in group
                    if dense[c] <= 0.0
                    or covers(*cone, [grid_origin[i] + (c[i] + 0.5) * res for i in range(3)], ball)
                }
                for group in (free, rim)
            )
        best = []
        if candidates:
            top = max(v for v, _ in candidates.values())
            ring = min(r for v, r in candidates.values() if v == top)
            best = [c for c, (v, r) in candidates.items() if v == top and r == ring]
        share = np.float32(hit / len(best)) if best else hit
        for group, delta in ((best, share), (free, miss), (rim, miss)):
            if group:
                i = np.array(sorted(group)).T
                before = dense[i[0], i[1], i[2]]
                after = np.clip(before + delta, lo, hi)
                floor = np.maximum(after, np.minimum(before, miss))  # down to one miss at most
                if weak and delta == miss:  # cells whose centre lies beyond R
                    centres = np.asarray(grid_origin) + (i.T + 0.5) * res
                    far = np.sum((centres - (position + offs_w[s])) ** 2, axis=1) > detect * detect
                    after = np.where(far, floor, after)
                if group is rim:  # seen free by a no-echo reading's rim alone
                    after = floor
                dense[i[0], i[1], i[2]] = after
    return ll


def normalise_log_weights(logw):
    """Max-shifted log-weights and ``N_eff = 1 / sum(w_norm^2)``; returns ``(logw, n_eff)``."""
    logw = logw - logw.max()
    w = np.exp(logw)
    return logw, float(w.sum() ** 2 / (w**2).sum())


def best_particle(logw, previous):
    """Eq. 5 with ties broken towards ``previous``."""
    if 0 <= previous < len(logw) and logw[previous] == logw.max():
        return int(previous)
    return int(np.argmax(logw))


def low_variance_indices(logw, u0):
    """Systematic resampling through ``np.searchsorted`` on the normalised cumulative weights."""
    c = np.cumsum(np.exp(logw))
    c = c / c[-1]
    c[-1] = 1.0
    u = u0 + np.arange(len(logw)) / len(logw)
    return np.searchsorted(c, u, side="right")


def resample_assignment(idx):
    """Survivors keep their slot; extra copies fill the slots of the dropped, in order."""
    n = len(idx)
    counts = np.bincount(idx, minlength=n)
    src = np.arange(n)
    empty = list(np.flatnonzero(counts == 0))
    extras = [j for j in range(n) for _ in range(max(counts[j] - 1, 0))]
    for slot, j in zip(empty, extras, strict=True):
        src[slot] = j
    return src


def prepare_readings(sonar_range, sonar_status, attitude, max_range):
    """Kernel codes and ranges of a frame's readings (see :func:`._kernels.prepare_readings`)."""
    max_range = np.asarray(max_range, dtype=np.float64)
    if not np.all(np.isfinite(attitude)):
        return np.full(len(max_range), SKIP, dtype=np.int8), max_range.copy(), False
    r = np.asarray(sonar_range, dtype=np.float64)
    st = np.asarray(sonar_status)
    with np.errstate(invalid="ignore"):
        echo = (st == 0) & (r >= 0) & (r <= max_range)
    codes = np.where(echo, ECHO, np.where(st == 1, NO_ECHO, SKIP)).astype(np.int8)
    return codes, np.where(echo, r, max_range), True


def filter_step(
    state,
    control,
    dt,
    noise,
    u0,
    grid_origin,
    dirs_body,
    offs_body,
    max_range,
    sonar_range,
    sonar_status,
    attitude,
    altitude,
    fp,
    motion,
    measure,
    refuted=None,
):
    """One update of the reference filter; ``state`` holds ``pos, vel, logw, best, maps`` (dense).

    Mirrors :func:`._kernels.filter_step` (run to completion). Returns whether it resampled.
    """
    res = fp[FP_RES]
    codes, ranges, attitude_ok = prepare_readings(sonar_range, sonar_status, attitude, max_range)
    if not (attitude_ok and measure):
        altitude = math.nan
    if motion == COMMAND:
        state["pos"], state["vel"] = predict_command(
            state["pos"],
            state["vel"],
            control,
            dt,
            fp[FP_TAU],
            fp[FP_VEL_NOISE : FP_VEL_NOISE + 3],
            fp[FP_POS_NOISE : FP_POS_NOISE + 3],
            noise,
        )
    else:
        state["pos"], state["vel"] = predict_random_walk(
            state["pos"], state["vel"], dt, fp[FP_RW_SIGMA : FP_RW_SIGMA + 3], noise
        )
    if math.isnan(altitude) and all(c == SKIP for c in codes):
        return False
    r = rotation(*attitude)
    dirs_w = rotate(r, dirs_body)
    offs_w = rotate(r, offs_body)
    n = len(state["pos"])
    ll = np.zeros(n)
    for p in range(n):
        ll[p] = observe_particle(
            state["maps"][p],
            state["pos"][p],
            grid_origin,
            res,
            dirs_w,
            offs_w,
            max_range,
            ranges,
            codes,
            altitude,
            fp,
            measure,
            refuted,
        )
    if not measure:
        return False
    state["logw"], n_eff = normalise_log_weights(state["logw"] + ll)
    state["best"] = best_particle(state["logw"], state["best"])
    if n_eff >= fp[FP_RESAMPLE] * n:
        return False
    src = resample_assignment(low_variance_indices(state["logw"], u0))
    state["pos"] = state["pos"][src].copy()
    state["vel"] = state["vel"][src].copy()
    state["maps"] = [state["maps"][j].copy() for j in src]
    if src[state["best"]] != state["best"]:
        state["best"] = int(np.flatnonzero(src == state["best"])[0])
    state["logw"] = np.zeros(n)
    return True
