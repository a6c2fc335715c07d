"""The vertical governor: floor and ceiling clearance from the range finders that look up and down.

The map's 1 m cells place the floor and a ceiling up to a cell away from where they are, and the
threat levels act along the motion, so a pilot who descends while flying level toward a wall has
the descent passed through (a share of it on every Slow step): the vehicle ratchets down. The
governor bounds the vertical command directly by what the vertical range finders measure,
whatever the level:

* the floor: the altimeter (or a down-facing sonar) gives the height ``h`` of the vehicle's centre
  above the ground; a descent is allowed at most ``v_allow(h - r - m)``;
* a ceiling or an overhang above: an up-facing sonar's echo ``z`` gives the distance
  ``z + offset`` from the centre; a climb is allowed at most ``v_allow(z + offset - r - m)``.

``v_allow(d)`` is the largest vertical speed from which the vehicle stops within ``d`` after a
zero command:

    D_v(v) = v (L + t_d + tau_z) + v^2 / (2 a_v)

with ``L`` the decision latency, ``t_d`` the vehicle's response delay, ``tau_z = 1 /
velocity_gain_z`` the vertical velocity loop's time constant and ``a_v`` its acceleration limit
(``max_vertical_accel``): the speed holds for the delays, then falls at the limit, plus one time
constant of the loop's exponential tail. It errs long.

A range finder whose reading is missing (no echo within range, a dropout, below its minimum range)
leaves the previous bound standing for ``hold`` seconds and then none (``inf``): ``NO_ECHO`` upward
is open space. Below its minimum range a sonar cannot see, so a reading at the minimum range is
taken as the minimum range itself (the obstacle is at least that close).
"""

from __future__ import annotations

import math

import numpy as np

from safeteleop_gym.sensor_frame import SensorFrame, SensorLayout, SonarStatus


class VerticalGovernor:
    """Vertical speed bounds from the altimeter and the up/down sonars (see the module docstring).

    Parameters
    ----------
    layout : SensorLayout
        The sonars; those within 30 deg of straight up or down are used.
    hull_radius, margin : float
        ``r`` and ``m``, m.
    latency : float
        ``L``, s.
    vehicle : QuadrotorParams
        ``response_delay``, ``velocity_gain_z``, ``max_vertical_accel``.
    altimeter_offset : float
        Height of the altimeter below the vehicle's centre, m (the simulated vehicle's: 0.05).
    hold : float
        How long a bound outlives its last reading, s.
    """

    def __init__(
        self,
        layout: SensorLayout,
        hull_radius: float,
        margin: float,
        latency: float,
        vehicle,
        altimeter_offset: float = 0.05,
        hold: float = 0.5,
    ) -> None:
        d = np.asarray(layout.directions, dtype=np.float64)
        self._up = np.flatnonzero(d[:, 2] >= math.cos(math.radians(30.0))).tolist()
        self._down = np.flatnonzero(d[:, 2] <= -math.cos(math.radians(30.0))).tolist()
        self._offset = np.asarray(layout.positions, dtype=np.float64)[:, 2].tolist()
        self._min = np.asarray(layout.min_range, dtype=np.float64).tolist()
        self.clearance = float(hull_radius) + float(margin)
        self.delay = float(latency) + float(vehicle.response_delay) + 1.0 / float(vehicle.velocity_gain_z)
        self.accel = float(vehicle.max_vertical_accel)
        self.altimeter_offset = float(altimeter_offset)
        self.hold = float(hold)
        self.reset()

    def reset(self) -> None:
        """Forget the readings."""
        self.floor = math.inf
        """Distance from the centre down to the floor, m (inf: unknown)."""
        self.ceiling = math.inf
        """Distance from the centre up to the nearest surface above, m (inf: none seen)."""
        self._floor_t = -math.inf
        self._ceiling_t = -math.inf

    def stopping_distance(self, speed: float) -> float:
        """``D_v(v)``, m."""
        v = abs(speed)
        return v * self.delay + v * v / (2.0 * self.accel)

    def allowed_speed(self, distance: float) -> float:
        """The largest ``v`` with ``r + m + D_v(v) <= distance``, m/s (0 within ``r + m``)."""
        d = distance - self.clearance
        if d == math.inf:
            return math.inf
        if not d > 0:
            return 0.0
        # Root of v^2 / (2 a) + v T - d = 0.
        a, t = self.accel, self.delay
        return a * (-t + math.sqrt(t * t + 2.0 * d / a))

    def observe(self, frame: SensorFrame) -> None:
        """Take the newest readings."""
        t = float(frame.t)
        down = math.inf
        alt = float(frame.altitude)
        if math.isfinite(alt) and alt >= 0:
            down = alt + self.altimeter_offset
        # Python ints and floats: a numpy scalar compared with an IntEnum member costs ~10 us.
        status, ranges = frame.sonar_status.tolist(), frame.sonar_range.tolist()
        for s in self._down:
            if status[s] == SonarStatus.VALID and math.isfinite(ranges[s]):
                down = min(down, max(ranges[s], self._min[s]) - self._offset[s])
        if down < math.inf:
            self.floor, self._floor_t = down, t
        elif t - self._floor_t > self.hold:
            self.floor = math.inf
        up = math.inf
        seen = False
        for s in self._up:
            st = status[s]
            if st == SonarStatus.VALID and math.isfinite(ranges[s]):
                up = min(up, max(ranges[s], self._min[s]) + self._offset[s])
                seen = True
            elif st == SonarStatus.NO_ECHO:
                seen = True
        if seen:
            self.ceiling, self._ceiling_t = up, t
        elif t - self._ceiling_t > self.hold:
            self.ceiling = math.inf

    def limit(self, vz: float) -> float:
        """``vz`` (m/s, up positive) within the floor and ceiling bounds."""
        if vz < 0.0:
            return -min(-vz, self.allowed_speed(self.floor))
        if vz > 0.0:
            return min(vz, self.allowed_speed(self.ceiling))
        return 0.0
