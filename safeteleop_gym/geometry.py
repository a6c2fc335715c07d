"""Rotations between the body and world frames, in numpy and as a numba kernel.

The world frame is z up, metres, yaw counter-clockwise from +x; the body frame is x forward,
y left, z up (FLU). Body -> world is ``R = Rz(yaw) Ry(pitch) Rx(roll)`` (positive pitch: nose
down, as when accelerating forward), so a body vector ``d`` points along ``R @ d`` in the world.

:func:`rotation` is the plain-numpy form; :func:`rotation_kernel` computes the same matrix,
element by element in the same order, inside numba code. ``tests/safeteleop_gym/test_geometry.py``
holds the two equal.
"""

from __future__ import annotations

import math

import numba
import numpy as np


def rotation(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Body -> world rotation ``Rz(yaw) Ry(pitch) Rx(roll)`` (3, 3), element by element."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


@numba.njit(cache=True)
def rotation_kernel(roll, pitch, yaw):
    """:func:`rotation` inside numba code: ``Rz(yaw) Ry(pitch) Rx(roll)`` as a new (3, 3) array."""
    cr = math.cos(roll)
    sr = math.sin(roll)
    cp = math.cos(pitch)
    sp = math.sin(pitch)
    cy = math.cos(yaw)
    sy = math.sin(yaw)
    r = np.empty((3, 3))
    r[0, 0] = cy * cp
    r[0, 1] = cy * sp * sr - sy * cr
    r[0, 2] = cy * sp * cr + sy * sr
    r[1, 0] = sy * cp
    r[1, 1] = sy * sp * sr + cy * cr
    r[1, 2] = sy * sp * cr - cy * sr
    r[2, 0] = -sp
    r[2, 1] = cp * sr
    r[2, 2] = cp * cr
    return r


def world_z_row(roll: float, pitch: float) -> tuple[float, float, float]:
    """The third row of :func:`rotation`: the world z of a body vector is this row dotted with it.

    Yaw does not enter; this is all a height above level ground needs.
    """
    cp = math.cos(pitch)
    return -math.sin(pitch), cp * math.sin(roll), cp * math.cos(roll)
