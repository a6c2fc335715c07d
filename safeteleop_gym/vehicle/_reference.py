"""Plain-numpy reference of the quadrotor step in ``_kernels.py``, written with vectors and matrices.

Slow (numpy overhead on 3-vectors) and meant only to check the kernel: ``step`` here and
``_kernels.step`` take the same arguments and must agree to rounding. The model and the
controller are described in the ``_kernels`` module docstring.
"""

from __future__ import annotations

import numpy as np

from safeteleop_gym.vehicle._kernels import (
    P_ARM,
    P_DECIMATION,
    P_DRAG_LIN,
    P_DRAG_QUAD,
    P_DT_CTRL,
    P_GRAVITY,
    P_INERTIA,
    P_KATT_RP,
    P_KATT_YAW,
    P_KF,
    P_KI_Z,
    P_KM,
    P_KRATE_RP,
    P_KRATE_YAW,
    P_KV_XY,
    P_KV_Z,
    P_MASS,
    P_MAX_AZ,
    P_MAX_RATE_RP,
    P_MAX_RATE_YAW,
    P_MAX_SPEED,
    P_MAX_VZ,
    P_MAX_YAW_ERR,
    P_MAX_YAW_RATE,
    P_TAN_TILT,
    P_TAU_DOWN,
    P_TAU_UP,
    P_W_MAX,
    P_W_MIN,
    S_ACC,
    S_PHASE,
    S_POS,
    S_QUAT,
    S_RATE,
    S_ROTOR,
    S_ROTOR_CMD,
    S_VEL,
    S_VZ_INT,
    S_YAW_SP,
)

E_Z = np.array([0.0, 0.0, 1.0])


def rotation(q: np.ndarray) -> np.ndarray:
    """Rotation matrix (body -> world) of the unit quaternion ``q = (w, x, y, z)``."""
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a (x) b`` of quaternions ``(w, x, y, z)``."""
    aw, av = a[0], a[1:]
    bw, bv = b[0], b[1:]
    return np.concatenate(([aw * bw - av @ bv], aw * bv + bw * av + np.cross(av, bv)))


def wrap(a: float) -> float:
    """Angle wrapped to [-pi, pi)."""
    return (a + np.pi) % (2 * np.pi) - np.pi


def _allocation(p: np.ndarray) -> np.ndarray:
    """Matrix A with ``(T, tau_x, tau_y, tau_z) = A f`` for rotor thrusts ``f`` (4,)."""
    d = p[P_ARM] / np.sqrt(2.0)
    return np.array(
        [
            [1.0, 1.0, 1.0, 1.0],
            d * np.array([-1.0, 1.0, 1.0, -1.0]),
            d * np.array([-1.0, 1.0, -1.0, 1.0]),
            p[P_KM] * np.array([-1.0, -1.0, 1.0, 1.0]),
        ]
    )


def _drag(p: np.ndarray, u: np.ndarray) -> np.ndarray:
    c_lin = p[P_DRAG_LIN : P_DRAG_LIN + 3]
    c_quad = p[P_DRAG_QUAD : P_DRAG_QUAD + 3]
    return -(c_lin + c_quad * np.abs(u)) * u


def clip_command(command: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Clip ``(vx, vy, vz, yaw_rate)`` to the speed limits (horizontal by its norm)."""
    cmd = np.array(command, dtype=np.float64)
    n = np.hypot(cmd[0], cmd[1])
    if n > p[P_MAX_SPEED]:
        cmd[:2] *= p[P_MAX_SPEED] / n
    cmd[2] = np.clip(cmd[2], -p[P_MAX_VZ], p[P_MAX_VZ])
    cmd[3] = np.clip(cmd[3], -p[P_MAX_YAW_RATE], p[P_MAX_YAW_RATE])
    return cmd


