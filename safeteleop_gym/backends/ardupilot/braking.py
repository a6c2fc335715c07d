"""How far ArduCopter in GUIDED takes to stop from a velocity set-point, for the shields' threat levels.

A shield's thresholds come from the distance the vehicle needs to stop after a hover command
(``shields.decision.threat_levels``). Under ArduPilot the autopilot's position controller shapes
every velocity change with a jerk- and acceleration-limited profile (``PSC_JERK_XY``, and in GUIDED
the waypoint acceleration ``WPNAV_ACCEL``), so the distance from speed ``v`` is::

    D(v) = v t_d + v^2 / (2 A) + v A / (2 J)      (v >= A^2 / J: the decel ramps up, holds A, ramps down)
    D(v) = v t_d + v sqrt(v / J)                  (v <  A^2 / J: it never reaches A)

(the S-curve is point-symmetric in time, so its mean speed is ``v / 2`` over its length
``A / J + v / A``, or ``2 sqrt(v / J)``), with ``t_d`` the delay from the env's command to the
autopilot's response (the control period, the set-point stream's period, the autopilot's update,
the vehicle lagging its target).

Measured on the project's Iris-like airframe with ``A = 5 m/s^2``, ``J = 20 m/s^3`` (the defaults
of :func:`~safeteleop_gym.backends.ardupilot.parameters.copter_parameters`): from 2.0 m/s it stops
in 1.20 m, from 5.2 m/s in 4.33 m, i.e. ``t_d`` = 0.28 s and 0.19 s; the model takes 0.3 s and errs
long (1.25 m and 4.60 m).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from safeteleop_gym import validation
from safeteleop_gym.vehicle import QuadrotorParams


@dataclass(frozen=True)
class GuidedBraking:
    """The stopping model of the module docstring, usable as a shield's ``vehicle``.

    Attributes
    ----------
    accel : float
        ``A``, m/s^2 (``WPNAV_ACCEL / 100``).
    jerk : float
        ``J``, m/s^3 (``PSC_JERK_XY``).
    delay : float
        ``t_d``, s.
    velocity_time_constant : float
        ``tau`` of a first-order fit to GUIDED's velocity response, s: what shields that
        dead-reckon the velocity (where a frame has none) assume. 0.6 s: from 5.2 m/s the vehicle
        fell below 0.1 m/s after 2.4 s, ``tau ln(52)``.
    hull_radius, max_yaw_rate : float
        The airframe's (m, rad/s), which a shield also reads from its vehicle.
    """

    accel: float = 5.0
    jerk: float = 20.0
    delay: float = 0.3
    velocity_time_constant: float = 0.6
    hull_radius: float = QuadrotorParams.hull_radius
    max_yaw_rate: float = QuadrotorParams.max_yaw_rate

    def __post_init__(self) -> None:
        for name in ("accel", "jerk", "velocity_time_constant", "hull_radius", "max_yaw_rate"):
            object.__setattr__(self, name, validation.positive(name, getattr(self, name)))
        object.__setattr__(self, "delay", validation.non_negative("delay", self.delay))

    def braking_distance(self, speed: float) -> float:
        """``D(|speed|)``, m (module docstring)."""
        v = abs(float(speed))
        a, j = self.accel, self.jerk
        if v >= a * a / j:
            shaped = v * v / (2.0 * a) + v * a / (2.0 * j)
        else:
            shaped = v * math.sqrt(v / j)
        return v * self.delay + shaped
