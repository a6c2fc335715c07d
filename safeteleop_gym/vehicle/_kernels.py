"""numba kernel of the quadrotor step: onboard controller, mixer and rigid-body integration.

One call of :func:`step` advances the state by ``n_sub`` substeps of ``h = dt / n_sub`` under a
velocity command held constant. The same function, written with numpy arrays, is
``_reference.step``; ``tests/safeteleop_gym/vehicle/test_vehicle_kernels.py`` holds the two equal.

This module also owns the flat layouts of the state and parameter arrays (the ``S_*`` and ``P_*``
indices); :class:`~safeteleop_gym.vehicle.params.QuadrotorParams` packs into ``P_*``.

Model (see ``params.py`` for frames, rotor numbering and the sources of the constants)
-------------------------------------------------------------------------------------
Rotor ``i`` at speed ``w_i`` gives thrust ``f_i = k_f w_i^2`` along body z and drag torque
``s_i k_m f_i`` about body z (``s = (-1, -1, +1, +1)``: rotors 0, 1 CCW). With
``d = arm / sqrt(2)`` and the roll/pitch signs ``sx = (-1, +1, +1, -1)``, ``sy = (-1, +1, -1, +1)``::

    T = sum f_i,   tau = (d sum sx_i f_i,  d sum sy_i f_i,  k_m sum s_i f_i)
    m dv/dt = R (T e_z + D(R^T v)) - m g e_z,   D(u) = -c_lin u - c_quad |u| u   (per body axis)
    J dw/dt = tau - w x J w
    dq/dt   = q (x) (0, w) / 2
    dw_i/dt = (w_cmd_i - w_i) / tau_m     (tau_m = up or down time constant)

Integration: semi-implicit Euler (velocities first, positions with the new velocities), the
attitude by the exact quaternion exponential of the new body rate (then renormalised), the motor
lag by its exact first-order discretisation. :func:`step` runs the onboard controller every
``P_DECIMATION`` substeps and holds its rotor commands in between; :func:`step_motors` skips the
controller and takes the rotor commands from an external autopilot instead (see there). The
controller:

1. velocity loop: ``a = K_v (v_cmd - v) + R D(R^T v_cmd) / m`` (drag feed-forward; its vertical
   part at the actual velocity ``v``) plus a vertical integrator ``K_i int (vz_cmd - vz) dt``, vertical
   part clipped to ``+-max_vertical_accel``, horizontal norm to
   ``tan(max_tilt) * min(g, g + a_z)`` (the tilt limit);
2. thrust vector ``t = a + g e_z``: desired body z ``t/|t|``, body x in the vertical plane of the
   yaw set-point (so the desired Z-Y-X yaw is the set-point),
   collective ``T = m t . b3`` (Lee, Leok & McClamroch 2010, geometric tracking on SE(3));
3. attitude loop: ``w_des = -K_att e_R + R^T e_z r_cmd`` with ``e_R = vee(Rd^T R - R^T Rd)/2``,
   clipped to the body-rate limits;
4. rate loop: ``tau = J K_rate (w_des - w) + w x J w``;
5. mixer: roll/pitch first (scaled down if they cannot fit), collective shifted to fit, then yaw
   scaled down to fit, rotor thrusts clipped to ``[k_f w_min^2, k_f w_max^2]``.
"""

from __future__ import annotations

import math

import numba
import numpy as np

# --- state layout -------------------------------------------------------------------------
S_POS = 0  # position, world, m (3)
S_VEL = 3  # velocity, world, m/s (3)
S_QUAT = 6  # attitude quaternion body -> world, (w, x, y, z) (4)
S_RATE = 10  # body rates, body frame, rad/s (3)
S_ROTOR = 13  # rotor speeds, rad/s (4)
S_ROTOR_CMD = 17  # rotor speed commands held between controller updates, rad/s (4)
S_YAW_SP = 21  # yaw set-point, rad
S_PHASE = 22  # substeps since the last controller update (integer-valued)
S_ACC = 23  # linear acceleration over the last substep, world, m/s^2 (3)
S_VZ_INT = 26  # vertical velocity-loop integrator, m/s^2
S_SIZE = 27