def mixer(u: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Rotor speed commands (4,) for wrench ``u = (T, tau_x, tau_y, tau_z)``, with saturation.

    Roll/pitch are kept (scaled down only if their spread exceeds the thrust range), the
    collective is shifted to fit them, and yaw is scaled down to what is left.
    """
    kf = p[P_KF]
    f_min, f_max = kf * p[P_W_MIN] ** 2, kf * p[P_W_MAX] ** 2
    A_inv = np.linalg.inv(_allocation(p))  # columns: T, tau_x, tau_y, tau_z
    rp = A_inv[:, 1:3] @ u[1:3]
    yw = A_inv[:, 3] * u[3]
    spread = rp.max() - rp.min()
    if spread > f_max - f_min:
        rp = rp * ((f_max - f_min) / spread)
    base = np.clip(np.clip(u[0], 4 * f_min, 4 * f_max) / 4, f_min - rp.min(), f_max - rp.max())
    g = base + rp
    with np.errstate(divide="ignore", invalid="ignore"):
        room = np.where(yw > 0, (f_max - g) / yw, np.where(yw < 0, (f_min - g) / yw, np.inf))
    lam = max(min(1.0, room.min()), 0.0)
    f = np.clip(g + lam * yw, f_min, f_max)
    return np.sqrt(f / kf)


def controller(s: np.ndarray, cmd: np.ndarray, p: np.ndarray) -> None:
    """Velocity -> attitude -> rate controller and mixer; writes the rotor commands into ``s``."""
    m, g = p[P_MASS], p[P_GRAVITY]
    J = p[P_INERTIA : P_INERTIA + 3]
    R = rotation(s[S_QUAT : S_QUAT + 4])
    v = s[S_VEL : S_VEL + 3]
    w = s[S_RATE : S_RATE + 3]

    yaw = np.arctan2(R[1, 0], R[0, 0])
    e_yaw = wrap(s[S_YAW_SP] - yaw)
    if abs(e_yaw) > p[P_MAX_YAW_ERR]:
        s[S_YAW_SP] = wrap(yaw + np.clip(e_yaw, -p[P_MAX_YAW_ERR], p[P_MAX_YAW_ERR]))

    # velocity loop with drag feed-forward
    gains = np.array([p[P_KV_XY], p[P_KV_XY], p[P_KV_Z]])
    a = gains * (cmd[:3] - v) - R @ _drag(p, R.T @ cmd[:3]) / m
    a[2] = gains[2] * (cmd[2] - v[2]) - (R @ _drag(p, R.T @ v))[2] / m  # vertical: drag at v
    e_z = cmd[2] - v[2]
    if abs(p[P_KV_Z] * e_z) < 0.25 * p[P_MAX_AZ]:  # conditional anti-windup
        s[S_VZ_INT] = np.clip(s[S_VZ_INT] + p[P_KI_Z] * e_z * p[P_DT_CTRL], -p[P_MAX_AZ], p[P_MAX_AZ])
    a[2] += s[S_VZ_INT]
    a[2] = np.clip(a[2], -p[P_MAX_AZ], p[P_MAX_AZ])
    ah_max = p[P_TAN_TILT] * min(g, g + a[2])
    ah = np.hypot(a[0], a[1])
    if ah > ah_max:
        a[:2] *= ah_max / ah

    # desired attitude and collective
    t = a + g * E_Z
    b3 = t / np.linalg.norm(t)
    thrust = m * t @ R[:, 2]
    y_c = np.array([-np.sin(s[S_YAW_SP]), np.cos(s[S_YAW_SP]), 0.0])
    b1 = np.cross(y_c, b3)
    b1 /= np.linalg.norm(b1)
    Rd = np.column_stack((b1, np.cross(b3, b1), b3))

    # attitude loop
    M = Rd.T @ R
    S = M - M.T
    e_R = 0.5 * np.array([S[2, 1], S[0, 2], S[1, 0]])
    k_att = np.array([p[P_KATT_RP], p[P_KATT_RP], p[P_KATT_YAW]])
    w_max = np.array([p[P_MAX_RATE_RP], p[P_MAX_RATE_RP], p[P_MAX_RATE_YAW]])
    w_des = np.clip(-k_att * e_R + R.T @ E_Z * cmd[3], -w_max, w_max)

    # rate loop
    k_rate = np.array([p[P_KRATE_RP], p[P_KRATE_RP], p[P_KRATE_YAW]])
    tau = J * k_rate * (w_des - w) + np.cross(w, J * w)

    s[S_ROTOR_CMD : S_ROTOR_CMD + 4] = mixer(np.concatenate(([thrust], tau)), p)


def substep(s: np.ndarray, h: float, p: np.ndarray) -> None:
    """Advance the rigid body and rotors by ``h`` s (semi-implicit Euler), in place."""
    m, g = p[P_MASS], p[P_GRAVITY]
    J = p[P_INERTIA : P_INERTIA + 3]
    q = s[S_QUAT : S_QUAT + 4]
    R = rotation(q)
    v = s[S_VEL : S_VEL + 3]
    w = s[S_RATE : S_RATE + 3]
    rotor = s[S_ROTOR : S_ROTOR + 4]

    wrench = _allocation(p) @ (p[P_KF] * rotor**2)
    force_body = _drag(p, R.T @ v) + wrench[0] * E_Z
    acc = R @ force_body / m - g * E_Z
    v_new = v + h * acc
    w_new = w + h * (wrench[1:] - np.cross(w, J * w)) / J

    wn = np.linalg.norm(w_new)
    half = 0.5 * wn * h
    if wn > 1e-12:
        dq = np.concatenate(([np.cos(half)], np.sin(half) / wn * w_new))
    else:
        dq = np.concatenate(([1.0], 0.5 * h * w_new))
    q_new = quat_multiply(q, dq)

    cmd = s[S_ROTOR_CMD : S_ROTOR_CMD + 4]
    tau_m = np.where(cmd > rotor, p[P_TAU_UP], p[P_TAU_DOWN])
    rotor_new = rotor + (cmd - rotor) * (1.0 - np.exp(-h / tau_m))

    s[S_ACC : S_ACC + 3] = acc
    s[S_POS : S_POS + 3] += h * v_new
    s[S_VEL : S_VEL + 3] = v_new
    s[S_RATE : S_RATE + 3] = w_new
    s[S_QUAT : S_QUAT + 4] = q_new / np.linalg.norm(q_new)
    s[S_ROTOR : S_ROTOR + 4] = rotor_new


def step(state: np.ndarray, command: np.ndarray, dt: float, n_sub: int, p: np.ndarray) -> None:
    """Same contract as ``_kernels.step``: advance ``state`` in place by ``dt`` in ``n_sub`` substeps."""
    h = dt / n_sub
    cmd = clip_command(command, p)
    decimation = int(p[P_DECIMATION])
    phase = int(state[S_PHASE])
    for _ in range(n_sub):
        if phase == 0:
            controller(state, cmd, p)
        phase = (phase + 1) % decimation
        state[S_YAW_SP] = wrap(state[S_YAW_SP] + h * cmd[3])
        substep(state, h, p)
    state[S_PHASE] = phase


def motor_speed_commands(motors: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Rotor speed commands (4,) of ESC inputs ``motors``: ``clip(u, 0, 1) * w_max``."""
    return np.clip(np.asarray(motors, dtype=np.float64), 0.0, 1.0) * p[P_W_MAX]


def step_motors(state: np.ndarray, motors: np.ndarray, dt: float, n_sub: int, p: np.ndarray) -> None:
    """Same contract as ``_kernels.step_motors``: the rigid body under directly commanded rotors."""
    h = dt / n_sub
    state[S_ROTOR_CMD : S_ROTOR_CMD + 4] = motor_speed_commands(motors, p)
    for _ in range(n_sub):
        substep(state, h, p)


def stand(state: np.ndarray, height: float, p: np.ndarray) -> bool:
    """Same contract as ``_kernels.stand``: the landing gear on a level floor at ``height``."""
    if state[S_POS + 2] > height + 1e-9:
        return False
    state[S_POS + 2] = height
    state[S_VEL + 2] = max(state[S_VEL + 2], 0.0)
    rotors = state[S_ROTOR : S_ROTOR + 4]
    if p[P_KF] * rotors @ rotors <= p[P_MASS] * p[P_GRAVITY]:
        R = rotation(state[S_QUAT : S_QUAT + 4])
        yaw = np.arctan2(R[1, 0], R[0, 0])
        state[S_VEL : S_VEL + 3] = 0.0
        state[S_RATE : S_RATE + 3] = 0.0
        state[S_QUAT : S_QUAT + 4] = (np.cos(0.5 * yaw), 0.0, 0.0, np.sin(0.5 * yaw))
    return True
