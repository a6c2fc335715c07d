"""Plain-numpy twins of the kernels in :mod:`._kernels` (same algorithm, vectorised over the square).

Slow and obvious on purpose; ``tests/shields/decision/test_decision_volume.py`` holds each kernel
equal to its twin.
"""

from __future__ import annotations

import math

import numpy as np

from shields.decision._kernels import APPROACH_EPS, BISECTIONS, FREE, OCCUPIED


def lateral_axes(u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``e1`` (horizontal unless ``u`` is vertical) and ``e2 = e1 x u``, unit vectors."""
    u = np.asarray(u, dtype=np.float64)
    hn = math.hypot(u[0], u[1])
    e1 = np.array([u[1] / hn, -u[0] / hn, 0.0]) if hn > 1e-6 else np.array([1.0, 0.0, 0.0])
    e2 = np.cross(e1, u)
    return e1, e2 / np.linalg.norm(e2)


def lattice(half_side: float, resolution: float) -> np.ndarray:
    """Lateral offsets over ``[-h, h]`` spaced at most ``resolution / 2``."""
    if half_side <= 0.0:
        return np.zeros(1)
    n = math.ceil(2.0 * half_side / (0.5 * resolution)) + 1
    return -half_side + 2.0 * half_side * np.arange(n) / (n - 1)


def samples(p, origin, res, e1, e2, offs) -> np.ndarray:
    """Lattice points of the square at slide 0 in cell units (n*n, 3), in the kernel's order."""
    a, b = np.meshgrid(offs, offs, indexing="ij")
    return (p + a.reshape(-1, 1) * e1 + b.reshape(-1, 1) * e2 - origin) * (1.0 / res)


def _cells_at(data, outside, q, du, s) -> tuple[np.ndarray, list]:
    """Classes and cell indices of the square's samples at slide ``s``."""
    idx = np.floor(q + s * du).astype(np.int64)
    inside = np.all((idx >= 0) & (idx < np.array(data.shape)), axis=1)
    cls = np.full(len(idx), outside, dtype=np.int64)
    cls[inside] = data[idx[inside, 0], idx[inside, 1], idx[inside, 2]]
    return cls, [tuple(i) for i in idx.tolist()]


def sweep(data, origin, res, outside, p, u, half_side, length, step) -> tuple[float, float]:
    """Reference of :func:`shields.decision._kernels.sweep` (see there for the arguments)."""
    data = np.asarray(data)
    origin = np.asarray(origin, dtype=np.float64)
    p = np.asarray(p, dtype=np.float64)
    u = np.asarray(u, dtype=np.float64)
    e1, e2 = lateral_axes(u)
    q = samples(p, origin, res, e1, e2, lattice(half_side, res))
    du = u * (1.0 / res)
    cls0, idx0 = _cells_at(data, outside, q, du, 0.0)
    pc = (p - origin) * (1.0 / res)

    def approached(i) -> bool:  # the motion nears the cell's point nearest to the centre
        w = np.clip(pc, np.array(i, dtype=np.float64), np.array(i, dtype=np.float64) + 1.0) - pc
        return float(du @ w) > APPROACH_EPS

    footprint, found = set(), [math.inf, math.inf]
    for c, i in zip(cls0, idx0, strict=True):
        if c == FREE:
            continue
        if approached(i):
            found[0 if c == OCCUPIED else 1] = 0.0
        else:
            footprint.add(i)

    def hits(s: float) -> tuple[bool, bool]:
        cls, idx = _cells_at(data, outside, q, du, s)
        new = np.array([i not in footprint for i in idx])
        return bool(np.any(new & (cls == OCCUPIED))), bool(np.any(new & (cls != FREE) & (cls != OCCUPIED)))

    def refine(lo: float, hi: float, which: int) -> float:
        for _ in range(BISECTIONS):
            mid = 0.5 * (lo + hi)
            if hits(mid)[which]:
                hi = mid
            else:
                lo = mid
        return lo

    s_prev = 0.0
    for m in range(1, math.ceil(length / step) + 1):
        s = min(m * step, length)
        h = hits(s)
        for which in (0, 1):
            if h[which] and found[which] == math.inf:
                found[which] = refine(s_prev, s, which)
        if found[0] < math.inf and found[1] < math.inf:
            break
        s_prev = s
    return found[0], found[1]


def closest_approach(p, u, t_lo, t_hi, lo, hi) -> float:
    """Reference of :func:`shields.decision._kernels.closest_approach` (same pieces, plain Python)."""
    ts = [t_lo, t_hi]
    for c in range(3):
        if u[c] != 0.0:
            ts += [t for t in ((lo[c] - p[c]) / u[c], (hi[c] - p[c]) / u[c]) if t_lo < t < t_hi]
    ts.sort()
    best = math.inf
    for a, b in zip(ts[:-1], ts[1:], strict=True):
        mid = 0.5 * (a + b)
        qr = rr = 0.0
        for c in range(3):
            xc = p[c] + mid * u[c]
            if xc < lo[c] or xc > hi[c]:
                q = p[c] - (lo[c] if xc < lo[c] else hi[c])
                qr += q * u[c]
                rr += u[c] * u[c]
        t = a if rr == 0.0 else min(max(-qr / rr, a), b)
        x = [p[c] + t * u[c] for c in range(3)]
        best = min(best, math.sqrt(sum(max(lo[c] - x[c], 0.0, x[c] - hi[c]) ** 2 for c in range(3))))
    return best


def sweep_hull(data, origin, res, outside, p, u, radius, length) -> tuple[float, float]:
    """Reference of :func:`shields.decision._kernels.sweep_hull`, vectorised over the candidate cells."""
    data = np.asarray(data)
    origin = np.asarray(origin, dtype=np.float64)
    p = np.asarray(p, dtype=np.float64)
    u = np.asarray(u, dtype=np.float64)
    reach = length - radius
    end = p + reach * u
    lo_i = np.floor((np.minimum(p, end) - radius - origin) * (1.0 / res)).astype(np.int64)
    hi_i = np.floor((np.maximum(p, end) + radius - origin) * (1.0 / res)).astype(np.int64)
    axes = [np.arange(a, b + 1) for a, b in zip(lo_i, hi_i, strict=True)]
    idx = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    inside = np.all((idx >= 0) & (idx < np.array(data.shape)), axis=1)
    cls = np.full(len(idx), outside, dtype=np.int64)
    cls[inside] = data[idx[inside, 0], idx[inside, 1], idx[inside, 2]]
    keep = cls != FREE
    idx, cls = idx[keep], cls[keep]
    cell_lo = origin + idx * res
    cell_hi = cell_lo + res
    pc = (p - origin) * (1.0 / res)
    du = u * (1.0 / res)
    nearest = np.clip(pc, idx, idx + 1.0) - pc
    approached = (nearest @ du) > APPROACH_EPS
    dist = np.sqrt((np.maximum(np.maximum(cell_lo - p, 0.0), p - cell_hi) ** 2).sum(axis=1))
    beside = (dist > 0.0) & (dist <= radius) & ~approached
    clearance = float(dist[beside].min()) if beside.any() else math.inf
    box_lo, box_hi = cell_lo - radius, cell_hi + radius
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):  # tiny u: +-inf is right
        a = (box_lo - p) / u
        b = (box_hi - p) / u
    near, far = np.minimum(a, b), np.maximum(a, b)
    flat = u == 0.0  # a ray parallel to a slab: inside it for every t, or never
    within = (p >= box_lo) & (p <= box_hi)
    near = np.where(flat, np.where(within, -np.inf, np.inf), near)
    far = np.where(flat, np.where(within, np.inf, -np.inf), far)
    t0, t1 = near.max(axis=1), far.min(axis=1)
    hit = (t0 <= t1) & (t1 >= 0.0) & (t0 <= reach)
    hit &= (t0 > 0.0) | approached
    if clearance < math.inf:
        for n in np.flatnonzero(hit & (t0 > 0.0)):
            end_t = min(t1[n], reach)
            if closest_approach(p, u, t0[n], end_t, cell_lo[n], cell_hi[n]) >= clearance:
                hit[n] = False
    t0 = np.where(t0 > 0.0, t0 + radius, 0.0)
    occ = t0[hit & (cls == OCCUPIED)]
    unk = t0[hit & (cls != OCCUPIED)]
    return (float(occ.min()) if occ.size else math.inf, float(unk.min()) if unk.size else math.inf)
