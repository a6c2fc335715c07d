"""numba kernels of the echo arcs (:mod:`shields.echo_arcs`), beside their numpy twins there.

No ``fastmath``: the comparisons decide which points are ruled out and which cells go to the
obstacle memory, and must match the twins exactly (sums in the twins' order, no fused multiply-add).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from safeteleop_gym import occupancy_grid as classes

OCCUPIED = int(classes.OCCUPIED)
FREE = int(classes.FREE)


@numba.njit(cache=True)
def rule_out(points, alive, position, hull_r2, origins, axes, free_to, cos_half):
    """Clear ``alive`` (S, H, K) where a point lies below the floor, within the hull (squared radius
    ``hull_r2`` about ``position``) or inside a reading's cone nearer than its free range; see
    :func:`shields.echo_arcs.rule_out_reference`. ``origins``/``axes`` (R, 3), ``free_to``/``cos_half``
    (R,): the readings (R may be 0)."""
    n_s, n_h, n_k = alive.shape
    n_r = origins.shape[0]
    px, py, pz = position[0], position[1], position[2]
    for s in range(n_s):
        for h in range(n_h):
            for k in range(n_k):
                if not alive[s, h, k]:
                    continue
                x, y, z = points[s, h, k, 0], points[s, h, k, 1], points[s, h, k, 2]
                if z < 0.0:  # the map's z is the height above the floor
                    alive[s, h, k] = False
                    continue
                dx, dy, dz = x - px, y - py, z - pz
                if dx * dx + dy * dy + dz * dz < hull_r2:
                    alive[s, h, k] = False
                    continue
                for r in range(n_r):
                    wx, wy, wz = x - origins[r, 0], y - origins[r, 1], z - origins[r, 2]
                    dist = math.sqrt(wx * wx + wy * wy + wz * wz)
                    dot = wx * axes[r, 0] + wy * axes[r, 1] + wz * axes[r, 2]
                    if dot >= cos_half[r] * dist and dist < free_to[r]:
                        alive[s, h, k] = False
                        break


@numba.njit(cache=True)
def _corner_class(data, x, y, z, lo, res):
    """Class of the window cell holding ``(x, y, z)``; ``FREE + 1`` (neither) outside the window."""
    i = math.floor((x - lo[0]) / res)
    j = math.floor((y - lo[1]) / res)
    k = math.floor((z - lo[2]) / res)
    nx, ny, nz = data.shape
    if i < 0 or j < 0 or k < 0 or i >= nx or j >= ny or k >= nz:
        return FREE + 1
    return data[i, j, k]


@numba.njit(cache=True)
def lost_echoes(points, alive, explained, handed, data, lo, res, corners):
    """Mark explained the echoes an occupied cell explains and return the (S, H) mask of echoes
    whose explanation is lost (now handed); see :func:`shields.echo_arcs.lost_echoes_reference`.

    ``corners`` (C, 3): the offsets of a point's neighbourhood, m. An echo already handed is passed
    (handed implies explained, and it is never lost again); an unexplained echo only needs an
    occupied corner (which is also not free: never lost on the step it is explained); an explained
    one only needs a corner that is not free to stay.
    """
    n_s, n_h, n_k = alive.shape
    n_c = corners.shape[0]
    lost = np.zeros((n_s, n_h), dtype=np.bool_)
    for s in range(n_s):
        for h in range(n_h):
            if handed[s, h]:
                continue
            want = OCCUPIED if not explained[s, h] else FREE  # look for this, or for not free
            found = False
            any_alive = False
            for k in range(n_k):
                if not alive[s, h, k]:
                    continue
                any_alive = True
                x, y, z = points[s, h, k, 0], points[s, h, k, 1], points[s, h, k, 2]
                for c in range(n_c):
                    cls = _corner_class(
                        data, x + corners[c, 0], y + corners[c, 1], z + corners[c, 2], lo, res
                    )
                    if (cls == OCCUPIED) if want == OCCUPIED else (cls != FREE):
                        found = True
                        break
                if found:
                    break
            if not any_alive:
                continue
            if want == OCCUPIED:
                explained[s, h] = found
            elif not found:
                lost[s, h] = True
                handed[s, h] = True
    return lost
