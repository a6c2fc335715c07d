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
