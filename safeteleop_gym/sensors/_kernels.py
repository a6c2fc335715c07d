"""numba kernels of the sensor models; :mod:`safeteleop_gym.sensors._reference` holds the numpy twin.

Callers (:mod:`safeteleop_gym.sensors.sonar`, :mod:`safeteleop_gym.backends.sim`) validate the
inputs and own the buffers; the kernels only compute.
``tests/safeteleop_gym/sensors/test_sensors_kernels.py`` holds each kernel equal to its reference.
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True)
def ray_endpoints(origins, directions, lengths, position, rotation, starts, ends):
    """World-frame start and end of every ray, written into ``starts`` and ``ends`` (R, 3).

    ``start_k = p + R o_k`` and ``end_k = start_k + L_k R u_k`` for the body-frame origin
    ``o_k`` (m), unit direction ``u_k`` and length ``L_k`` (m) of ray ``k``, vehicle position
    ``p`` (m) and body-to-world rotation ``R``.
    """
    for k in range(origins.shape[0]):
        ox, oy, oz = origins[k, 0], origins[k, 1], origins[k, 2]
        ux, uy, uz = directions[k, 0], directions[k, 1], directions[k, 2]
        length = lengths[k]
        for a in range(3):
            s = position[a] + rotation[a, 0] * ox + rotation[a, 1] * oy + rotation[a, 2] * oz
            starts[k, a] = s
            ends[k, a] = s + length * (rotation[a, 0] * ux + rotation[a, 1] * uy + rotation[a, 2] * uz)


@numba.njit(cache=True)
def nearest_echo(fraction, lengths, cos_incidence, spec_cos, first_ray, out):
    """Nearest echo of each sonar, m (inf for none), written into ``out`` (n,).

    Ray ``k`` (of sonar ``i``, rays ``first_ray[i]:first_ray[i + 1]``) echoes when it hit
    something (``fraction_k < 1``) at an incidence with ``cos_incidence_k >= spec_cos_k``; its
    range is ``fraction_k L_k``. The sonar's range is the minimum over its echoing rays.
    """
    n = out.shape[0]
    for i in range(n):
        best = np.inf
        for k in range(first_ray[i], first_ray[i + 1]):
            f = fraction[k]
            if f < 1.0 and cos_incidence[k] >= spec_cos[k]:
                d = f * lengths[k]
                if d < best:
                    best = d
        out[i] = best


@numba.njit(cache=True)
def sonar_readings(nearest, noise, lost, due, min_range, max_range, range_out, status_out):
    """Update the held readings of the sonars that are ``due``.

    ``VALID`` (0) with ``clip(nearest + noise, min_range, max_range)`` where an echo came back,
    ``NO_ECHO`` (1) with ``max_range`` where none did, ``INVALID`` (2) with NaN where the reading
    is ``lost``. ``noise`` (n,) is the Gaussian draw already scaled to metres.
    """
    for i in range(nearest.shape[0]):
        if not due[i]:
            continue
        if lost[i]:
            range_out[i] = np.nan
            status_out[i] = 2
        elif nearest[i] < np.inf:
            r = nearest[i] + noise[i]
            range_out[i] = min(max(r, min_range[i]), max_range[i])
            status_out[i] = 0
        else:
            range_out[i] = max_range[i]
            status_out[i] = 1


@numba.njit(cache=True)
def incidence_cosines(starts, ends, normals, out):
    """``-u . n`` for each ray's unit direction ``u = (end - start)/|end - start|`` and hit normal ``n``."""
    for k in range(starts.shape[0]):
        dx = ends[k, 0] - starts[k, 0]
        dy = ends[k, 1] - starts[k, 1]
        dz = ends[k, 2] - starts[k, 2]
        norm = np.sqrt(dx * dx + dy * dy + dz * dz)
        out[k] = -(dx * normals[k, 0] + dy * normals[k, 1] + dz * normals[k, 2]) / norm