# --- parameter layout ---------------------------------------------------------------------
P_MASS = 0
P_INERTIA = 1  # (3)
P_ARM = 4
P_KF = 5
P_KM = 6
P_W_MIN = 7
P_W_MAX = 8
P_TAU_UP = 9
P_TAU_DOWN = 10
P_DRAG_LIN = 11  # (3)
P_DRAG_QUAD = 14  # (3)
P_GRAVITY = 17
P_MAX_SPEED = 18
P_MAX_VZ = 19
P_MAX_YAW_RATE = 20
P_TAN_TILT = 21
P_KV_XY = 22
P_KV_Z = 23
P_MAX_AZ = 24
P_KATT_RP = 25
P_KATT_YAW = 26
P_KRATE_RP = 27
P_KRATE_YAW = 28
P_MAX_RATE_RP = 29
P_MAX_RATE_YAW = 30
P_MAX_YAW_ERR = 31
P_DECIMATION = 32
P_KI_Z = 33
P_DT_CTRL = 34  # controller period, s
P_SIZE = 35

# Rotor sign patterns (see the module docstring).
SX = np.array([-1.0, 1.0, 1.0, -1.0])
SY = np.array([-1.0, 1.0, -1.0, 1.0])
SZ = np.array([-1.0, -1.0, 1.0, 1.0])


@numba.njit(cache=True)
def _clip(x, lo, hi):
    return lo if x < lo else (hi if x > hi else x)


