"""The industry baseline: PX4 Collision Prevention's bin-based velocity limiting.

A re-implementation of the behaviour of PX4's ``CollisionPrevention`` library in position mode
(velocity set-points, PX4 v1.10-v1.13), from its documentation and source, for our sonar frames:

**Obstacle map.** A ring of ``360 / bin_deg`` body-frame bins (bin 0 straight ahead; angles here
counter-clockwise, as our FLU body frame, where PX4's FRD runs clockwise: a mirror image, the same
rule). Each sideways sonar writes its reading into every bin its horizontal cone spans: a ``VALID``
echo as its distance times the cosine of the sonar's elevation (PX4's tilt compensation), a
``NO_ECHO`` as ``max_range``. Readings at or below ``min_range`` are discarded, as PX4 does. Where
two sonars share a bin, PX4's ``_enterData`` rules pick one (an echo beats an out-of-range reading;
of two echoes, the shorter-range sensor's). Up and down sensors are ignored (CP is horizontal).
A bin whose data is older than ``RANGE_STREAM_TIMEOUT`` (0.5 s) holds no data.

**Set-point limiting.** For the horizontal set-point ``v_sp`` (direction ``u``): first the
direction may be nudged by up to ``cp_guide_ang`` toward a bin with data and room
(``_adaptSetpointDirection``); then every bin ``i`` with data (distance ``d_i`` above the minimum)
and direction ``b_i`` with ``b_i . u > 0`` limits the speed along ``u`` to::

    v_par   = max(0, v . b_i)                                       (current velocity along the bin)
    d_delay = v_par cp_delay  (+ v_par * data age, for an echo)
    s_i     = max(0, d_i - cp_dist - d_delay)                       (room left to stop in)
    v_max_i = min(xy_p s_i, v_jerk(s_i)) / (b_i . u)                if b_i . u > 0.01

with ``v_jerk(s)`` the largest speed from which a jerk-limited deceleration stops within ``s``
(``v^2 + (4 a^2 / j) v - 2 a s = 0``, PX4 ``computeMaxSpeedFromDistance``). The set-point becomes
``u * min(|v_sp|, min_i v_max_i)``. If the set-point's own bin has no data the speed is 0
(unless ``cp_go_no_data``), and with no data in any bin, or no fresh data at all, nothing moves.
Vertical speed and yaw rate pass unchanged.

A no-echo bin counts as an obstacle at ``max_range``, so PX4 never flies faster than it can stop
within what its sensors can see; with 5 m sonars that caps the speed near 2.4 m/s. ArduPilot's
alternative (unknown sectors treated as free, a backup speed inside a margin) is not modelled.

**The margin.** PX4 measures ``CP_DIST`` from the distance sensor, which sits
:attr:`PX4Shield.sensor_offset` out from the centre (0.2 m for ``paper-sim``), while the hull reaches
``r`` (0.38 m) and the decision block keeps its ``margin`` beyond the hull. By default ``cp_dist``
is therefore derived so that PX4 keeps the same hull clearance as the block:
``CP_DIST = margin + r - sensor_offset`` (0.68 m for ``paper-sim``, against PX4's bare 0.5 m,
which leaves only 0.32 m of hull clearance); :attr:`PX4Shield.hull_clearance` states it. Pass
``cp_dist`` to set PX4's own parameter instead.

The other parameters follow PX4's names and defaults: ``CP_DELAY`` 0.4 s, ``CP_GUIDE_ANG`` 30 deg,
``CP_GO_NO_DATA`` 0, ``MPC_XY_P`` 0.95, ``MPC_ACC_HOR`` 3 m/s^2, ``MPC_JERK_MAX`` 8 m/s^3.
"""

from __future__ import annotations

import math

import numpy as np

from safeteleop_gym import validation
from safeteleop_gym.errors import ConfigError
from safeteleop_gym.geometry import rotation
from safeteleop_gym.sensor_frame import SensorFrame, SensorLayout, SonarStatus
from shields.base import Decision, ShieldBase
from shields.decision.active_perception import wrap_angle
from shields.decision.config import DecisionConfig
from shields.reactive import VelocityModel
from shields.registry import register_shield

RANGE_STREAM_TIMEOUT = 0.5
"""Seconds after which a bin's data is stale (PX4 ``RANGE_STREAM_TIMEOUT_US``)."""

