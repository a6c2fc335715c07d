"""A velocity estimate for the motion model: IMU tilt, optical flow and commands in one Kalman filter.

FastSLAM's command-driven motion model integrates the commanded velocity through a first-order
lag of the vehicle's velocity loop. It runs ahead of the vehicle whenever the loop saturates
(a command step asks for more than the tilt limit's acceleration), and it integrates motion that
never happens when the vehicle is held back; summed over an hour that is metres of drift. The
IMU says what the vehicle actually does: a multirotor that holds its height accelerates
horizontally by the tilt of its thrust axis,

    a_xy = (g + a_z) (R e_z)_xy / (R e_z)_z - beta v - gamma |v| v        (thrust along body z)

with ``R`` the attitude (``Rz(yaw) Ry(pitch) Rx(roll)``), ``beta = drag_linear / mass`` and
``gamma = drag_quadratic / mass`` the body drag per unit mass. Integrated alone it random-walks
(attitude noise, thrust not quite ``m g / cos``); the commands through the loop's first-order
model do not, but lag or lead. The filter below fuses them (filterpy's ``KalmanFilter``, one
state per axis, world frame, m/s):

* predict (x, y): ``v' = (1 - beta dt) v + dt a_tilt``  (``F = (1 - beta dt) I``, ``B u = dt a``),
  ``Q = (sigma_accel dt)^2``;
* predict (z): the vertical loop's lag, ``v' = u_z + (v - u_z) exp(-dt / tau_z)``;
* update with the command model's velocity ``v_cmd`` (its own first-order lag of the commands),
  ``R = sigma_command^2``: a weak anchor that keeps the tilt integral from wandering;
* update with optical flow where the frame has it (finite ``frame.velocity``),
  ``R = sigma_flow^2``;
* the contact rule: a sonar that reads within ``contact_margin`` of its minimum range has a
  surface at (or inside) its blind zone, so the vehicle cannot be moving into it. With ``d`` the
  sonar's boresight in the heading frame (``Rz(yaw) d_body``, unit, dimensionless) the estimate
  must satisfy ``d . v <= 0`` (m/s). Where it does not, the state is projected onto the
  constraint's boundary in the metric of its covariance (the constrained Kalman estimate, Simon &
  Chia 2002)::

      K  = P d / (d' P d)                 (s/m: d' P d is in m^2/s^2, P d in m^2/s^2)
      v' = v - K (d . v)                  (m/s)
      P' = P - P d d' P / (d' P d) = (I - K d') P      (m^2/s^2)

  which is the Kalman update with a perfect measurement ``d . v = 0``: ``P'`` stays symmetric
  and positive semi-definite, with no variance left along ``d``; the components the constraint
  does not touch keep what the filter knew (weighted by their correlation with ``d . v``). The
  command model's velocity is clamped the same way (``v_cmd -= d max(d . v_cmd, 0)``): it stands
  for the vehicle's velocity too. Without the rule a vehicle pressed against a wall at full tilt
  reads as accelerating at ``g tan(tilt)`` (the wall's push is invisible to the IMU), and the
  estimate runs to metres per second while the vehicle stands still.

  The heading frame, not the tilted body: the tilt (at most ``max_tilt``) is the velocity loop's
  lean, and what a sideways sonar meets in its blind zone is a wall (normal horizontal), what the
  up and down sonars meet is a ceiling or the floor.
"""

from __future__ import annotations

import math

import numpy as np
from filterpy.kalman import KalmanFilter

from safeteleop_gym.sensor_frame import SensorFrame, SonarStatus

GRAVITY = 9.81


def thrust_axis(attitude) -> tuple[float, float, float]:
    """Third column of ``R = Rz(yaw) Ry(pitch) Rx(roll)``: the body z axis in the world frame."""
    roll, pitch, yaw = (float(a) for a in attitude)
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return (cy * sp * cr + sy * sr, sy * sp * cr - cy * sr, cp * cr)


_PINNED_VARIANCE = 1e-12
"""(m/s)^2: variance along a surface normal at or under which the axis counts as pinned (a sonar
touching before, along the same or the opposite direction, left it at rounding level: dividing by
it would scale the state by 1e12 or more)."""


