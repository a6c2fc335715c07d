"""The project's world and vehicle as an autopilot's physics: motor inputs in, IMU, pose and ranges out.

:class:`MotorPhysics` is the simulator at the motor level, one autopilot tick at a time:

1. **fly** — the four ESC inputs drive :meth:`Quadrotor.step_motors` (the onboard velocity
   controller is bypassed: the autopilot is the controller);
2. **floor** — the landing gear stands on the world's floor (:meth:`Quadrotor.stand`): the floor
   is ground to land on, not an obstacle;
3. **obstacles** — PyBullet's clearance query of the hull sphere against the obstacles (floor
   excluded), asked whenever the distance travelled since the last answer could have used up the
   clearance it gave (every ``SKIN`` of travel within ``QUERY_DISTANCE`` of an obstacle); a
   penetrating contact is resolved with :meth:`Quadrotor.resolve_contact` and counted;
4. **sense** — the sonars (:class:`~safeteleop_gym.sensors.sonar.SonarArray`, with the sensor
   suite's noise, dropout and rate) cast their rays when due; an IMU reading is the true body rate
   and the specific force ``R^T (dv/dt + g e_z)`` over the tick (contacts included).

The autopilot's home (the NED origin it reports positions from) is the point of the floor below the
world's start, where the vehicle stands at reset, facing the start yaw; NED north is world +x.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from safeteleop_gym.backends.ardupilot import _kernels, protocol
from safeteleop_gym.backends.base import GroundTruth
from safeteleop_gym.backends.pybullet_world import PyBulletWorld
from safeteleop_gym.errors import ConfigError
from safeteleop_gym.sensor_frame import SensorLayout, SonarStatus
from safeteleop_gym.sensors import _kernels as sensor_kernels
from safeteleop_gym.sensors.presets import load_sensors
from safeteleop_gym.sensors.sonar import SonarArray
from safeteleop_gym.vehicle import Quadrotor, QuadrotorParams
from safeteleop_gym.worlds import World, load_world

GEAR_HEIGHT = 0.1
"""Height of the centre of mass above the floor when the vehicle stands on its landing gear, m
(the Iris's body sits about 0.1 m above its feet)."""
CONTACT_TOLERANCE = 1e-4
"""Hull-to-obstacle distance (m) at or below which the hull touches (as the simulator counts)."""
SKIN = 0.02
"""Travel (m) between clearance queries near obstacles: the resolution of ``min_clearance``."""
QUERY_DISTANCE = 1.0
"""Reach (m) of PyBullet's clearance query; beyond it the exact ``World.distance`` answers."""
NO_ECHO_MARGIN = 1.0
"""A sonar without an echo reports ``max_range`` plus this (m): ArduPilot's *out of range high*."""


def realize(world: World | str | Mapping[str, Any], seed: int | None) -> tuple[World, np.random.Generator]:
    """The concrete world of ``seed`` and the generator that then seeds the sonars.

    A procedural world is realized from the generator's first draw, as the simulator does.
    """
    template = load_world(world)
    rng = np.random.default_rng(seed)
    return (template.realize(int(rng.integers(2**63 - 1))) if template.is_procedural else template), rng


class MotorPhysics:
    """A world, a vehicle driven at its motors, and its sonars as rangefinders.

    Parameters
    ----------
    world : World, str or dict
        Anything :func:`~safeteleop_gym.load_world` takes; a procedural world is realized from ``seed``.
    sensors : str or dict
        A sensor suite; its sonars become the autopilot's rangefinders, in order (at most
        :data:`protocol.MAX_RANGEFINDERS`).
    vehicle : QuadrotorParams, optional
        The airframe (the defaults: the Iris-like quadrotor of the simulator).
    seed : int, optional
        Seeds the sonar noise and dropouts (and a procedural world).
    pwm_range : (int, int)
        ESC input 0 and 1 in microseconds (``MOT_PWM_MIN``, ``MOT_PWM_MAX``).

    Attributes
    ----------
    collisions : int
        Contacts with an obstacle begun since reset (rising edges).
    min_clearance : float
        Smallest hull-to-obstacle clearance queried since reset, m.
    """

    def __init__(
        self,
        world: World | str | Mapping[str, Any] = "paper-wall",
        sensors: str | Mapping[str, Any] = "paper-sim",
        *,
        vehicle: QuadrotorParams | None = None,
        seed: int | None = None,
        pwm_range: tuple[int, int] = (1000, 2000),
    ) -> None:
        self.world, self._rng = realize(world, seed)
        self.layout: SensorLayout
        self.layout, config = load_sensors(sensors)
        if self.layout.n > protocol.MAX_RANGEFINDERS:
            raise ConfigError(
                f"sensors: ArduPilot's JSON physics carries at most {protocol.MAX_RANGEFINDERS} "
                f"rangefinders, the suite has {self.layout.n} sonars"
            )
        self.params = vehicle if vehicle is not None else QuadrotorParams()
        lo, hi = pwm_range
        if not 0 < lo < hi:
            raise ConfigError(f"pwm_range: must be two increasing positive microseconds, got {pwm_range!r}")
        self._pwm_lo, self._pwm_span = float(lo), float(hi - lo)
        self.vehicle = Quadrotor(self.params)
        self.sonars = SonarArray(self.layout, config)
        self._cos_inc = np.empty(self.sonars.num_rays) if self.sonars.needs_incidence else None
        self.geometry = PyBulletWorld(self.params.hull_radius)
        self.geometry.load(self.world)
        start = self.world.start
        self.home = np.array([start.position[0], start.position[1], self.world.floor_z])
        self.stand_height = self.world.floor_z + GEAR_HEIGHT
        self.takeoff_height = float(start.position[2] - self.world.floor_z)
        """Height of the world's start above the floor: where a flight should climb to, m."""
        self._far_reach = float(np.linalg.norm(self.world.bounds_max - self.world.bounds_min))
        self._g = self.params.gravity
        self._motors = np.zeros(4)
        self._v_before = np.zeros(3)
        self.readings = np.zeros(_kernels.OUT_SIZE)
        """The autopilot's last readings (layout of ``_kernels.measure``)."""
        self.reset()

    def reset(self) -> None:
        """Stand the vehicle on the floor below the world's start, facing its yaw; forget the counts."""
        start = self.world.start
        position = (start.position[0], start.position[1], self.stand_height)
        self.vehicle.reset(position, start.yaw, rotors_spinning=False)
        self.t = 0.0
        self.ticks = 0
        self.sonars.reset()
        self.collisions = 0
        self._in_contact = False
        self._period_contact = False
        self._period_min_clearance = math.inf
        self.min_clearance = math.inf
        self._clearance = self._query()
        self._travel = 0.0
        self._v_before[:] = 0.0
        self.ranges = np.full(self.layout.n, np.nan)
        """The rangefinder values being sent, m (NaN: no data)."""
        self._ranges_text = protocol.encode_ranges(self.ranges)
        self._sense_rangefinders()
        _kernels.measure(self.vehicle.state, self._v_before, 1.0, self.home, self._g, self.readings)

    def place(self, position, yaw: float = 0.0, velocity=(0.0, 0.0, 0.0)) -> None:
        """Put the vehicle at ``position`` (world, m) with ``yaw`` and ``velocity``, rotors at hover.

        For tests and studies that start in the air; the clearance is queried anew and the sonars
        read at the next tick.
        """
        self.vehicle.reset(position, yaw, velocity)
        self._clearance = self._query()
        self._travel = 0.0
        self._v_before[:] = self.vehicle.velocity
        self.sonars.reset()  # every sonar due at once
        self._next_sense = self.t

    # --- one tick ------------------------------------------------------------------------------

    def step(self, pwm: np.ndarray, dt: float) -> bytes:
        """Advance one autopilot tick of ``dt`` s under the servo outputs ``pwm`` (us, uint16 array).

        Returns the state line to send back (:func:`protocol.encode_state`).
        """
        quad = self.vehicle
        state = quad.state
        n_sub = max(1, math.ceil(dt * self.params.physics_hz - 1e-9))
        _kernels.fly(
            state, pwm, self._pwm_lo, self._pwm_span, dt, n_sub, self.params.packed,
            self.stand_height, self._motors, self._v_before,
        )  # fmt: skip
        self.t += dt
        self.ticks += 1
        self._travel += math.sqrt(state[3] * state[3] + state[4] * state[4] + state[5] * state[5]) * dt
        budget = SKIN if self._clearance < QUERY_DISTANCE else self._clearance - QUERY_DISTANCE + SKIN
        if self._travel >= budget:
            self._clearance = self._query()
            self._travel = 0.0
        _kernels.measure(state, self._v_before, dt, self.home, self._g, self.readings)
        if self.t >= self._next_sense:
            self._sense_rangefinders()
        return protocol.encode_state(self.t, self.readings.tolist(), self._ranges_text)

    def _query(self) -> float:
        """Hull clearance to the obstacles now; resolves and counts contacts."""
        pos = self.vehicle.position
        clearance, near = self.geometry.closest(pos, QUERY_DISTANCE, floor=False)
        if clearance == math.inf:  # nothing within reach: how far, for the next query's budget
            clearance, near = self.geometry.closest(pos, self._far_reach, floor=False)
        contact = clearance <= CONTACT_TOLERANCE
        if contact:
            for normal, distance in near:
                if distance < 0.0:
                    self.vehicle.resolve_contact(normal, -distance)
            if not self._in_contact:
                self.collisions += 1
            self._period_contact = True
        self._in_contact = contact
        c = max(clearance, 0.0)
        self.min_clearance = min(self.min_clearance, c)
        self._period_min_clearance = min(self._period_min_clearance, c)
        return c

    def _sense_rangefinders(self) -> None:
        """New readings of the sonars due now, held as ``rng_n`` values (module docstring)."""
        sonars, quad = self.sonars, self.vehicle
        due = sonars.due(self.t)
        if due.any():
            starts, ends = sonars.rays_world(quad.position, quad.rotation)
            fraction, normal = self.geometry.cast(starts, ends, normals=self._cos_inc is not None)
            if self._cos_inc is not None:
                sensor_kernels.incidence_cosines(starts, ends, normal, self._cos_inc)
            sonars.update(self.t, due, fraction, self._rng, self._cos_inc)
            status = sonars.status
            self.ranges = np.where(
                status == SonarStatus.VALID,
                sonars.range,
                np.where(status == SonarStatus.NO_ECHO, self.layout.max_range + NO_ECHO_MARGIN, np.nan),
            )
            self._ranges_text = protocol.encode_ranges(self.ranges)
        self._next_sense = sonars.next_due

    # --- ground truth --------------------------------------------------------------------------

    def take_ground_truth(self) -> GroundTruth:
        """The true state now, with contact and clearance over the ticks since the previous call."""
        quad = self.vehicle
        pos = quad.position
        lo, hi = self.world.bounds_min, self.world.bounds_max
        truth = GroundTruth(
            position=pos,
            velocity=quad.velocity,
            attitude=quad.attitude,
            collision=self._period_contact or self._in_contact,
            min_clearance=min(self._period_min_clearance, self._clearance),
            out_of_bounds=bool(np.any(pos < lo) or np.any(pos > hi)),
        )
        self._period_contact = False
        self._period_min_clearance = math.inf
        return truth

    def summary(self) -> dict[str, Any]:
        """Ground truth of the run: ticks, simulated time, contacts begun, min clearance, position."""
        return {
            "steps": self.ticks,
            "sim_time_s": self.t,
            "collisions": self.collisions,
            "min_clearance_m": None if math.isinf(self.min_clearance) else self.min_clearance,
            "final_position": [float(x) for x in self.vehicle.position],
        }

    def close(self) -> None:
        """Disconnect PyBullet; harmless twice."""
        self.geometry.close()
