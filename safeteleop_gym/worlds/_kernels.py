"""numba kernels for world ground truth; :mod:`safeteleop_gym.worlds._reference` holds the numpy twin.

Inputs are validated by the callers in :mod:`safeteleop_gym.worlds.ground_truth`.
"""

from __future__ import annotations

import math

import numba
import numpy as np


@numba.njit(cache=True)
def distance(points: np.ndarray, boxes: np.ndarray, cylinders: np.ndarray, floor_z: float) -> np.ndarray:
    """Distance (m) from each point (m, 3) to the nearest obstacle or the floor; 0 inside.

    The formulas are those of :func:`safeteleop_gym.worlds._reference.distance`.
    """
    m = points.shape[0]
    out = np.empty(m)
    for i in range(m):
        px = points[i, 0]
        py = points[i, 1]
        pz = points[i, 2]
        best = max(pz - floor_z, 0.0)
        for j in range(boxes.shape[0]):
            if best == 0.0:
                break
            dx = px - boxes[j, 0]
            dy = py - boxes[j, 1]
            c = boxes[j, 6]
            s = boxes[j, 7]
            # l = Rz(-yaw) (p - c), then q = |l| - e clipped at 0
            qx = max(abs(c * dx + s * dy) - boxes[j, 3], 0.0)
            qy = max(abs(-s * dx + c * dy) - boxes[j, 4], 0.0)
            qz = max(abs(pz - boxes[j, 2]) - boxes[j, 5], 0.0)
            best = min(best, math.sqrt(qx * qx + qy * qy + qz * qz))
        for j in range(cylinders.shape[0]):
            if best == 0.0:
                break
            dx = px - cylinders[j, 0]
            dy = py - cylinders[j, 1]
            qr = max(math.sqrt(dx * dx + dy * dy) - cylinders[j, 3], 0.0)
            qz = max(abs(pz - cylinders[j, 2]) - cylinders[j, 4], 0.0)
            best = min(best, math.sqrt(qr * qr + qz * qz))
        out[i] = best
    return out