@numba.njit(cache=True)
def _wrap(a):
    """Angle wrapped to [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@numba.njit(cache=True)
def _rotation(s, R):
    """Fill ``R`` (3, 3) with the rotation matrix of the quaternion in ``s[S_QUAT:S_QUAT+4]``."""
    w, x, y, z = s[S_QUAT], s[S_QUAT + 1], s[S_QUAT + 2], s[S_QUAT + 3]
    R[0, 0] = 1.0 - 2.0 * (y * y + z * z)
    R[0, 1] = 2.0 * (x * y - w * z)
    R[0, 2] = 2.0 * (x * z + w * y)
    R[1, 0] = 2.0 * (x * y + w * z)
    R[1, 1] = 1.0 - 2.0 * (x * x + z * z)
    R[1, 2] = 2.0 * (y * z - w * x)
    R[2, 0] = 2.0 * (x * z - w * y)
    R[2, 1] = 2.0 * (y * z + w * x)
    R[2, 2] = 1.0 - 2.0 * (x * x + y * y)


@numba.njit(cache=True)
def _drag_body(p, ux, uy, uz):
    """Body drag force D(u) = -c_lin u - c_quad |u| u per body axis, N."""
    return (
        -(p[P_DRAG_LIN] + p[P_DRAG_QUAD] * abs(ux)) * ux,
        -(p[P_DRAG_LIN + 1] + p[P_DRAG_QUAD + 1] * abs(uy)) * uy,
        -(p[P_DRAG_LIN + 2] + p[P_DRAG_QUAD + 2] * abs(uz)) * uz,
    )


@numba.njit(cache=True)
def _controller(s, cmd, p, R):
    """Cascaded velocity -> attitude -> rate controller and mixer; writes ``s[S_ROTOR_CMD:]``."""
    m = p[P_MASS]
    g = p[P_GRAVITY]
    jx, jy, jz = p[P_INERTIA], p[P_INERTIA + 1], p[P_INERTIA + 2]
    vx, vy, vz = s[S_VEL], s[S_VEL + 1], s[S_VEL + 2]

    # Keep the yaw set-point within max_yaw_error of the actual yaw (no wind-up).
    yaw = math.atan2(R[1, 0], R[0, 0])
    e_yaw = _wrap(s[S_YAW_SP] - yaw)
    e_max = p[P_MAX_YAW_ERR]
    if e_yaw > e_max or e_yaw < -e_max:
        s[S_YAW_SP] = _wrap(yaw + _clip(e_yaw, -e_max, e_max))

    # 1. velocity loop with drag feed-forward at the commanded velocity.
    ubx = R[0, 0] * cmd[0] + R[1, 0] * cmd[1] + R[2, 0] * cmd[2]  # R^T v_cmd
    uby = R[0, 1] * cmd[0] + R[1, 1] * cmd[1] + R[2, 1] * cmd[2]
    ubz = R[0, 2] * cmd[0] + R[1, 2] * cmd[1] + R[2, 2] * cmd[2]
    dbx, dby, dbz = _drag_body(p, ubx, uby, ubz)
    ax = p[P_KV_XY] * (cmd[0] - vx) - (R[0, 0] * dbx + R[0, 1] * dby + R[0, 2] * dbz) / m
    ay = p[P_KV_XY] * (cmd[1] - vy) - (R[1, 0] * dbx + R[1, 1] * dby + R[1, 2] * dbz) / m
    # The vertical integrator holds height where the feed-forward is wrong (pressed against a wall);
    # it integrates only while the P term is unsaturated (conditional anti-windup), so steps of the
    # vertical command do not overshoot.
    e_z = cmd[2] - vz
    i_z = s[S_VZ_INT]
    if abs(p[P_KV_Z] * e_z) < 0.25 * p[P_MAX_AZ]:
        i_z = _clip(i_z + p[P_KI_Z] * e_z * p[P_DT_CTRL], -p[P_MAX_AZ], p[P_MAX_AZ])
        s[S_VZ_INT] = i_z
    # The vertical feed-forward uses the drag of the velocity the vehicle has: pushed against a wall
    # it moves at 0, not at the command, and the tilted drag it would have there must not count.
    dvx, dvy, dvz = _drag_body(
        p,
        R[0, 0] * vx + R[1, 0] * vy + R[2, 0] * vz,
        R[0, 1] * vx + R[1, 1] * vy + R[2, 1] * vz,
        R[0, 2] * vx + R[1, 2] * vy + R[2, 2] * vz,
    )
    az = p[P_KV_Z] * e_z + i_z - (R[2, 0] * dvx + R[2, 1] * dvy + R[2, 2] * dvz) / m
    az = _clip(az, -p[P_MAX_AZ], p[P_MAX_AZ])
    ah_max = p[P_TAN_TILT] * min(g, g + az)  # tilt limit
    ah = math.sqrt(ax * ax + ay * ay)
    if ah > ah_max:
        k = ah_max / ah
        ax *= k
        ay *= k

    # 2. thrust vector -> desired attitude and collective thrust.
    tz = az + g
    tn = math.sqrt(ax * ax + ay * ay + tz * tz)
    b3x, b3y, b3z = ax / tn, ay / tn, tz / tn
    thrust = m * (ax * R[0, 2] + ay * R[1, 2] + tz * R[2, 2])  # m t . b3
    cy, sy = math.cos(s[S_YAW_SP]), math.sin(s[S_YAW_SP])
    # b1 = y_c x b3 with y_c = (-sin, cos, 0): b1 stays in the vertical plane of the heading, so
    # the Z-Y-X yaw of Rd is exactly the set-point (PX4 bodyzToAttitude).
    b1x, b1y, b1z = cy * b3z, sy * b3z, -sy * b3y - cy * b3x
    n1 = math.sqrt(b1x * b1x + b1y * b1y + b1z * b1z)
    b1x, b1y, b1z = b1x / n1, b1y / n1, b1z / n1
    b2x, b2y, b2z = b3y * b1z - b3z * b1y, b3z * b1x - b3x * b1z, b3x * b1y - b3y * b1x  # b3 x b1

    # 3. attitude loop: e_R = vee(Rd^T R - R^T Rd) / 2, M = Rd^T R.
    m01 = b1x * R[0, 1] + b1y * R[1, 1] + b1z * R[2, 1]
    m02 = b1x * R[0, 2] + b1y * R[1, 2] + b1z * R[2, 2]
    m10 = b2x * R[0, 0] + b2y * R[1, 0] + b2z * R[2, 0]
    m12 = b2x * R[0, 2] + b2y * R[1, 2] + b2z * R[2, 2]
    m20 = b3x * R[0, 0] + b3y * R[1, 0] + b3z * R[2, 0]
    m21 = b3x * R[0, 1] + b3y * R[1, 1] + b3z * R[2, 1]
    ex, ey, ez = 0.5 * (m21 - m12), 0.5 * (m02 - m20), 0.5 * (m10 - m01)
    r_cmd = cmd[3]
    mr = p[P_MAX_RATE_RP]
    my = p[P_MAX_RATE_YAW]
    wdx = _clip(-p[P_KATT_RP] * ex + R[2, 0] * r_cmd, -mr, mr)
    wdy = _clip(-p[P_KATT_RP] * ey + R[2, 1] * r_cmd, -mr, mr)
    wdz = _clip(-p[P_KATT_YAW] * ez + R[2, 2] * r_cmd, -my, my)

    # 4. rate loop with gyroscopic compensation: tau = J K (w_des - w) + w x J w.
    wx, wy, wz = s[S_RATE], s[S_RATE + 1], s[S_RATE + 2]
    tx = jx * p[P_KRATE_RP] * (wdx - wx) + (wy * jz * wz - wz * jy * wy)
    ty = jy * p[P_KRATE_RP] * (wdy - wy) + (wz * jx * wx - wx * jz * wz)
    tzq = jz * p[P_KRATE_YAW] * (wdz - wz) + (wx * jy * wy - wy * jx * wx)

    # 5. mixer with saturation: roll/pitch, then collective, then yaw.
    kf = p[P_KF]
    f_min = kf * p[P_W_MIN] * p[P_W_MIN]
    f_max = kf * p[P_W_MAX] * p[P_W_MAX]
    d4 = 4.0 * p[P_ARM] / math.sqrt(2.0)
    c4 = 4.0 * p[P_KM]
    rp0 = (SX[0] * tx + SY[0] * ty) / d4
    rp1 = (SX[1] * tx + SY[1] * ty) / d4
    rp2 = (SX[2] * tx + SY[2] * ty) / d4
    rp3 = (SX[3] * tx + SY[3] * ty) / d4
    lo = min(min(rp0, rp1), min(rp2, rp3))
    hi = max(max(rp0, rp1), max(rp2, rp3))
    span = f_max - f_min
    if hi - lo > span:
        k = span / (hi - lo)
        rp0 *= k
        rp1 *= k
        rp2 *= k
        rp3 *= k
        lo *= k
        hi *= k
    base = _clip(_clip(thrust, 4.0 * f_min, 4.0 * f_max) / 4.0, f_min - lo, f_max - hi)
    lam = 1.0
    for i in range(4):
        gi = base + (rp0 if i == 0 else rp1 if i == 1 else rp2 if i == 2 else rp3)
        yi = SZ[i] * tzq / c4
        if yi > 0.0:
            lam = min(lam, (f_max - gi) / yi)
        elif yi < 0.0:
            lam = min(lam, (f_min - gi) / yi)
    lam = max(lam, 0.0)
    for i in range(4):
        gi = base + (rp0 if i == 0 else rp1 if i == 1 else rp2 if i == 2 else rp3)
        fi = _clip(gi + lam * SZ[i] * tzq / c4, f_min, f_max)
        s[S_ROTOR_CMD + i] = math.sqrt(fi / kf)


@numba.njit(cache=True)
def _substep(s, h, a_up, a_down, p, R):
    """Advance the rigid body and rotors by ``h`` seconds (semi-implicit Euler)."""
    m = p[P_MASS]
    jx, jy, jz = p[P_INERTIA], p[P_INERTIA + 1], p[P_INERTIA + 2]
    kf = p[P_KF]
    d = p[P_ARM] / math.sqrt(2.0)

    thrust = 0.0
    tx = 0.0
    ty = 0.0
    tz = 0.0
    for i in range(4):
        w = s[S_ROTOR + i]
        fi = kf * w * w
        thrust += fi
        tx += SX[i] * fi
        ty += SY[i] * fi
        tz += SZ[i] * fi
    tx *= d
    ty *= d
    tz *= p[P_KM]

    vx, vy, vz = s[S_VEL], s[S_VEL + 1], s[S_VEL + 2]
    ubx = R[0, 0] * vx + R[1, 0] * vy + R[2, 0] * vz  # R^T v
    uby = R[0, 1] * vx + R[1, 1] * vy + R[2, 1] * vz
    ubz = R[0, 2] * vx + R[1, 2] * vy + R[2, 2] * vz
    fbx, fby, fbz = _drag_body(p, ubx, uby, ubz)
    fbz += thrust
    ax = (R[0, 0] * fbx + R[0, 1] * fby + R[0, 2] * fbz) / m
    ay = (R[1, 0] * fbx + R[1, 1] * fby + R[1, 2] * fbz) / m
    az = (R[2, 0] * fbx + R[2, 1] * fby + R[2, 2] * fbz) / m - p[P_GRAVITY]
    s[S_ACC] = ax
    s[S_ACC + 1] = ay
    s[S_ACC + 2] = az
    vx += h * ax
    vy += h * ay
    vz += h * az
    s[S_VEL] = vx
    s[S_VEL + 1] = vy
    s[S_VEL + 2] = vz
    s[S_POS] += h * vx
    s[S_POS + 1] += h * vy
    s[S_POS + 2] += h * vz

    # J dw/dt = tau - w x J w
    wx, wy, wz = s[S_RATE], s[S_RATE + 1], s[S_RATE + 2]
    wx_n = wx + h * (tx - (wy * jz * wz - wz * jy * wy)) / jx
    wy_n = wy + h * (ty - (wz * jx * wx - wx * jz * wz)) / jy
    wz_n = wz + h * (tz - (wx * jy * wy - wy * jx * wx)) / jz
    s[S_RATE] = wx_n
    s[S_RATE + 1] = wy_n
    s[S_RATE + 2] = wz_n

    # q <- q (x) exp(w h / 2), renormalised.
    wn = math.sqrt(wx_n * wx_n + wy_n * wy_n + wz_n * wz_n)
    half = 0.5 * wn * h
    if wn > 1e-12:
        c = math.cos(half)
        k = math.sin(half) / wn
    else:
        c = 1.0
        k = 0.5 * h
    dw, dx, dy, dz = c, k * wx_n, k * wy_n, k * wz_n
    qw, qx, qy, qz = s[S_QUAT], s[S_QUAT + 1], s[S_QUAT + 2], s[S_QUAT + 3]
    nw = qw * dw - qx * dx - qy * dy - qz * dz
    nx = qw * dx + qx * dw + qy * dz - qz * dy
    ny = qw * dy - qx * dz + qy * dw + qz * dx
    nz = qw * dz + qx * dy - qy * dx + qz * dw
    qn = math.sqrt(nw * nw + nx * nx + ny * ny + nz * nz)
    s[S_QUAT] = nw / qn
    s[S_QUAT + 1] = nx / qn
    s[S_QUAT + 2] = ny / qn
    s[S_QUAT + 3] = nz / qn

    # First-order motor lag, exact over h for a held command.
    for i in range(4):
        w = s[S_ROTOR + i]
        wc = s[S_ROTOR_CMD + i]
        s[S_ROTOR + i] = w + (wc - w) * (a_up if wc > w else a_down)


@numba.njit(cache=True)
def _lag_factors(h, p):
    """Motor-lag update factors ``1 - exp(-h / tau)`` over a substep ``h``: spinning up, down."""
    return 1.0 - math.exp(-h / p[P_TAU_UP]), 1.0 - math.exp(-h / p[P_TAU_DOWN])


@numba.njit(cache=True)
def clip_command(command, p, out):
    """Clip ``(vx, vy, vz, yaw_rate)`` to the speed limits into ``out`` (horizontal by its norm)."""
    vx, vy = command[0], command[1]
    n = math.sqrt(vx * vx + vy * vy)
    if n > p[P_MAX_SPEED]:
        k = p[P_MAX_SPEED] / n
        vx *= k
        vy *= k
    out[0] = vx
    out[1] = vy
    out[2] = _clip(command[2], -p[P_MAX_VZ], p[P_MAX_VZ])
    out[3] = _clip(command[3], -p[P_MAX_YAW_RATE], p[P_MAX_YAW_RATE])


@numba.njit(cache=True)
def step(state, command, dt, n_sub, p):
    """Advance ``state`` (S_SIZE,) in place by ``dt`` s in ``n_sub`` substeps under ``command``.

    Parameters
    ----------
    state : ndarray (S_SIZE,)
        The vehicle state (layout ``S_*``), modified in place.
    command : ndarray (4,)
        ``(vx, vy, vz, yaw_rate)``, world frame, m/s and rad/s; clipped to the limits in ``p``.
    dt : float
        Duration, s (> 0).
    n_sub : int
        Number of substeps (>= 1); each lasts ``dt / n_sub``.
    p : ndarray (P_SIZE,)
        Packed :class:`QuadrotorParams`.
    """
    h = dt / n_sub
    a_up, a_down = _lag_factors(h, p)
    cmd = np.empty(4)
    clip_command(command, p, cmd)
    R = np.empty((3, 3))
    decimation = int(p[P_DECIMATION])
    phase = int(state[S_PHASE])
    for _ in range(n_sub):
        _rotation(state, R)
        if phase == 0:
            _controller(state, cmd, p, R)
        phase = (phase + 1) % decimation
        state[S_YAW_SP] = _wrap(state[S_YAW_SP] + h * cmd[3])
        _substep(state, h, a_up, a_down, p, R)
    state[S_PHASE] = phase


@numba.njit(cache=True)
def motor_speed_commands(motors, p, state):
    """Rotor speed commands ``state[S_ROTOR_CMD:]`` from normalised ESC inputs ``motors`` (4,).

    The ESC model: rotor speed command ``w_cmd = clip(u, 0, 1) * w_max``, linear in the input
    (0 stops the rotor, 1 is ``max_rotor_speed``); the thrust is then ``k_f w_max^2 u^2``.
    """
    w_max = p[P_W_MAX]
    for i in range(4):
        state[S_ROTOR_CMD + i] = _clip(motors[i], 0.0, 1.0) * w_max


@numba.njit(cache=True)
def step_motors(state, motors, dt, n_sub, p):
    """Advance ``state`` in place by ``dt`` s in ``n_sub`` substeps with the rotors driven directly.

    The motor-level input path: an external flight controller (an autopilot in the loop) sets the
    four ESC inputs and the onboard velocity controller is bypassed; the rigid body, the motor lag
    and the drag are those of :func:`step`.

    Parameters
    ----------
    state : ndarray (S_SIZE,)
        The vehicle state (layout ``S_*``), modified in place.
    motors : ndarray (4,)
        ESC inputs in [0, 1] (clipped), rotor order of ``params.py`` (front-right CCW, rear-left
        CCW, front-left CW, rear-right CW): see :func:`motor_speed_commands`.
    dt : float
        Duration, s (> 0).
    n_sub : int
        Number of substeps (>= 1); each lasts ``dt / n_sub``.
    p : ndarray (P_SIZE,)
        Packed :class:`QuadrotorParams`.
    """
    h = dt / n_sub
    a_up, a_down = _lag_factors(h, p)
    motor_speed_commands(motors, p, state)
    R = np.empty((3, 3))
    for _ in range(n_sub):
        _rotation(state, R)
        _substep(state, h, a_up, a_down, p, R)


@numba.njit(cache=True)
def stand(state, height, p):
    """The landing gear on a level floor; returns whether the vehicle touches it.

    Below ``height`` (m) the centre of mass is lifted back to it and the downward velocity removed.
    Touching with a total rotor thrust of at most the weight, the vehicle stands: level with its
    heading (Z-Y-X yaw) kept, at rest, without body rates.
    """
    if state[S_POS + 2] > height + 1e-9:
        return False
    state[S_POS + 2] = height
    if state[S_VEL + 2] < 0.0:
        state[S_VEL + 2] = 0.0
    thrust = 0.0
    for i in range(4):
        w = state[S_ROTOR + i]
        thrust += p[P_KF] * w * w
    if thrust <= p[P_MASS] * p[P_GRAVITY]:
        qw, qx, qy, qz = state[S_QUAT], state[S_QUAT + 1], state[S_QUAT + 2], state[S_QUAT + 3]
        yaw = math.atan2(2.0 * (qx * qy + qw * qz), 1.0 - 2.0 * (qy * qy + qz * qz))  # R[1, 0], R[0, 0]
        for a in range(3):
            state[S_VEL + a] = 0.0
            state[S_RATE + a] = 0.0
        state[S_QUAT] = math.cos(0.5 * yaw)
        state[S_QUAT + 1] = 0.0
        state[S_QUAT + 2] = 0.0
        state[S_QUAT + 3] = math.sin(0.5 * yaw)
    return True
