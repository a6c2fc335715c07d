"""numba kernel of the floor-echo filter (:mod:`.floor_echo`), whose Python is its twin.

No ``fastmath``: the same operations in the same order as ``FloorEchoFilter.floor_ranges`` and
``__call__`` (``math.asin``, ``sin``, ``cos`` are the C library's in both), so the readings it
rejects are the Python's, bit for bit.
"""

from __future__ import annotations

import math

import numba

from safeteleop_gym.sensor_frame import SonarStatus

VALID = int(SonarStatus.VALID)


@numba.njit(cache=True)
def floor_echoes(status, ranges, attitude, altitude, dirs, pos, half, index, tolerance, bad):
    """Write into ``bad`` the layout indices of the checked sonars (``index``) whose VALID echo lies
    at or beyond the range where their cone meets the floor, less ``tolerance``; returns how many.

    ``dirs``, ``pos`` (k, 3) and ``half`` (k,): the checked sonars' body-frame boresights, mounting
    positions and half cones; ``altitude`` (m) and ``attitude`` (roll, pitch, yaw) from the frame.
    """
    roll, pitch = attitude[0], attitude[1]
    known = math.isfinite(altitude) and altitude >= 0 and math.isfinite(roll) and math.isfinite(pitch)
    r0, r1, r2 = 0.0, 0.0, 0.0
    if known:  # geometry.world_z_row
        cp = math.cos(pitch)
        r0, r1, r2 = -math.sin(pitch), cp * math.sin(roll), cp * math.cos(roll)
    n = 0
    for m in range(index.shape[0]):
        i = index[m]
        if status[i] != VALID:
            continue
        floor = math.inf
        if known:
            x = r0 * dirs[m, 0] + r1 * dirs[m, 1] + r2 * dirs[m, 2]
            x = x if x < 1.0 else 1.0  # max(-1.0, min(1.0, x)) as Python evaluates it
            x = x if x > -1.0 else -1.0
            elev = math.asin(x)
            height = altitude + r0 * pos[m, 0] + r1 * pos[m, 1] + r2 * pos[m, 2]
            dip = half[m] - elev
            if dip > 1e-6 and height > 0:
                lim = 0.5 * math.pi
                floor = height / math.sin(lim if lim < dip else dip)
        if ranges[i] >= floor - tolerance:
            bad[n] = i
            n += 1
    return n