class VelocityEstimator:
    """Kalman-filtered world velocity from attitude, commands and optical flow (module docstring).

    Parameters
    ----------
    vehicle : QuadrotorParams
        ``mass``, ``drag_linear``, ``drag_quadratic``, ``velocity_time_constant``,
        ``velocity_gain_z``.
    dt : float
        Control period, s.
    sigma_accel : float
        m/s^2, process noise of the tilt acceleration (thrust and drag model error, IMU noise).
    sigma_command : float
        m/s, how far the vehicle's velocity may stray from the command model's.
    sigma_flow : float
        m/s, optical-flow noise.
    contact_margin : float or None
        m: a sonar reading at most this much above its ``min_range`` is a contact (the contact
        rule of the module docstring). 0.05 m is 2.5 times paper-sim's range noise (0.02 m), so
        that a surface inside the blind zone (which reads ``min_range``, or a few cm above it with
        the noise clipped) is always caught. None: no contact rule.
    """

    def __init__(
        self,
        vehicle,
        dt: float,
        sigma_accel: float = 0.3,
        sigma_command: float = 0.6,
        sigma_flow: float = 0.05,
        contact_margin: float | None = 0.05,
    ) -> None:
        for name, value in (
            ("dt", dt),
            ("sigma_accel", sigma_accel),
            ("sigma_command", sigma_command),
            ("sigma_flow", sigma_flow),
        ):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"{name}: must be a positive number, got {value!r}")
        self.dt = float(dt)
        mass = float(vehicle.mass)
        self.beta = float(vehicle.drag_linear[0]) / mass
        self.gamma = float(vehicle.drag_quadratic[0]) / mass
        self.tau = float(vehicle.velocity_time_constant)
        self.tau_z = 1.0 / float(vehicle.velocity_gain_z)
        self.sigma_accel = float(sigma_accel)
        self.sigma_command = float(sigma_command)
        self.sigma_flow = float(sigma_flow)
        if contact_margin is not None and not (
            isinstance(contact_margin, (int, float)) and math.isfinite(contact_margin) and contact_margin >= 0
        ):
            raise ValueError(f"contact_margin: must be a number >= 0 or None, got {contact_margin!r}")
        self.contact_margin = None if contact_margin is None else float(contact_margin)
        self.contacts = 0
        """Sonars whose contact constraint bound the estimate at the last update."""
        kf = KalmanFilter(dim_x=3, dim_z=3, dim_u=3)
        a_z = math.exp(-self.dt / self.tau_z)
        kf.F = np.diag([1.0 - self.beta * self.dt, 1.0 - self.beta * self.dt, a_z])
        kf.B = np.diag([self.dt, self.dt, 1.0 - a_z])
        kf.H = np.eye(3)
        q = (self.sigma_accel * self.dt) ** 2
        kf.Q = np.diag([q, q, q])
        self.kf = kf
        self._r_command = np.eye(3) * self.sigma_command**2
        self._r_flow = np.eye(3) * self.sigma_flow**2
        self.reset()

    def reset(self, velocity=(0.0, 0.0, 0.0)) -> None:
        """Start at ``velocity`` (m/s), known to within the flow noise."""
        self.kf.x = np.array(velocity, dtype=np.float64).reshape(3)
        self.kf.P = np.eye(3) * self.sigma_flow**2
        self.command_velocity = self.kf.x.copy()
        self._axis: tuple[float, float, float] | None = None

    @property
    def velocity(self) -> np.ndarray:
        """The estimate (3,), world frame, m/s."""
        return self.kf.x.copy()

    def update(self, frame: SensorFrame, command) -> np.ndarray:
        """Advance one period: ``command`` (vx, vy, vz) m/s applied over it, ``frame`` closing it.

        Returns the mean velocity over the period (3,), m/s: what a position moves by, divided by ``dt``.
        """
        u = np.asarray(command, dtype=np.float64)[:3]
        v0 = self.kf.x.copy()
        # The command model: the velocity loop as a first-order lag (z through the vertical loop).
        a = math.exp(-self.dt / self.tau)
        a_z = math.exp(-self.dt / self.tau_z)
        vc = self.command_velocity
        vc[:2] = u[:2] + (vc[:2] - u[:2]) * a
        vc[2] = u[2] + (vc[2] - u[2]) * a_z
        axis = thrust_axis(frame.attitude) if np.all(np.isfinite(frame.attitude)) else None
        if axis is not None and axis[2] > 0.2:
            previous = self._axis if self._axis is not None else axis
            # The tilt over the period: the mean of its two ends.
            tx = 0.5 * (axis[0] / axis[2] + previous[0] / previous[2])
            ty = 0.5 * (axis[1] / axis[2] + previous[1] / previous[2])
            accel_z = (u[2] - v0[2]) * (1.0 - a_z) / self.dt
            lift = GRAVITY + accel_z
            speed = math.hypot(v0[0], v0[1])
            ctrl = np.array(
                [lift * tx - self.gamma * speed * v0[0], lift * ty - self.gamma * speed * v0[1], u[2]]
            )
            self.kf.predict(u=ctrl)
            self._axis = axis
        else:  # no attitude: the command model alone carries the horizontal estimate
            self.kf.predict(u=np.array([0.0, 0.0, u[2]]))
            self.kf.x[:2] = vc[:2]
        self.kf.update(vc.copy(), R=self._r_command)
        flow = np.asarray(frame.velocity, dtype=np.float64)
        if flow.shape == (3,) and np.all(np.isfinite(flow)):
            self.kf.update(flow, R=self._r_flow)
        self.contacts = self._contact(frame) if self.contact_margin is not None else 0
        return 0.5 * (v0 + self.kf.x)

    def _contact(self, frame: SensorFrame) -> int:
        """Apply the contact rule (module docstring) for every sonar at its minimum range; the count."""
        layout = frame.layout
        ranges = frame.sonar_range
        status = frame.sonar_status
        touching = (status == SonarStatus.VALID) & (ranges <= layout.min_range + self.contact_margin)
        if not touching.any():
            return 0
        yaw = float(frame.attitude[2])
        if not math.isfinite(yaw):
            return 0
        c, s = math.cos(yaw), math.sin(yaw)
        bound = 0
        x, P = self.kf.x, self.kf.P
        vc = self.command_velocity
        for i in np.flatnonzero(touching):
            bx, by, bz = (float(b) for b in layout.directions[i])
            d = np.array([c * bx - s * by, s * bx + c * by, bz])  # Rz(yaw) d_body
            into = float(vc @ d)
            if into > 0.0:
                vc -= d * into
            into = float(x @ d)
            if into <= 0.0:
                continue  # not moving into the surface: the inequality holds
            Pd = P @ d
            dPd = float(d @ Pd)
            if dPd > _PINNED_VARIANCE:
                x = x - Pd * (into / dPd)
                P = P - np.outer(Pd, Pd) / dPd
                P = 0.5 * (P + P.T)
            else:  # no variance along d (or a projection before left it at rounding level)
                x = x - d * into
            bound += 1
        self.kf.x, self.kf.P = x, P
        return bound
