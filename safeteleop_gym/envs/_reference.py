"""Plain-numpy twin of :mod:`safeteleop_gym.envs._kernels`: same arguments, same result."""

from __future__ import annotations

import numpy as np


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
    """See :func:`safeteleop_gym.envs._kernels.build_observation`."""
    ranges = np.where(np.asarray(sonar_status) == 0, sonar_range, max_range)
    v = np.concatenate(
        [ranges, sonar_status, [altitude], attitude, velocity, goal_delta, last_action]
    ).astype(float)
    v = np.where(np.isnan(v), 0.0, v)
    out[:] = np.clip(v, low, high)
    return out
