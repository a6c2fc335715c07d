"""The simulated quadrotor: a rigid body flown by its onboard velocity controller.

:class:`Quadrotor` holds the state and validates inputs; one :meth:`Quadrotor.step` is one call of
the numba kernel (``_kernels.step``), which runs the controller and integrates at
``params.physics_hz``. The model, the controller and the frames are described in ``params.py``
and ``_kernels.py``.

Example
-------
>>> from safeteleop_gym.vehicle import Quadrotor
>>> quad = Quadrotor()
>>> quad.reset(position=(0.0, 0.0, 1.5))
>>> for _ in range(60):                       # 3 s at 20 Hz, full speed forward
...     quad.step((5.0, 0.0, 0.0, 0.0), 0.05)
>>> bool(quad.velocity[0] > 4.5), bool(quad.attitude[1] > 0)   # nose down while flying forward
(True, True)
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from safeteleop_gym.errors import ActionError
from safeteleop_gym.vehicle import _kernels as k
from safeteleop_gym.vehicle.params import QuadrotorParams


def _finite_array(
    value, n: int, name: str, error: type[ValueError] = ValueError, what: str = ""
) -> np.ndarray:
    """``value`` as a float array of ``n`` finite numbers, else ``error`` naming ``name``."""
    what = f" ({what})" if what else ""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise error(f"{name}: must be {n} numbers{what}, got {value!r}") from None
    if arr.shape != (n,):
        raise error(f"{name}: expected shape ({n},){what}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise error(f"{name}: must be finite, got {arr.tolist()}")
    return arr


def _vector3(value, name: str) -> np.ndarray:
    return _finite_array(value, 3, name)


def _finite_scalar(value, name: str) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: must be a number, got {value!r}") from None
    if not math.isfinite(x):
        raise ValueError(f"{name}: must be finite, got {value!r}")
    return x


class Quadrotor:
    """A quadrotor rigid body with an onboard cascaded velocity controller.

    The vehicle takes velocity commands ``(vx, vy, vz, yaw_rate)`` in the world frame (m/s,
    rad/s), as a PX4 offboard velocity set-point. Horizontal commands are clipped by their
    norm to ``max_speed``, ``vz`` to ``max_vertical_speed``, the yaw rate to ``max_yaw_rate``.
    Accelerating tilts the body (positive pitch = nose down = accelerating forward). Position
    is not controlled: a zero command brakes to a hover and then holds it, without returning.

    Parameters
    ----------
    params : QuadrotorParams, optional
        Physical and controller constants; the Iris-like defaults when omitted.

    Notes
    -----
    The state after :meth:`step` depends only on the state before and the arguments: the same
    sequence of calls gives bit-identical states. A new vehicle starts level and hovering at
    the origin (call :meth:`reset` to place it).
    """

    def __init__(self, params: QuadrotorParams | None = None) -> None:
        if params is None:
            params = QuadrotorParams()
        if not isinstance(params, QuadrotorParams):
            raise TypeError(f"params: expected QuadrotorParams, got {type(params).__name__}")
        self._params = params
        self._p = params.packed
        self._state = np.zeros(k.S_SIZE)
        self._cmd = np.zeros(4)
        self.reset((0.0, 0.0, 0.0))

    @property
    def params(self) -> QuadrotorParams:
        """The constants this vehicle was built with."""
        return self._params

    def reset(
        self,
        position: Sequence[float] | np.ndarray,
        yaw: float = 0.0,
        velocity: Sequence[float] | np.ndarray = (0.0, 0.0, 0.0),
        *,
        rotors_spinning: bool = True,
    ) -> None:
        """Place the vehicle level at ``position`` (m) with heading ``yaw`` (rad) and ``velocity`` (m/s).

        Body rates are zero, the rotors spin at the hover speed (at rest with ``rotors_spinning``
        False: a vehicle standing unarmed), the yaw set-point is ``yaw``.
        """
        pos = _vector3(position, "position")
        vel = _vector3(velocity, "velocity")
        yaw = _finite_scalar(yaw, "yaw")
        s = self._state
        s[:] = 0.0
        s[k.S_POS : k.S_POS + 3] = pos
        s[k.S_VEL : k.S_VEL + 3] = vel
        s[k.S_QUAT] = math.cos(0.5 * yaw)
        s[k.S_QUAT + 3] = math.sin(0.5 * yaw)
        w_hover = self._params.hover_rotor_speed if rotors_spinning else 0.0
        s[k.S_ROTOR : k.S_ROTOR + 4] = w_hover
        s[k.S_ROTOR_CMD : k.S_ROTOR_CMD + 4] = w_hover
        s[k.S_YAW_SP] = math.remainder(yaw, 2.0 * math.pi)

    def step(self, command: Sequence[float] | np.ndarray, dt: float) -> None:
        """Fly ``command`` = ``(vx, vy, vz, yaw_rate)`` (world frame, m/s, rad/s) for ``dt`` seconds.

        The command is clipped to the limits and held for ``dt``; the controller runs at
        ``controller_hz`` and the body is integrated in ``ceil(dt * physics_hz)`` equal substeps,
        all in one kernel call.

        Raises
        ------
        ActionError
            ``command`` is not 4 finite numbers.
        ValueError
            ``dt`` is not a finite positive number.
        """
        cmd = self._cmd
        try:
            arr = command if type(command) is np.ndarray else np.asarray(command, dtype=np.float64)
            if arr.shape != (4,):
                raise ActionError(f"command: expected shape (4,) (vx, vy, vz, yaw_rate), got {arr.shape}")
            cmd[:] = arr
        except ActionError:
            raise
        except (TypeError, ValueError):
            msg = f"command: expected 4 numbers (vx, vy, vz, yaw_rate), got {command!r}"
            raise ActionError(msg) from None
        c0, c1, c2, c3 = cmd.tolist()
        if not (math.isfinite(c0) and math.isfinite(c1) and math.isfinite(c2) and math.isfinite(c3)):
            raise ActionError(f"command: must be finite, got {[c0, c1, c2, c3]}")
        if not (isinstance(dt, (float, int)) and math.isfinite(dt) and dt > 0):
            dt = _finite_scalar(dt, "dt")
            if not dt > 0:
                raise ValueError(f"dt: must be positive, got {dt!r}")
        dt = float(dt)
        n_sub = max(1, math.ceil(dt * self._params.physics_hz - 1e-9))
        k.step(self._state, cmd, dt, n_sub, self._p)

    def step_motors(self, motors: Sequence[float] | np.ndarray, dt: float) -> None:
        """Fly ``dt`` seconds with the four ESC inputs ``motors`` held, the onboard controller bypassed.

        The motor-level input path for an external flight controller (an autopilot in the loop):
        each input in [0, 1] (clipped) sets its rotor's speed command to ``input * max_rotor_speed``
        (rotor order of :attr:`rotor_speeds`); the rigid body is integrated in
        ``ceil(dt * physics_hz)`` substeps (``_kernels.step_motors``).

        Raises
        ------
        ActionError
            ``motors`` is not 4 finite numbers.
        ValueError
            ``dt`` is not a finite positive number.
        """
        arr = _finite_array(motors, 4, "motors", ActionError, "ESC inputs in [0, 1]")
        dt = _finite_scalar(dt, "dt")
        if not dt > 0:
            raise ValueError(f"dt: must be positive, got {dt!r}")
        n_sub = max(1, math.ceil(dt * self._params.physics_hz - 1e-9))
        k.step_motors(self._state, arr, dt, n_sub, self._p)

    def stand(self, height: float) -> bool:
        """The landing gear on a level floor: keep the centre of mass at or above ``height`` (m).

        Below ``height`` the vehicle is lifted back to it and its downward velocity removed. While
        it touches the floor and its rotors cannot lift it (total thrust at most the weight) it
        stands: level with its heading kept, at rest, without body rates (the gear's friction).
        Returns whether it touches the floor (``_kernels.stand``).
        """
        return bool(k.stand(self._state, _finite_scalar(height, "height"), self._p))

    def resolve_contact(self, normal: Sequence[float] | np.ndarray, penetration: float) -> None:
        """Push the vehicle out of an obstacle and stop its motion into it.

        Moves the position by ``penetration`` (m, >= 0) along ``normal`` (pointing out of the
        obstacle; normalised here) and removes the velocity component into the obstacle
        (a perfectly inelastic, frictionless contact). Attitude and rotors are untouched.
        """
        n = _vector3(normal, "normal")
        norm = float(np.linalg.norm(n))
        if not norm > 1e-12:
            raise ValueError(f"normal: must be a non-zero vector, got {n.tolist()}")
        n /= norm
        depth = _finite_scalar(penetration, "penetration")
        if depth < 0:
            raise ValueError(f"penetration: must be >= 0, got {depth!r}")
        s = self._state
        s[k.S_POS : k.S_POS + 3] += depth * n
        vel = s[k.S_VEL : k.S_VEL + 3]
        v_n = float(vel @ n)
        if v_n < 0.0:
            vel -= v_n * n

    @property
    def state(self) -> np.ndarray:
        """The live state array (layout ``_kernels.S_*``), for kernels that advance it in place."""
        return self._state

    # --- read-only views of the state (copies) ----------------------------------------------

    @property
    def position(self) -> np.ndarray:
        """Centre of mass, world frame, m (3,)."""
        return self._state[k.S_POS : k.S_POS + 3].copy()

    @property
    def velocity(self) -> np.ndarray:
        """Velocity, world frame, m/s (3,)."""
        return self._state[k.S_VEL : k.S_VEL + 3].copy()

    @property
    def acceleration(self) -> np.ndarray:
        """Linear acceleration over the last physics substep, world frame, m/s^2 (3,)."""
        return self._state[k.S_ACC : k.S_ACC + 3].copy()

    @property
    def quaternion(self) -> np.ndarray:
        """Attitude quaternion body -> world, ``(w, x, y, z)`` (4,)."""
        return self._state[k.S_QUAT : k.S_QUAT + 4].copy()

    @property
    def rotation(self) -> np.ndarray:
        """Rotation matrix body -> world, ``Rz(yaw) @ Ry(pitch) @ Rx(roll)`` (3, 3)."""
        R = np.empty((3, 3))
        k._rotation(self._state, R)
        return R

    @property
    def attitude(self) -> np.ndarray:
        """``(roll, pitch, yaw)``, rad (3,): Z-Y-X Euler angles of :attr:`rotation`.

        Positive pitch is nose down (accelerating forward), positive roll right side down.
        """
        R = self.rotation
        roll = math.atan2(R[2, 1], R[2, 2])
        pitch = math.atan2(-R[2, 0], math.hypot(R[2, 1], R[2, 2]))
        yaw = math.atan2(R[1, 0], R[0, 0])
        return np.array([roll, pitch, yaw])

    @property
    def tilt(self) -> float:
        """Angle between the body z axis (thrust) and the world vertical, rad."""
        x, y = self._state[k.S_QUAT + 1], self._state[k.S_QUAT + 2]
        return math.acos(max(-1.0, min(1.0, 1.0 - 2.0 * (x * x + y * y))))  # R[2, 2] = cos(tilt)

    @property
    def body_rates(self) -> np.ndarray:
        """Angular velocity in the body frame (about x forward, y left, z up), rad/s (3,)."""
        return self._state[k.S_RATE : k.S_RATE + 3].copy()

    @property
    def rotor_speeds(self) -> np.ndarray:
        """Rotor speeds, rad/s (4,), in the order front-right, rear-left, front-left, rear-right."""
        return self._state[k.S_ROTOR : k.S_ROTOR + 4].copy()
