"""Plain-numpy reference of ``_kernels.py`` (one JSON-physics tick), for the equality test."""

from __future__ import annotations

import numpy as np

from safeteleop_gym.vehicle import _reference as vr
from safeteleop_gym.vehicle._kernels import S_POS, S_QUAT, S_RATE, S_VEL

FLIP = np.diag([1.0, -1.0, -1.0])


def fly(state, pwm, pwm_lo, pwm_span, dt, n_sub, p, stand_height, motors, v_before) -> bool:
    """Same contract as ``_kernels.fly``."""
    v_before[:] = state[S_VEL : S_VEL + 3]
    motors[:] = (np.asarray(pwm[:4], dtype=np.float64) - pwm_lo) / pwm_span
    vr.step_motors(state, motors, dt, n_sub, p)
    return vr.stand(state, stand_height, p)


def measure(state, v_before, dt, home, g, out) -> None:
    """Same contract as ``_kernels.measure``."""
    R = vr.rotation(state[S_QUAT : S_QUAT + 4])
    v = state[S_VEL : S_VEL + 3]
    specific = R.T @ ((v - v_before) / dt + np.array([0.0, 0.0, g]))
    w, x, y, z = state[S_QUAT : S_QUAT + 4]
    out[0:3] = FLIP @ state[S_RATE : S_RATE + 3]
    out[3:6] = FLIP @ specific
    out[6:9] = FLIP @ (state[S_POS : S_POS + 3] - home)
    out[9:12] = FLIP @ v
    out[12:16] = (w, x, -y, -z)
