"""numba kernel of the obstacle memory (:mod:`shields.obstacle_memory`), beside its numpy twin there.

No ``fastmath``: the comparisons decide which cells are kept and must match the twin exactly.
"""

from __future__ import annotations

import math

import numba

from safeteleop_gym import occupancy_grid as classes

OCCUPIED = int(classes.OCCUPIED)
UNKNOWN = int(classes.UNKNOWN)
FREE = int(classes.FREE)


@numba.njit(cache=True)
def apply(data, kept, last, carved, lo, t, horizon, origins, axes, free_to, cos_half, grid_origin, res):
    """One step of the memory over a window; see :func:`shields.obstacle_memory.apply_reference`.

    ``data`` (the window's int8 classes, modified in place) has its cell (0, 0, 0) at map cell
    ``lo``; ``kept`` and ``last`` cover the whole map. Returns the number of cells cleared.
    """
    nx, ny, nz = kept.shape
    wx, wy, wz = data.shape
    cleared = 0
    k0, k1 = max(lo[2], 0), min(lo[2] + wz, nz)
    for i in range(max(lo[0], 0), min(lo[0] + wx, nx)):
        for j in range(max(lo[1], 0), min(lo[1] + wy, ny)):
            # One z column at a time, through 1-D views: most cells are neither kept nor carved.
            kept_z, last_z, carved_z = kept[i, j], last[i, j], carved[i, j]
            data_z = data[i - lo[0], j - lo[1]]
            for k in range(k0, k1):
                d = k - lo[2]
                cell = data_z[d]
                if not kept_z[k]:
                    if cell == OCCUPIED:
                        kept_z[k] = True
                        last_z[k] = t
                    elif cell == UNKNOWN and carved_z[k]:
                        data_z[d] = FREE
                    continue
                keep = not t - last_z[k] > horizon
                if keep:
                    cx = grid_origin[0] + (i - lo[0] + 0.5) * res
                    cy = grid_origin[1] + (j - lo[1] + 0.5) * res
                    cz = grid_origin[2] + (k - lo[2] + 0.5) * res
                    for s in range(origins.shape[0]):
                        w0 = cx - origins[s, 0]
                        w1 = cy - origins[s, 1]
                        w2 = cz - origins[s, 2]
                        dist = math.sqrt(w0 * w0 + w1 * w1 + w2 * w2)
                        dot = w0 * axes[s, 0] + w1 * axes[s, 1] + w2 * axes[s, 2]
                        if dot >= cos_half[s] * dist and dist < free_to[s]:
                            keep = False
                            cleared += 1
                            break
                if cell == OCCUPIED:
                    keep = True
                elif cell == UNKNOWN and carved_z[k]:
                    data_z[d] = FREE
                kept_z[k] = keep
                if keep:
                    last_z[k] = t
                    data_z[d] = OCCUPIED
    return cleared


@numba.njit(cache=True)
def carve(carved, position, map_origin, resolution, radius):
    """Mark the cells a ball overlaps; see :func:`shields.obstacle_memory.carve_reference`."""
    p0 = position[0] - map_origin[0]
    p1 = position[1] - map_origin[1]
    p2 = position[2] - map_origin[2]
    lo0 = max(int(math.floor((p0 - radius) / resolution)), 0)
    lo1 = max(int(math.floor((p1 - radius) / resolution)), 0)
    lo2 = max(int(math.floor((p2 - radius) / resolution)), 0)
    hi0 = min(int(math.floor((p0 + radius) / resolution)) + 1, carved.shape[0])
    hi1 = min(int(math.floor((p1 + radius) / resolution)) + 1, carved.shape[1])
    hi2 = min(int(math.floor((p2 + radius) / resolution)) + 1, carved.shape[2])
    r2 = radius * radius
    for i in range(lo0, hi0):
        n0 = min(max(p0, i * resolution), (i + 1) * resolution) - p0
        for j in range(lo1, hi1):
            n1 = min(max(p1, j * resolution), (j + 1) * resolution) - p1
            for k in range(lo2, hi2):
                n2 = min(max(p2, k * resolution), (k + 1) * resolution) - p2
                # The order of numpy's einsum over three terms, as the twin sums them.
                if (n0 * n0 + n2 * n2) + n1 * n1 < r2:
                    carved[i, j, k] = True
