"""Plain-numpy reference of the kernels in :mod:`safeteleop_gym.worlds._kernels`.

Same arguments, same results (to rounding); a test holds the two equal.
"""

from __future__ import annotations

import numpy as np


def distance(points: np.ndarray, boxes: np.ndarray, cylinders: np.ndarray, floor_z: float) -> np.ndarray:
    """Distance (m) from each point (m, 3) to the nearest obstacle or the floor; 0 inside.

    ``boxes`` (nb, 8) and ``cylinders`` (nc, 5) are :attr:`World.packed`. For a box with centre
    ``c``, half extents ``e`` and yaw ``psi``: ``l = Rz(-psi) (p - c)``, ``q = |l| - e``,
    ``d = || max(q, 0) ||`` (0 when every ``q <= 0``, i.e. inside). For a vertical cylinder
    ``q = (sqrt(dx^2 + dy^2) - r, |dz| - h/2)`` and the same formula. The floor is the
    half-space ``z < floor_z``: ``d = max(z - floor_z, 0)``.
    """
    p = np.asarray(points, dtype=np.float64)
    best = np.maximum(p[:, 2] - floor_z, 0.0)
    if len(boxes):
        best = np.minimum(best, box_distances(p, boxes).min(axis=1))
    if len(cylinders):
        best = np.minimum(best, cylinder_distances(p, cylinders).min(axis=1))
    return best


def box_distances(points: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    """Distance (m) from each point (m, 3) to each box (nb, 8), (m, nb); 0 inside (see :func:`distance`)."""
    d = points[:, None, :] - boxes[None, :, :3]
    c, s = boxes[None, :, 6], boxes[None, :, 7]
    lx = c * d[..., 0] + s * d[..., 1]
    ly = -s * d[..., 0] + c * d[..., 1]
    qx = np.maximum(np.abs(lx) - boxes[None, :, 3], 0.0)
    qy = np.maximum(np.abs(ly) - boxes[None, :, 4], 0.0)
    qz = np.maximum(np.abs(d[..., 2]) - boxes[None, :, 5], 0.0)
    return np.sqrt(qx * qx + qy * qy + qz * qz)


def cylinder_distances(points: np.ndarray, cylinders: np.ndarray) -> np.ndarray:
    """Distance (m) from each point (m, 3) to each cylinder (nc, 5), (m, nc); 0 inside."""
    d = points[:, None, :] - cylinders[None, :, :3]
    qr = np.maximum(np.sqrt(d[..., 0] ** 2 + d[..., 1] ** 2) - cylinders[None, :, 3], 0.0)
    qz = np.maximum(np.abs(d[..., 2]) - cylinders[None, :, 4], 0.0)
    return np.sqrt(qr * qr + qz * qz)
