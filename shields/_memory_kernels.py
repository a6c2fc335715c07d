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
    for i in range(max(lo[0], 0), min(lo[0] + wx, nx)):
        for j in range(max(lo[1], 0), min(lo[1] + wy, ny)):
            for k in range(max(lo[2], 0), min(lo[2] + wz, nz)):
                keep = kept[i, j, k]
                if keep and t - last[i, j, k] > horizon:
                    keep = False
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
                cell = data[i - lo[0], j - lo[1], k - lo[2]]
                if cell == OCCUPIED:
                    keep = True
                elif cell == UNKNOWN and carved[i, j, k]:
                    data[i - lo[0], j - lo[1], k - lo[2]] = FREE
                kept[i, j, k] = keep
                if keep:
                    last[i, j, k] = t
                    data[i - lo[0], j - lo[1], k - lo[2]] = OCCUPIED
    return cleared
