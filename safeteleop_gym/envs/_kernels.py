"""numba kernel filling the observation vector; :mod:`safeteleop_gym.envs._reference` is its numpy twin.

The layout is that of :mod:`safeteleop_gym.envs.observation`; the caller validates the inputs
and owns the buffers. ``tests/safeteleop_gym/envs/test_env_observation.py`` holds the kernel equal
to its reference.
"""

from __future__ import annotations

import numba


@numba.njit(cache=True)
def _put(out, i, value, low, high):
    """``out[i] = clip(value, low[i], high[i])``, with NaN read as 0."""
    if value != value:
        value = 0.0
    out[i] = min(max(value, low[i]), high[i])


@numba.njit(cache=True)
def build_observation(
    sonar_range,
    sonar_status,
    max_range,
    altitude,
    attitude,
    velocity,
    goal_delta,
    last_action,
    low,
    high,
    out,
):
    """Fill ``out`` (float32, ``2 n + 14``) in the order sonar_range, sonar_status, altitude,
    attitude, velocity, goal, last_action.

    A sonar that is not VALID (status != 0) reads its ``max_range``; NaN anywhere reads 0; every
    entry is clipped to ``[low, high]``.
    """
    n = sonar_range.shape[0]
    for i in range(n):
        _put(out, i, sonar_range[i] if sonar_status[i] == 0 else max_range[i], low, high)
        _put(out, n + i, float(sonar_status[i]), low, high)
    j = 2 * n
    _put(out, j, altitude, low, high)
    for a in range(3):
        _put(out, j + 1 + a, attitude[a], low, high)
        _put(out, j + 4 + a, velocity[a], low, high)
        _put(out, j + 7 + a, goal_delta[a], low, high)
    for a in range(4):
        _put(out, j + 10 + a, last_action[a], low, high)
    return out
