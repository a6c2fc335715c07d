"""Plain-numpy twins of :mod:`safeteleop_gym.sensors._kernels`: same arguments, same results.

Vectorised over rays and sonars; slower than the kernels only through numpy's per-call overhead
on these small arrays. ``tests/safeteleop_gym/sensors/test_sensors_kernels.py`` holds the two equal.
"""

from __future__ import annotations

import numpy as np


def ray_endpoints(origins, directions, lengths, position, rotation, starts, ends):
    """``start_k = p + R o_k``, ``end_k = start_k + L_k R u_k`` (see the kernel)."""
    starts[:] = origins @ rotation.T + position
    ends[:] = starts + (directions @ rotation.T) * lengths[:, None]


def nearest_echo(fraction, lengths, cos_incidence, spec_cos, first_ray, out):
    """Per sonar, the smallest ``fraction_k L_k`` over echoing rays; inf for none (see the kernel)."""
    echo = (fraction < 1.0) & (cos_incidence >= spec_cos)
    d = np.where(echo, fraction * lengths, np.inf)
    out[:] = np.minimum.reduceat(d, first_ray[:-1])


def sonar_readings(nearest, noise, lost, due, min_range, max_range, range_out, status_out):
    """Update the due sonars' held readings: VALID / NO_ECHO / INVALID (see the kernel)."""
    echo = np.isfinite(nearest)
    value = np.where(echo, np.clip(nearest + noise, min_range, max_range), max_range)
    status = np.where(echo, 0, 1).astype(status_out.dtype)
    value = np.where(lost, np.nan, value)
    status = np.where(lost, 2, status).astype(status_out.dtype)
    range_out[due] = value[due]
    status_out[due] = status[due]


def incidence_cosines(starts, ends, normals, out):
    """``-u . n`` per ray (see the kernel)."""
    u = ends - starts
    out[:] = -np.einsum("ij,ij->i", u, normals) / np.linalg.norm(u, axis=1)
