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
def apply(
    data,
    kept,
    last,
    carved,
    kept_column,
    carved_column,
    lo,
    t,
    horizon,
    origins,
    axes,
    free_to,
    cos_half,
    grid_origin,
    res,
):
    """One step of the memory over a window; see :func:`shields.obstacle_memory.apply_reference`.

    ``data`` (the window's int8 classes, modified in place) has its cell (0, 0, 0) at map cell
    ``lo``; ``kept`` and ``last`` cover the whole map. ``kept_column[i, j]`` (kept cells of the z
    column, kept up to date here) and ``carved_column[i, j]`` (any carved) let a column with
    neither be passed by looking only for occupied cells. Returns the number of cells cleared.
    """
    nx, ny, nz = kept.shape
    wx, wy, wz = data.shape
    # Flat 1-D views and indices: cheaper than a view per z column or 3-D indexing per cell.
    kf = kept.reshape(kept.size)
    lf = last.reshape(last.size)
    cf = carved.reshape(carved.size)
    df = data.reshape(data.size)
    kc = kept_column.reshape(kept_column.size)
    cc = carved_column.reshape(carved_column.size)
    lo0, lo1, lo2 = lo[0], lo[1], lo[2]
    k0, k1 = max(lo2, 0), min(lo2 + wz, nz)
    cleared = 0
    for i in range(max(lo0, 0), min(lo0 + wx, nx)):
        for j in range(max(lo1, 0), min(lo1 + wy, ny)):
            col = i * ny + j
            base = col * nz  # map cell (i, j, k) is kf[base + k]
            wbase = ((i - lo0) * wy + (j - lo1)) * wz - lo2  # its window cell is df[wbase + k]
            count = kc[col]
            if count == 0 and not cc[col]:
                # Most columns: nothing kept, nothing carved; only occupied cells join the memory.
                n_occupied = 0
                for k in range(k0, k1):  # branch-free, so vectorised
                    n_occupied += df[wbase + k] == OCCUPIED
                if n_occupied:
                    for k in range(k0, k1):
                        if df[wbase + k] == OCCUPIED:
                            kf[base + k] = True
                            lf[base + k] = t
                    kc[col] = n_occupied
                continue
            for k in range(k0, k1):
                m = base + k
                w = wbase + k
                cell = df[w]
                if not kf[m]:
                    if cell == OCCUPIED:
                        kf[m] = True
                        lf[m] = t
                        count += 1
                    elif cell == UNKNOWN and cf[m]:
                        df[w] = FREE
                    continue
                keep = not t - lf[m] > horizon
                if keep:
                    cx = grid_origin[0] + (i - lo0 + 0.5) * res
                    cy = grid_origin[1] + (j - lo1 + 0.5) * res
                    cz = grid_origin[2] + (k - lo2 + 0.5) * res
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
                elif cell == UNKNOWN and cf[m]:
                    df[w] = FREE
                kf[m] = keep
                if keep:
                    lf[m] = t
                    df[w] = OCCUPIED
                else:
                    count -= 1
            kc[col] = count
    return cleared


@numba.njit(cache=True)
def carve(carved, carved_column, position, map_origin, resolution, radius):
    """Mark the cells a ball overlaps (and their z columns in ``carved_column``); see
    :func:`shields.obstacle_memory.carve_reference`."""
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
                    carved_column[i, j] = True
