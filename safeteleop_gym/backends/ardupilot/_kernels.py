"""numba kernels of one JSON-physics tick: servo outputs in, the autopilot's IMU and pose out.

:func:`fly` turns the first four servo outputs into ESC inputs and advances the vehicle
(``vehicle._kernels.step_motors``, then the landing gear ``vehicle._kernels.stand``);
:func:`measure` writes what the autopilot is sent, in its frames (earth NED, body FRD; the
project's are world NWU and body FLU, one half turn about x apart):

====== ============================================================================
out    value
====== ============================================================================
0:3    gyro: body rates ``(p, -q, -r)``, rad/s
3:6    accelerometer: specific force ``F R^T ((v - v_before) / dt + g e_z)``, m/s^2
6:9    position ``F (x - home)``, m
9:12   velocity ``F v``, m/s
12:16  attitude quaternion FRD -> NED ``(w, x, -y, -z)`` of the FLU -> NWU ``(w, x, y, z)``
====== ============================================================================

with ``F = diag(1, -1, -1)``. The numpy twin is ``_reference.py``; a test holds the two equal.
"""

from __future__ import annotations

import numba

from safeteleop_gym.vehicle import _kernels as vk

OUT_SIZE = 16


@numba.njit(cache=True)
def fly(state, pwm, pwm_lo, pwm_span, dt, n_sub, p, stand_height, motors, v_before):
    """One tick under servo outputs ``pwm`` (us); returns whether the vehicle stands on the floor.

    ``motors`` (4,) receives the ESC inputs ``(pwm - pwm_lo) / pwm_span`` (clipped to [0, 1] by the
    vehicle), ``v_before`` (3,) the velocity before the tick.
    """
    for a in range(3):
        v_before[a] = state[vk.S_VEL + a]
    for i in range(4):
        motors[i] = (pwm[i] - pwm_lo) / pwm_span
    vk.step_motors(state, motors, dt, n_sub, p)
    return vk.stand(state, stand_height, p)


@numba.njit(cache=True)
def measure(state, v_before, dt, home, g, out):
    """The autopilot's readings after a tick into ``out`` (:data:`OUT_SIZE`,): see the module table."""
    w, x, y, z = state[vk.S_QUAT], state[vk.S_QUAT + 1], state[vk.S_QUAT + 2], state[vk.S_QUAT + 3]
    # Columns of R (body -> world); R^T f = (c0 . f, c1 . f, c2 . f).
    r00, r10, r20 = 1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y + w * z), 2.0 * (x * z - w * y)
    r01, r11, r21 = 2.0 * (x * y - w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z + w * x)
    r02, r12, r22 = 2.0 * (x * z + w * y), 2.0 * (y * z - w * x), 1.0 - 2.0 * (x * x + y * y)
    fx = (state[vk.S_VEL] - v_before[0]) / dt
    fy = (state[vk.S_VEL + 1] - v_before[1]) / dt
    fz = (state[vk.S_VEL + 2] - v_before[2]) / dt + g
    out[0] = state[vk.S_RATE]
    out[1] = -state[vk.S_RATE + 1]
    out[2] = -state[vk.S_RATE + 2]
    out[3] = r00 * fx + r10 * fy + r20 * fz
    out[4] = -(r01 * fx + r11 * fy + r21 * fz)
    out[5] = -(r02 * fx + r12 * fy + r22 * fz)
    for a in range(3):
        sign = 1.0 if a == 0 else -1.0
        out[6 + a] = sign * (state[vk.S_POS + a] - home[a])
        out[9 + a] = sign * state[vk.S_VEL + a]
    out[12] = w
    out[13] = x
    out[14] = -y
    out[15] = -z
