"""Sampling a sonar's cone with rays, in the body frame."""

from __future__ import annotations

import math

import numpy as np

from safeteleop_gym.sensor_frame import SensorLayout


def rays_per_cone(rings: int) -> int:
    """Rays of a cone sampled with ``rings`` rings: ``1 + sum_j 6 j = 1 + 3 rings (rings + 1)``."""
    return 1 + 3 * rings * (rings + 1)


def cone_directions(boresight: np.ndarray, fov: float, rings: int) -> np.ndarray:
    """Unit rays (K, 3) covering a cone: the boresight, then ring ``j`` of ``6 j`` rays at
    ``j / rings`` of the half-angle ``fov / 2`` (the outermost ring on the cone's edge, where a
    sonar's nearest echo off an oblique wall comes from).
    """
    b = np.asarray(boresight, dtype=np.float64)
    b = b / np.linalg.norm(b)
    helper = np.array([0.0, 0.0, 1.0]) if abs(b[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    u = np.cross(helper, b)
    u /= np.linalg.norm(u)
    v = np.cross(b, u)
    rays = [b]
    for j in range(1, rings + 1):
        theta = 0.5 * fov * j / rings
        for i in range(6 * j):
            phi = 2.0 * math.pi * i / (6 * j)
            d = math.cos(theta) * b + math.sin(theta) * (math.cos(phi) * u + math.sin(phi) * v)
            rays.append(d / np.linalg.norm(d))
    return np.array(rays)


def layout_rays(layout: SensorLayout, rings: int) -> np.ndarray:
    """Body-frame rays (S, K, 3) of every sonar of ``layout``."""
    pairs = zip(layout.directions, layout.fov, strict=True)
    return np.stack([cone_directions(d, float(f), rings) for d, f in pairs])
