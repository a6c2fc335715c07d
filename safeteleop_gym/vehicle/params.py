"""Physical and controller constants of the simulated quadrotor, each with its source.

The airframe is the 3DR Iris of the PX4 SITL (Gazebo classic) model
``PX4-SITL_gazebo-classic/models/iris/iris.sdf.jinja`` (cited below as *Iris SDF*), a 1.5 kg
indoor-capable quadrotor, flown as a symmetric X. The onboard controller follows the structure and
default gains of PX4's multicopter position/attitude controllers (``mc_pos_control``,
``mc_att_control``; cited as *PX4 <PARAM>* with the parameter's default).

Frames and signs
----------------
World frame z up; body frame FLU (x forward, y left, z up); body -> world rotation
``R = Rz(yaw) @ Ry(pitch) @ Rx(roll)``. Hence:

* positive **pitch** tilts the nose **down**; the thrust axis then leans towards +x body, so the
  vehicle accelerates **forward**. Accelerating along +x world at yaw 0 shows a positive pitch;
* positive **roll** lowers the right side (-y); the vehicle accelerates to the **right** (-y);
* positive **yaw** turns counter-clockwise seen from above (nose from +x towards +y).

Rotors (X configuration, viewed from above, PX4 ``quad_x`` numbering from 0)::

        front (+x)
      2 (CW)   0 (CCW)
           \\ /
           / \\
      1 (CCW)  3 (CW)

at body positions ``(+d,-d)``, ``(-d,+d)``, ``(+d,+d)``, ``(-d,-d)`` with ``d = arm_length/sqrt(2)``.
A rotor spinning CCW (angular velocity +z) exerts a reaction torque ``-moment_constant * f`` about
body z.

Braking model (for shields)
---------------------------
Under a zero command the horizontal speed ``v`` first holds for ``t_d = response_delay`` (the
attitude has to swing from leaning forward to leaning back), then falls as
``dv/dt = -(a + beta v)`` while the velocity loop asks for more than the tilt limit allows
(``v > v_s = a / K``), then as ``dv/dt = -v / tau`` to rest. Here ``a = max_horizontal_accel``,
``beta = drag_decel_rate`` (linear drag only: quadratic drag is left out, so the model errs long),
``K = velocity_gain_xy``, ``tau = velocity_time_constant = 1 / (K + beta)``. The distance is::

    d(v0) = v0 t_d + d_sat(v0) + min(v0, v_s) tau
    d_sat = (v0 - v_s) / beta - a t_sat / beta,  t_sat = ln((a + beta v0) / (a + beta v_s)) / beta

(``d_sat = t_sat = 0`` when ``v0 <= v_s``; :meth:`QuadrotorParams.braking_distance`), and the time
to fall below ``v_stop`` is ``t_d + t_sat + tau ln(min(v0, v_s) / v_stop)``
(:meth:`QuadrotorParams.braking_time`).

For the defaults, from 5 m/s (a steady 5 m/s cruise, then a zero command) the model predicts
3.65 m and 2.08 s to below 0.1 m/s; the simulated vehicle stops in 2.93 m (2.94 m on the
diagonal) and is below 0.1 m/s after 1.49 s. From 3 m/s: model 2.08 m, simulation 1.50 m;
from 1 m/s: 0.69 m and 0.49 m. ``tests/safeteleop_gym/vehicle/test_vehicle.py`` holds the
simulation within the model.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import numpy as np

from safeteleop_gym.errors import ConfigError

_VECTOR_FIELDS = ("inertia", "drag_linear", "drag_quadratic")


MAX_RATE_HZ = 100_000.0
"""Highest physics or controller rate, Hz (the simulator integrates ``physics_hz`` steps a second)."""


@dataclass(frozen=True)
class QuadrotorParams:
    """All constants of the quadrotor and its onboard velocity controller (SI units).

    Attributes
    ----------
    mass : float
        Vehicle mass, kg. Iris SDF ``base_link`` mass 1.5.
    inertia : tuple of 3 floats
        Principal moments of inertia ``(Ixx, Iyy, Izz)``, kg m^2. Iris SDF 0.029125, 0.029125,
        0.055225.
    arm_length : float
        Centre of mass to rotor axis, m. The Iris SDF puts the rotors at (+-0.13, +-0.20..0.22) m,
        0.239-0.255 m from the centre; modelled as a symmetric X of 0.25 m.
    hull_radius : float
        Radius of the collision sphere the simulator uses for the hull, m. 0.38 m: the Iris prop
        tips (0.128 m radius, Iris SDF) reach about 0.38 m from the centre, so a prop strike counts
        as a collision.
    motor_constant : float
        Thrust per rotor ``f = motor_constant * omega**2``, N/(rad/s)^2. Iris SDF ``motorConstant``.
    moment_constant : float
        Rotor drag torque per unit thrust, ``tau_z = moment_constant * f``, m. Iris SDF
        ``momentConstant``.
    min_rotor_speed, max_rotor_speed : float
        Rotor speed limits, rad/s. Max: Iris SDF ``maxRotVelocity`` 1100. Min: an idle speed of
        100 rad/s (about 2 % of the hover thrust), the floor an armed ESC keeps.
    motor_time_constant_up, motor_time_constant_down : float
        First-order lag of the rotor speed towards its command when spinning up / down, s.
        Iris SDF ``timeConstantUp`` 0.0125, ``timeConstantDown`` 0.025.
    drag_linear : tuple of 3 floats
        Linear body drag ``-c * v_body`` per body axis, N/(m/s). x, y: the rotor (induced) drag
        of the Iris SDF, ``rotorDragCoefficient`` 1.75e-4 N s/m per rad/s per rotor, at the
        hover speed of 794 rad/s, times 4 rotors: 0.556. z: none (rotor drag acts in the rotor plane).
    drag_quadratic : tuple of 3 floats
        Quadratic body drag ``-c * |v_body| * v_body`` per body axis, N/(m/s)^2: flat-plate
        ``0.5 rho Cd A`` with rho 1.225 kg/m^3, Cd 1, and the Iris SDF collision box
        (0.47 x 0.47 x 0.11 m): side 0.052 m^2 -> 0.032; top 0.221 m^2 -> 0.135.
    gravity : float
        m/s^2.
    max_speed : float
        Largest horizontal speed command (norm of vx, vy), m/s. Commands beyond are clipped.
        5 m/s: the paper's full speed (Mendes & Ventura, Sec. III).
    max_vertical_speed : float
        Largest |vz| command, m/s.
    max_yaw_rate : float
        Largest |yaw rate| command, rad/s (1.75 rad/s, about 100 deg/s).
    max_tilt : float
        Largest tilt of the thrust axis from vertical that the controller commands, rad. 30 deg,
        tighter than PX4 MPC_TILTMAX_AIR (45 deg) for indoor flight.
    velocity_gain_xy, velocity_gain_z : float
        Velocity loop gains, (m/s^2)/(m/s) = 1/s. PX4 MPC_XY_VEL_P_ACC 1.8, MPC_Z_VEL_P_ACC 4.0.
    velocity_integral_gain_z : float
        Vertical velocity-loop integral gain, 1/s^2; half PX4's MPC_Z_VEL_I_ACC (2.0), which with
        our conditional anti-windup keeps a 2 m/s climb step within 0.5 % overshoot. It holds the
        height where the drag feed-forward is wrong, e.g. pressed against a wall at full tilt.
    max_vertical_accel : float
        Clip of the commanded vertical acceleration, m/s^2 (must stay below gravity).
    attitude_gain_roll_pitch, attitude_gain_yaw : float
        Attitude loop gains, (rad/s)/rad. PX4 MC_ROLL_P/MC_PITCH_P 6.5, MC_YAW_P 2.8.
    rate_gain_roll_pitch, rate_gain_yaw : float
        Body-rate loop gains, (rad/s^2)/(rad/s): the commanded angular acceleration per unit rate
        error, applied through the inertia. 20 1/s gives a damping ratio of 0.7 with the 0.025 s
        motor lag (``tau_m s^2 + s + K``); yaw is softer because its torque (rotor drag) is weak.
    max_roll_pitch_rate, max_yaw_body_rate : float
        Body-rate set-point limits, rad/s. PX4 MC_ROLLRATE_MAX 220 deg/s, MC_YAWRATE_MAX 200 deg/s.
    max_yaw_error : float
        The yaw set-point (integrated from the yaw-rate command) is kept within this of the
        actual yaw, rad, so a saturated yaw does not wind up.
    physics_hz : float
        Rigid-body integration rate, Hz (semi-implicit Euler substeps).
    controller_hz : float
        Onboard controller rate, Hz; ``physics_hz / controller_hz`` must be a whole number. The
        rotor commands are held between controller updates.
    """

    mass: float = 1.5
    inertia: tuple[float, float, float] = (0.029125, 0.029125, 0.055225)
    arm_length: float = 0.25
    hull_radius: float = 0.38
    motor_constant: float = 5.84e-6
    moment_constant: float = 0.06
    min_rotor_speed: float = 100.0
    max_rotor_speed: float = 1100.0
    motor_time_constant_up: float = 0.0125
    motor_time_constant_down: float = 0.025
    drag_linear: tuple[float, float, float] = (0.556, 0.556, 0.0)
    drag_quadratic: tuple[float, float, float] = (0.032, 0.032, 0.135)
    gravity: float = 9.81
    max_speed: float = 5.0
    max_vertical_speed: float = 2.0
    max_yaw_rate: float = 1.75
    max_tilt: float = math.radians(30.0)
    velocity_gain_xy: float = 1.8
    velocity_gain_z: float = 4.0
    velocity_integral_gain_z: float = 1.0
    max_vertical_accel: float = 4.0
    attitude_gain_roll_pitch: float = 6.5
    attitude_gain_yaw: float = 2.8
    rate_gain_roll_pitch: float = 20.0
    rate_gain_yaw: float = 10.0
    max_roll_pitch_rate: float = math.radians(220.0)
    max_yaw_body_rate: float = math.radians(200.0)
    max_yaw_error: float = 0.5
    physics_hz: float = 1000.0
    controller_hz: float = 500.0
    _packed: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        for f in fields(self):
            if f.name == "_packed":
                continue
            value = getattr(self, f.name)
            if f.name in _VECTOR_FIELDS:
                try:
                    vec = tuple(float(x) for x in value)
                except (TypeError, ValueError):
                    raise ConfigError(f"{f.name}: must be 3 numbers, got {value!r}") from None
                if len(vec) != 3 or not all(math.isfinite(x) for x in vec):
                    raise ConfigError(f"{f.name}: must be 3 finite numbers, got {value!r}")
                object.__setattr__(self, f.name, vec)
            else:
                try:
                    num = float(value)
                except (TypeError, ValueError):
                    raise ConfigError(f"{f.name}: must be a number, got {value!r}") from None
                if not math.isfinite(num):
                    raise ConfigError(f"{f.name}: must be finite, got {value!r}")
                object.__setattr__(self, f.name, num)
        self._validate()
        object.__setattr__(self, "_packed", self._pack())

    def _validate(self) -> None:
        positive = [
            "mass",
            "arm_length",
            "hull_radius",
            "motor_constant",
            "moment_constant",
            "max_rotor_speed",
            "motor_time_constant_up",
            "motor_time_constant_down",
            "gravity",
            "max_speed",
            "max_vertical_speed",
            "max_yaw_rate",
            "max_tilt",
            "velocity_gain_xy",
            "velocity_gain_z",
            "velocity_integral_gain_z",
            "max_vertical_accel",
            "attitude_gain_roll_pitch",
            "attitude_gain_yaw",
            "rate_gain_roll_pitch",
            "rate_gain_yaw",
            "max_roll_pitch_rate",
            "max_yaw_body_rate",
            "max_yaw_error",
            "physics_hz",
            "controller_hz",
        ]
        for name in positive:
            if not getattr(self, name) > 0:
                raise ConfigError(f"{name}: must be positive, got {getattr(self, name)!r}")
        for name in ("physics_hz", "controller_hz"):  # the simulator steps at these rates
            if not getattr(self, name) <= MAX_RATE_HZ:
                raise ConfigError(f"{name}: must be at most {MAX_RATE_HZ:g} Hz, got {getattr(self, name)!r}")
        if not all(x > 0 for x in self.inertia):
            raise ConfigError(f"inertia: must be 3 positive numbers, got {self.inertia!r}")
        for name in ("drag_linear", "drag_quadratic"):
            if not all(x >= 0 for x in getattr(self, name)):
                raise ConfigError(f"{name}: must be 3 non-negative numbers, got {getattr(self, name)!r}")
        if not 0 <= self.min_rotor_speed < self.max_rotor_speed:
            raise ConfigError(
                f"min_rotor_speed: must be in [0, max_rotor_speed={self.max_rotor_speed}), "
                f"got {self.min_rotor_speed!r}"
            )
        if not self.max_tilt < math.radians(60.0):
            raise ConfigError(f"max_tilt: must be below 60 deg (1.047 rad), got {self.max_tilt!r}")
        if not self.max_vertical_accel < self.gravity:
            raise ConfigError(
                f"max_vertical_accel: must be below gravity={self.gravity}, got {self.max_vertical_accel!r}"
            )
        ratio = self.physics_hz / self.controller_hz
        if ratio < 1 or abs(ratio - round(ratio)) > 1e-9:
            raise ConfigError(
                f"controller_hz: physics_hz/controller_hz must be a whole number >= 1, got {ratio!r}"
            )
        # The thrust the controller may ask for at full tilt and full climb must be available.
        needed = self.mass * (self.gravity + self.max_vertical_accel) / math.cos(self.max_tilt)
        if needed > 0.9 * self.max_thrust:
            raise ConfigError(
                f"max_rotor_speed: total thrust {self.max_thrust:.2f} N leaves no margin over the "
                f"{needed:.2f} N that max_tilt and max_vertical_accel ask for"
            )
        if self.min_rotor_speed >= self.hover_rotor_speed:
            raise ConfigError(f"min_rotor_speed: must be below the hover speed {self.hover_rotor_speed:.1f}")

    def _pack(self) -> np.ndarray:
        # Imported here: the kernel module owns the packed layout, and params must not need numba.
        from safeteleop_gym.vehicle import _kernels as k

        p = np.zeros(k.P_SIZE)
        p[k.P_MASS] = self.mass
        p[k.P_INERTIA : k.P_INERTIA + 3] = self.inertia
        p[k.P_ARM] = self.arm_length
        p[k.P_KF] = self.motor_constant
        p[k.P_KM] = self.moment_constant
        p[k.P_W_MIN] = self.min_rotor_speed
        p[k.P_W_MAX] = self.max_rotor_speed
        p[k.P_TAU_UP] = self.motor_time_constant_up
        p[k.P_TAU_DOWN] = self.motor_time_constant_down
        p[k.P_DRAG_LIN : k.P_DRAG_LIN + 3] = self.drag_linear
        p[k.P_DRAG_QUAD : k.P_DRAG_QUAD + 3] = self.drag_quadratic
        p[k.P_GRAVITY] = self.gravity
        p[k.P_MAX_SPEED] = self.max_speed
        p[k.P_MAX_VZ] = self.max_vertical_speed
        p[k.P_MAX_YAW_RATE] = self.max_yaw_rate
        p[k.P_TAN_TILT] = math.tan(self.max_tilt)
        p[k.P_KV_XY] = self.velocity_gain_xy
        p[k.P_KV_Z] = self.velocity_gain_z
        p[k.P_KI_Z] = self.velocity_integral_gain_z
        p[k.P_DT_CTRL] = 1.0 / self.controller_hz
        p[k.P_MAX_AZ] = self.max_vertical_accel
        p[k.P_KATT_RP] = self.attitude_gain_roll_pitch
        p[k.P_KATT_YAW] = self.attitude_gain_yaw
        p[k.P_KRATE_RP] = self.rate_gain_roll_pitch
        p[k.P_KRATE_YAW] = self.rate_gain_yaw
        p[k.P_MAX_RATE_RP] = self.max_roll_pitch_rate
        p[k.P_MAX_RATE_YAW] = self.max_yaw_body_rate
        p[k.P_MAX_YAW_ERR] = self.max_yaw_error
        p[k.P_DECIMATION] = round(self.physics_hz / self.controller_hz)
        p.setflags(write=False)
        return p

    @property
    def packed(self) -> np.ndarray:
        """The constants as the flat read-only float64 array the step kernels take."""
        return self._packed

    # --- derived quantities --------------------------------------------------------------

    @property
    def max_thrust(self) -> float:
        """Total thrust of all four rotors at ``max_rotor_speed``, N."""
        return 4.0 * self.motor_constant * self.max_rotor_speed**2

    @property
    def thrust_to_weight(self) -> float:
        """``max_thrust / (mass * gravity)`` (1.92 for the defaults)."""
        return self.max_thrust / (self.mass * self.gravity)

    @property
    def hover_rotor_speed(self) -> float:
        """Rotor speed at which four rotors carry the weight, rad/s (794 for the defaults)."""
        return math.sqrt(self.mass * self.gravity / (4.0 * self.motor_constant))

    @property
    def hover_motor_input(self) -> float:
        """ESC input in [0, 1] at which four rotors carry the weight (0.722 for the defaults).

        The motor-level path maps an input ``u`` to the rotor speed ``u * max_rotor_speed``
        (:meth:`Quadrotor.step_motors`), so this is ``hover_rotor_speed / max_rotor_speed``.
        """
        return self.hover_rotor_speed / self.max_rotor_speed

    @property
    def max_horizontal_accel(self) -> float:
        """Largest horizontal acceleration the controller commands in level flight, m/s^2.

        ``gravity * tan(max_tilt)`` (5.66 m/s^2 for the defaults): the thrust axis at ``max_tilt``
        with its vertical component holding the weight. Drag comes out of this when speeding up
        and adds to it when braking.
        """
        return self.gravity * math.tan(self.max_tilt)

    @property
    def drag_decel_rate(self) -> float:
        """Horizontal deceleration per unit speed from linear body drag, 1/s: ``drag_linear_xy / mass``.

        The smaller of the x and y coefficients (0.371 1/s for the defaults); quadratic drag is
        left out, so braking estimates built on it are conservative.
        """
        return min(self.drag_linear[0], self.drag_linear[1]) / self.mass

    @property
    def velocity_time_constant(self) -> float:
        """Time constant of the unsaturated horizontal velocity response, s.

        ``1 / (velocity_gain_xy + drag_decel_rate)`` (0.460 s for the defaults): the velocity
        loop ``dv/dt = K (v_cmd - v) + (D(v_cmd) - D(v)) / m`` linearised in the drag.
        """
        return 1.0 / (self.velocity_gain_xy + self.drag_decel_rate)

    @property
    def response_delay(self) -> float:
        """Equivalent delay between a velocity command and the acceleration it asks for, s.

        The sum of the time constants of the lags below the velocity loop (the usual
        equivalent-delay bound of a cascade of first-order lags): attitude
        ``1/attitude_gain_roll_pitch``, body rate ``1/rate_gain_roll_pitch``, the slower motor
        lag and one controller period (0.231 s for the defaults).
        """
        return (
            1.0 / self.attitude_gain_roll_pitch
            + 1.0 / self.rate_gain_roll_pitch
            + self.motor_time_constant_down
            + 1.0 / self.controller_hz
        )

    def _braking_phases(self, v0: float) -> tuple[float, float, float]:
        """(distance, duration, end speed) of the saturated phase of the braking model from ``v0``."""
        a, k, beta = self.max_horizontal_accel, self.velocity_gain_xy, self.drag_decel_rate
        v_s = a / k  # below this the velocity loop no longer asks for more than a
        if v0 <= v_s:
            return 0.0, 0.0, v0
        if beta * v0 < 1e-9 * a:  # no drag: constant deceleration a
            return (v0 * v0 - v_s * v_s) / (2.0 * a), (v0 - v_s) / a, v_s
        # dv/dt = -(a + beta v): t1 = ln((a + beta v0) / (a + beta v_s)) / beta
        t1 = math.log((a + beta * v0) / (a + beta * v_s)) / beta
        return (v0 - v_s) / beta - a * t1 / beta, t1, v_s

    def braking_distance(self, speed: float) -> float:
        """Distance the vehicle needs to stop from horizontal ``speed`` under a zero command, m.

        The braking model of the module docstring: the speed is held for ``response_delay``,
        then ``dv/dt = -(a + beta v)`` while the velocity loop saturates (``v > a / K``), then
        ``dv/dt = -v / velocity_time_constant`` integrated to rest; ``a = max_horizontal_accel``,
        ``beta = drag_decel_rate``, ``K = velocity_gain_xy``.

        Parameters
        ----------
        speed : float
            Initial horizontal speed, m/s (its absolute value is used).
        """
        v0 = abs(float(speed))
        d1, _, v1 = self._braking_phases(v0)
        return v0 * self.response_delay + d1 + v1 * self.velocity_time_constant

    def braking_time(self, speed: float, stop_speed: float = 0.1) -> float:
        """Time for the braking model to slow from ``speed`` below ``stop_speed``, s.

        Parameters
        ----------
        speed : float
            Initial horizontal speed, m/s (its absolute value is used).
        stop_speed : float
            Speed counted as stopped, m/s (> 0: the exponential tail never reaches zero).
        """
        if not stop_speed > 0:
            raise ValueError(f"stop_speed: must be positive, got {stop_speed!r}")
        v0 = abs(float(speed))
        if v0 <= stop_speed:
            return 0.0
        _, t1, v1 = self._braking_phases(v0)
        t = self.response_delay + t1
        if v1 > stop_speed:
            t += self.velocity_time_constant * math.log(v1 / stop_speed)
        return t
