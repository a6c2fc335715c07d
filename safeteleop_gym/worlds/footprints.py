"""2D footprints of obstacles (their shadow on the floor) and exact distances between them.

Every obstacle of a world is a vertical prism, so the generators decide spacing in xy and
overlap in z separately. A :class:`Footprint` is a yawed rectangle or a disk; ``zrange`` of
:func:`box_footprint` and :func:`cylinder_footprint` is the obstacle's height interval.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from safeteleop_gym.worlds.world import Box, Cylinder


class Footprint(NamedTuple):
    """``kind`` ``"rect"`` (``size`` = half sizes (2,), yaw cosine ``c`` and sine ``s``) or ``"disk"``
    (``size`` = radius); ``center`` (2,) m."""

    kind: str
    center: np.ndarray
    size: np.ndarray | float
    c: float
    s: float


def _rect_corners(center: np.ndarray, half: np.ndarray, c: float, s: float) -> np.ndarray:
    u = np.array([c, s]) * half[0]
    v = np.array([-s, c]) * half[1]
    return np.array([center + u + v, center - u + v, center - u - v, center + u - v])


def _point_rect(p: np.ndarray, center: np.ndarray, half: np.ndarray, c: float, s: float) -> float:
    """Distance from 2D points p (k, 2) to a yawed rectangle (0 inside); returns the minimum."""
    d = p - center
    lx = np.abs(c * d[..., 0] + s * d[..., 1]) - half[0]
    ly = np.abs(-s * d[..., 0] + c * d[..., 1]) - half[1]
    return float(np.min(np.hypot(np.maximum(lx, 0.0), np.maximum(ly, 0.0))))


def _rects_overlap(a, b) -> bool:
    """Separating-axis test of two yawed rectangles (touching counts as overlap)."""
    ca, cb = _rect_corners(*a), _rect_corners(*b)
    for c, s in ((a[2], a[3]), (b[2], b[3])):
        for axis in (np.array([c, s]), np.array([-s, c])):
            pa, pb = ca @ axis, cb @ axis
            if pa.max() < pb.min() or pb.max() < pa.min():
                return False
    return True


def footprint_distance(f: Footprint, g: Footprint) -> float:
    """Distance between two footprints, m (0 when they overlap)."""
    (kf, cf, sf, xf, yf), (kg, cg, sg, xg, yg) = f, g
    if kf == "disk" and kg == "disk":
        return max(float(np.hypot(*(cf - cg))) - sf - sg, 0.0)
    if kf == "disk" or kg == "disk":
        (_, cd, r, _, _), (_, cr, half, c, s) = (f, g) if kf == "disk" else (g, f)
        return max(_point_rect(cd, cr, half, c, s) - r, 0.0)
    a, b = (cf, sf, xf, yf), (cg, sg, xg, yg)
    if _rects_overlap(a, b):
        return 0.0
    # Disjoint convex polygons: the closest pair has a vertex of one of them.
    return min(_point_rect(_rect_corners(*a), *b), _point_rect(_rect_corners(*b), *a))


def point_distance(p: np.ndarray, f: Footprint) -> float:
    """Distance from the 2D point ``p`` to footprint ``f``, m (0 inside)."""
    kind, center, size, c, s = f
    if kind == "disk":
        return max(float(np.hypot(*(p - center))) - size, 0.0)
    return _point_rect(p, center, size, c, s)


def bounding_radius(f: Footprint) -> float:
    """Radius of the smallest circle about ``f.center`` that holds ``f``, m."""
    if f.kind == "disk":
        return float(f.size)
    return math.hypot(float(f.size[0]), float(f.size[1]))


def extent(f: Footprint) -> tuple[np.ndarray, np.ndarray]:
    """The axis-aligned bounding rectangle of ``f``: ``(min (2,), max (2,))``."""
    kind, center, size, c, s = f
    if kind == "disk":
        return center - size, center + size
    r = np.array([abs(c) * size[0] + abs(s) * size[1], abs(s) * size[0] + abs(c) * size[1]])
    return center - r, center + r


def box_footprint(b: Box) -> tuple[Footprint, tuple[float, float]]:
    """The footprint of box ``b`` and its height interval ``(z_low, z_high)``."""
    fp = Footprint("rect", b.center[:2].copy(), b.half_extents[:2].copy(), math.cos(b.yaw), math.sin(b.yaw))
    return fp, (b.center[2] - b.half_extents[2], b.center[2] + b.half_extents[2])


def cylinder_footprint(c: Cylinder) -> tuple[Footprint, tuple[float, float]]:
    """The footprint of cylinder ``c`` and its height interval ``(z_low, z_high)``."""
    fp = Footprint("disk", c.center[:2].copy(), c.radius, 1.0, 0.0)
    return fp, (c.center[2] - c.height / 2, c.center[2] + c.height / 2)