_NO_DATA = math.inf


def max_speed_from_distance(jerk: float, accel: float, distance: float) -> float:
    """Largest speed from which a jerk- and acceleration-limited stop fits in ``distance``, m/s.

    Solves ``v^2 + (4 a^2 / j) v - 2 a s = 0`` (PX4 ``math::trajectory::computeMaxSpeedFromDistance``
    with a final speed of 0: constant deceleration ``a`` after a ramp of ``2 a / j``).
    """
    b = 4.0 * accel * accel / jerk
    c = -2.0 * accel * max(0.0, distance)
    return 0.5 * (-b + math.sqrt(b * b - 4.0 * c))


class PX4Shield(ShieldBase):
    """PX4 Collision Prevention (see the module docstring).

    Parameters
    ----------
    layout : SensorLayout
    config : DecisionConfig, optional
        The action scales, ``dt``, and ``margin`` and ``hull_radius`` for the default ``cp_dist``.
    cp_dist : float, optional
        PX4's ``CP_DIST``, m from the sensors; None (default) derives it for the decision block's
        hull clearance (module docstring, "The margin").
    cp_delay, cp_guide_ang_deg, cp_go_no_data, xy_p, acc_hor, jerk_max, bin_deg :
        PX4 parameters (module docstring); seconds, degrees, m/s^2, m/s^3.
    """

    name = "px4"
    knows = "a ring of body-frame distance bins from the sideways sonars' latest readings"

    def __init__(
        self,
        layout: SensorLayout,
        config: DecisionConfig | None = None,
        cp_dist: float | None = None,
        cp_delay: float = 0.4,
        cp_guide_ang_deg: float = 30.0,
        cp_go_no_data: bool = False,
        xy_p: float = 0.95,
        acc_hor: float = 3.0,
        jerk_max: float = 8.0,
        bin_deg: float = 5.0,
    ) -> None:
        super().__init__(layout, DecisionConfig() if config is None else config)
        # The sideways sensors: body azimuth, horizontal half cone, range limits.
        dirs = np.asarray(layout.directions, dtype=np.float64)
        self._sensors = [i for i in range(layout.n) if math.hypot(dirs[i, 0], dirs[i, 1]) >= math.sqrt(0.5)]
        positions = np.asarray(layout.positions, dtype=np.float64)
        offsets = [float(positions[i] @ dirs[i]) for i in self._sensors]
        self.sensor_offset = min(offsets, default=0.0)
        """m: how far out along its direction the nearest-in sideways sensor sits (PX4 measures from it)."""
        if cp_dist is None:
            cp_dist = max(0.0, self.config.margin + self.config.hull_radius - self.sensor_offset)
        for name, value in (
            ("cp_dist", cp_dist),
            ("cp_delay", cp_delay),
            ("cp_guide_ang_deg", cp_guide_ang_deg),
        ):
            validation.non_negative(name, value)
        for name, value in (
            ("xy_p", xy_p),
            ("acc_hor", acc_hor),
            ("jerk_max", jerk_max),
            ("bin_deg", bin_deg),
        ):
            validation.positive(name, value)
        n_bins = 360.0 / bin_deg
        if abs(n_bins - round(n_bins)) > 1e-9 or bin_deg < 1.0:
            raise ConfigError(f"bin_deg: must divide 360 evenly and be >= 1, got {bin_deg!r}")
        self.cp_dist, self.cp_delay = float(cp_dist), float(cp_delay)
        self.guide_bins = int(math.floor(cp_guide_ang_deg / bin_deg))
        self.cp_go_no_data = bool(cp_go_no_data)
        self.xy_p, self.acc_hor, self.jerk_max = float(xy_p), float(acc_hor), float(jerk_max)
        self.bin_deg = float(bin_deg)
        self.n_bins = int(round(n_bins))
        self._bin_dirs_body = np.radians(np.arange(self.n_bins) * self.bin_deg)
        self._min_distance = min((float(layout.min_range[i]) for i in self._sensors), default=0.0)
        self._velocity = VelocityModel(self.config.vehicle.velocity_time_constant)
        self.distances = np.full(self.n_bins, _NO_DATA)
        self.max_ranges = np.zeros(self.n_bins)
        self.stamps = np.full(self.n_bins, -math.inf)
        self.fov = np.zeros(self.n_bins, dtype=bool)
        self._map_stamp = -math.inf

    @property
    def hull_clearance(self) -> float:
        """m: the hull's clearance at ``CP_DIST`` from the nearest sensor, ``CP_DIST + offset - r``."""
        return self.cp_dist + self.sensor_offset - float(self.config.hull_radius)

    # ------------------------------------------------------------------ obstacle map

    def reset(self, frame: SensorFrame) -> None:
        self.distances[:] = _NO_DATA
        self.max_ranges[:] = 0.0
        self.stamps[:] = -math.inf
        self.fov[:] = False
        self._map_stamp = -math.inf
        self._velocity.reset()
        self.last_frame = frame
        self.last_decision = None

    def _enter(self, b: int, sensor_range: float, reading: float) -> bool:
        """PX4 ``_enterData``: whether a reading from a sensor of ``sensor_range`` replaces bin ``b``."""
        d, mr = self.distances[b], self.max_ranges[b]
        if reading < sensor_range:
            return (d < mr and sensor_range <= mr) or d >= mr
        return (d >= mr and sensor_range >= mr) or (d < mr and sensor_range == mr)

    def _add(self, frame: SensorFrame) -> None:
        att = frame.attitude
        if not np.all(np.isfinite(att)):
            return
        rot = rotation(*(float(x) for x in att))
        dirs = np.asarray(self.layout.directions, dtype=np.float64)
        for i in self._sensors:
            status = int(frame.sonar_status[i])
            max_range = float(self.layout.max_range[i])
            if status == SonarStatus.VALID:
                reading = min(float(frame.sonar_range[i]), max_range)
            elif status == SonarStatus.NO_ECHO:
                reading = max_range
            else:
                continue
            if not (math.isfinite(reading) and reading > float(self.layout.min_range[i])):
                continue  # PX4 discards readings at or below the minimum range
            if reading < max_range:
                elevation_z = float((rot @ dirs[i])[2])
                reading *= math.sqrt(max(0.0, 1.0 - elevation_z * elevation_z))
            az = math.degrees(math.atan2(dirs[i, 1], dirs[i, 0])) % 360.0
            half = math.degrees(0.5 * float(self.layout.fov[i]))
            # (+-1e-9: a cone edge on a bin edge, as 15 deg on 5 deg bins, lands in that bin)
            lower = int(math.floor((az - half) / self.bin_deg + 1e-9))
            upper = int(math.floor((az + half) / self.bin_deg + 1e-9))
            lower += 1 if lower < 0 else 0
            upper += 1 if upper < 0 else 0
            for b in range(lower, upper + 1):
                wb = b % self.n_bins
                if self._enter(wb, max_range, reading):
                    self.distances[wb] = reading
                    self.stamps[wb] = frame.t
                    self.max_ranges[wb] = max_range
                    self.fov[wb] = True
            self._map_stamp = max(self._map_stamp, frame.t)

    # ------------------------------------------------------------------ limiting

    def _adapt_direction(self, sp_index: int) -> int:
        """PX4 ``_adaptSetpointDirection``: the bin within the guidance angle with the most room."""
        best_cost, best = math.inf, sp_index
        scale = 100.0  # PX4 works in cm
        for i in range(sp_index - self.guide_bins, sp_index + self.guide_bins + 1):
            mean = 0.0
            for j in (i - 1, i, i + 1):
                d = self.distances[j % self.n_bins]
                mean += self.cp_dist * scale if d == _NO_DATA else d * scale
            mean /= 3.0
            b = i % self.n_bins
            d_b = self.distances[b]
            if d_b == _NO_DATA:
                continue
            cost = self.cp_dist * 50.0 * abs(i - sp_index) - mean - d_b * scale
            if cost < best_cost:
                best_cost, best = cost, b
        return best

    def constrain(self, setpoint: tuple[float, float], velocity: np.ndarray, yaw: float, t: float):
        """The limited horizontal set-point ``(vx, vy)`` and ``(speed limit, bin distance, bin)``."""
        length = math.hypot(*setpoint)
        if t - self._map_stamp >= RANGE_STREAM_TIMEOUT:
            return (0.0, 0.0), (0.0, _NO_DATA, -1)
        stale = t - self.stamps > RANGE_STREAM_TIMEOUT
        self.distances[stale] = _NO_DATA
        if length <= 1e-3:
            return setpoint, (math.inf, _NO_DATA, -1)
        ux, uy = setpoint[0] / length, setpoint[1] / length
        sp_angle = wrap_angle(math.atan2(uy, ux) - yaw) % (2.0 * math.pi)
        sp_index = int(math.floor(math.degrees(sp_angle) / self.bin_deg)) % self.n_bins
        new_index = self._adapt_direction(sp_index)
        if new_index != sp_index:
            ang = yaw + math.radians(new_index * self.bin_deg)
            ux, uy = math.cos(ang), math.sin(ang)
            sp_index = new_index
        vel_max = length
        bin_angles = yaw + self._bin_dirs_body
        for i in range(self.n_bins):
            d = self.distances[i]
            if d == _NO_DATA:
                if i == sp_index and (not self.cp_go_no_data or self.fov[i]):
                    vel_max = 0.0
                continue
            if not d > self._min_distance:
                continue
            bx, by = math.cos(bin_angles[i]), math.sin(bin_angles[i])
            projection = bx * ux + by * uy
            if projection <= 0.0:
                continue
            v_par = max(0.0, velocity[0] * bx + velocity[1] * by)
            delay = v_par * self.cp_delay
            if d < self.max_ranges[i]:
                delay += v_par * (t - self.stamps[i])
            room = max(0.0, d - max(self._min_distance, self.cp_dist) - delay)
            v_bin = min(self.xy_p * room, max_speed_from_distance(self.jerk_max, self.acc_hor, room))
            if projection > 0.01:
                vel_max = min(vel_max, v_bin / projection)
        if not np.any(self.distances != _NO_DATA):
            vel_max = 0.0
        return (ux * vel_max, uy * vel_max), (vel_max, float(self.distances[sp_index]), sp_index)

    def step(self, frame: SensorFrame, pilot_action) -> Decision:
        given, clipped, pilot, fault = self.scales.pilot(pilot_action)
        self._add(frame)
        vc = self._velocity.estimate(frame)
        yaw = float(frame.attitude[2])
        if not math.isfinite(yaw):
            yaw = 0.0
        (vx, vy), (limit, dist, b) = self.constrain((pilot[0], pilot[1]), vc, yaw, frame.t)
        length = math.hypot(pilot[0], pilot[1])
        if length > 1e-3 and limit >= length and b >= 0 and abs(vx - pilot[0]) + abs(vy - pilot[1]) < 1e-9:
            applied = list(clipped)
        else:
            applied = self.scales.action(vx, vy, pilot[2], pilot[3])
            if fault is None:
                applied[2], applied[3] = clipped[2], clipped[3]
        if length <= 1e-3:
            applied = list(clipped)
        level = "none"
        if length > 1e-3 and limit < length - 1e-9:
            level = "slow" if limit > 1e-9 else "stop"
        if fault is not None:
            level = "stop"
        if b < 0 or dist == _NO_DATA:
            cell = "U"
        elif dist >= self.max_ranges[b]:
            cell = "F"
        else:
            cell = "O"
        distance = dist if cell == "O" else math.inf
        v_along = (vc[0] * pilot[0] + vc[1] * pilot[1]) / length if length > 1e-3 else 0.0
        ttc = distance / v_along if v_along > 1e-3 and distance < math.inf else math.inf
        d = Decision(
            level=level,
            overridden=fault is not None or applied != clipped,
            ttc=ttc,
            distance=distance,
            cell=cell,
            pilot_action=given,
            applied_action=np.array(applied, dtype=np.float32),
            fault=fault,
            shield=self.name,
            level_command=level,
            ttc_command=ttc,
            speed_limit=limit if length > 1e-3 else math.inf,
            velocity=vc,
        )
        self._velocity.advance(self.scales.flown(d.applied_action), self.dt)
        return self._remember(frame, d)

    def view_bins(self) -> tuple[np.ndarray, np.ndarray]:
        """Body-frame bin angles (rad, counter-clockwise from forward) and distances (m, inf: no data)."""
        return self._bin_dirs_body.copy(), self.distances.copy()


register_shield("px4", PX4Shield, "PX4 Collision Prevention's bin-based velocity limiting")
