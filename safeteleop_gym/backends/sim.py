"""The simulator backend: the numba quadrotor flying through a PyBullet world, with sensor models.

One control period (``dt``) of :class:`SimBackend`:

1. **fly** — :class:`~safeteleop_gym.vehicle.Quadrotor` integrates the held command at
   ``physics_hz``. Far from everything the whole period is one kernel call; when the hull's
   clearance ``c`` could be used up within the period (the travel bound
   ``|v| h + a_max h^2 / 2``, ``a_max`` = thrust-to-mass plus gravity, exceeds ``c + skin``),
   the period is split into chunks that each travel at most ``c + skin`` (never less than one
   physics substep), with a clearance query after each. So the hull centre never moves more
   than a few centimetres past a surface before it is seen: a thin wall cannot be tunnelled.
2. **contacts** — each query returns the obstacles (and the floor) within reach; every one the
   hull penetrates is resolved with ``Quadrotor.resolve_contact(normal, depth)``: the vehicle is
   pushed out and its velocity into the surface removed, so a free-flying vehicle stops at a
   wall. A period with any contact (clearance below ``CONTACT_TOLERANCE``) is a collision;
   ``min_clearance`` is the smallest clearance queried during the period (0 in contact).
3. **sense** — one ``rayTestBatch`` casts the rays of every sonar due for a reading and the
   altimeter's; the sensor models (:mod:`safeteleop_gym.sensors`) turn hits into readings, and a
   :class:`~safeteleop_gym.SensorFrame` is returned.

Randomness: ``reset(seed)`` makes ``numpy.random.default_rng(seed)``; a procedural world is
realized from an integer drawn from it first (or from ``reset(seed, world_seed)``), and every
sensor noise draw follows from it.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from safeteleop_gym import validation
from safeteleop_gym.backends.base import GroundTruth, VehicleBackend
from safeteleop_gym.backends.pybullet_world import PyBulletWorld
from safeteleop_gym.backends.registry import register_backend
from safeteleop_gym.errors import ActionError, ConfigError
from safeteleop_gym.sensor_frame import SensorFrame
from safeteleop_gym.sensors import _kernels
from safeteleop_gym.sensors.inertial import Altimeter, AttitudeSensor, FlowSensor
from safeteleop_gym.sensors.presets import load_sensors
from safeteleop_gym.sensors.sonar import SonarArray
from safeteleop_gym.vehicle import Quadrotor, QuadrotorParams
from safeteleop_gym.worlds import World, load_world

CONTACT_TOLERANCE = 1e-4
"""Hull-to-obstacle distance (m) at or below which the hull touches (a collision)."""
SKIN = 0.02
"""How far (m) past its last known clearance a chunk may carry the hull before the next query."""
QUERY_DISTANCE = 1.0
"""Reach (m) of PyBullet's clearance query; beyond it the exact ``World.distance`` answers."""
RENDER_MODES = ("human", "rgb_array")


def _norm(v: np.ndarray) -> float:
    x, y, z = v.tolist()
    return math.sqrt(x * x + y * y + z * z)


def _params(vehicle: Any, max_speed: float | None) -> QuadrotorParams:
    if vehicle is None:
        params = QuadrotorParams()
    elif isinstance(vehicle, QuadrotorParams):
        params = vehicle
    elif isinstance(vehicle, Mapping):
        names = {f.name for f in dataclasses.fields(QuadrotorParams) if f.init}
        for key in vehicle:
            if key not in names:
                raise ConfigError(f"vehicle.{key}: unknown field; see QuadrotorParams for the fields")
        try:
            params = QuadrotorParams(**vehicle)
        except ConfigError as e:
            raise ConfigError(f"vehicle.{e}") from None
    else:
        raise ConfigError(
            f"vehicle: expected a QuadrotorParams or a dict of its fields, got {type(vehicle).__name__}"
        )
    if max_speed is not None:
        try:
            params = dataclasses.replace(params, max_speed=max_speed)
        except ConfigError as e:
            raise ConfigError(f"max_speed: {str(e).split(': ', 1)[-1]}") from None
    return params


class SimBackend(VehicleBackend):
    """A simulated quadrotor with sonars, altimeter and IMU in a PyBullet world.

    Implements :class:`~safeteleop_gym.backends.base.VehicleBackend`; draws procedural worlds
    (``reset(seed, world_seed)``).

    Parameters
    ----------
    world : World, str or dict
        Anything :func:`~safeteleop_gym.load_world` takes. A procedural world is realized anew
        on every :meth:`reset`.
    sensors : str or dict
        A sensor preset or suite (see :mod:`safeteleop_gym.sensors.presets`).
    dt : float
        Control period, s.
    vehicle : QuadrotorParams or dict, optional
        Vehicle constants (a dict gives :class:`QuadrotorParams` fields to change).
    max_speed : float, optional
        Overrides the vehicle's horizontal speed limit, m/s.
    render_mode : {None, "rgb_array", "human"}
        ``rgb_array``: :meth:`render` returns a chase-camera image (TinyRenderer, headless);
        ``human``: the PyBullet GUI follows the vehicle.
    render_size : (int, int)
        Width and height of ``rgb_array`` images, pixels.

    Attributes
    ----------
    layout : SensorLayout
    dt : float
    world : World
        The concrete world of the current episode.
    params : QuadrotorParams
    command_limits : tuple of 3 floats
        ``(max_speed, max_vertical_speed, max_yaw_rate)``: what an action of 1 means.
    altitude_max : float
        Largest altitude reading, m (the altimeter's ``max_range``; 1.0 without one).
    """

    draws_worlds = True

    def __init__(
        self,
        world: World | str | Mapping[str, Any] = "room",
        sensors: str | Mapping[str, Any] = "paper-sim",
        dt: float = 0.05,
        *,
        vehicle: QuadrotorParams | Mapping[str, Any] | None = None,
        max_speed: float | None = None,
        render_mode: str | None = None,
        render_size: tuple[int, int] = (320, 240),
    ) -> None:
        validation.positive("dt", dt)
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ConfigError(f"render_mode: must be None, 'human' or 'rgb_array', got {render_mode!r}")
        w, h = render_size
        if not (isinstance(w, int) and isinstance(h, int) and w > 0 and h > 0):
            raise ConfigError(f"render_size: must be two positive integers, got {render_size!r}")
        self.template = load_world(world)
        self.world = self.template if not self.template.is_procedural else None
        self.world_seed: int | None = None
        self.layout, self.sensor_config = load_sensors(sensors)
        self.params = _params(vehicle, max_speed)
        self.dt = float(dt)
        self.render_mode = render_mode
        self.render_size = (w, h)
        self.command_limits = (
            self.params.max_speed,
            self.params.max_vertical_speed,
            self.params.max_yaw_rate,
        )
        alt = self.sensor_config.altimeter
        self.altitude_max = alt.max_range if alt is not None else 1.0

        self.vehicle = Quadrotor(self.params)
        self._n_sub = max(1, math.ceil(self.dt * self.params.physics_hz - 1e-9))
        self._h_sub = self.dt / self._n_sub
        self._a_max = self.params.max_thrust / self.params.mass + self.params.gravity
        self._r = self.params.hull_radius

        self.sonars = SonarArray(self.layout, self.sensor_config)
        cfg = self.sensor_config
        self.altimeter = Altimeter(cfg.altimeter) if cfg.altimeter is not None else None
        self.imu = AttitudeSensor(cfg.attitude_noise)
        self.flow = FlowSensor(cfg.flow) if cfg.flow is not None else None
        # Every ray of a frame in one set: the sonars' rows first, the altimeter's last.
        s = self.sonars
        origins, dirs, lengths = [s.origins], [s.directions], [s.lengths]
        if self.altimeter is not None:
            origins.append(self.altimeter.position[None])
            dirs.append(self.altimeter.direction[None])
            lengths.append([self.altimeter.config.max_range])
        self._ray_origins = np.ascontiguousarray(np.concatenate(origins))
        self._ray_dirs = np.ascontiguousarray(np.concatenate(dirs))
        self._ray_lengths = np.ascontiguousarray(np.concatenate(lengths), dtype=np.float64)
        self._starts = np.zeros((len(self._ray_lengths), 3))
        self._ends = np.zeros((len(self._ray_lengths), 3))
        self._cos_inc = np.empty(s.num_rays)
        self._nan3 = np.full(3, np.nan)

        self.geometry = PyBulletWorld(self._r, gui=render_mode == "human", visual=render_mode is not None)
        self._rng = np.random.default_rng()
        self._command = np.zeros(4)
        self._steps = 0
        self._truth: GroundTruth | None = None
        self._frame: SensorFrame | None = None
        self._clearance = math.inf
        self._closed = False

    # --- VehicleBackend ----------------------------------------------------------------------

    def reset(self, seed: int | None = None, world_seed: int | None = None) -> SensorFrame:
        """Start an episode: realize the world (procedural ones), place the vehicle at the start.

        ``seed`` seeds everything random in the episode (see the module docstring); a procedural
        world is drawn from ``world_seed`` when given. The PyBullet bodies are rebuilt only if
        the world's geometry changed.
        """
        self._check_open()
        self._rng = rng = np.random.default_rng(seed)
        if self.template.is_procedural:
            drawn = int(rng.integers(2**63 - 1))  # drawn either way: the noise streams stay put
            self.world_seed = drawn if world_seed is None else int(world_seed)
            self.world = self.template.realize(self.world_seed)
        world = self.world
        assert world is not None
        self.geometry.load(world)
        self._bounds = (world.bounds_min.tolist(), world.bounds_max.tolist())
        self.vehicle.reset(world.start.position, world.start.yaw)
        self._command[:] = 0.0
        self._steps = 0
        self.sonars.reset()
        if self.altimeter is not None:
            self.altimeter.reset()
        clearance, _ = self._query(self.vehicle.position, QUERY_DISTANCE)
        self._clearance = max(clearance, 0.0)
        self._truth = self._ground_truth(clearance <= CONTACT_TOLERANCE, self._clearance)
        self._frame = self._sense(0.0)
        return self._frame

    def send_command(self, command: np.ndarray) -> None:
        """Hold ``(vx, vy, vz, yaw_rate)`` (world frame, m/s, rad/s) for the next period."""
        c = np.asarray(command, dtype=np.float64)
        if c.shape != (4,):
            raise ActionError(f"command: expected shape (4,), got {c.shape}")
        if not np.all(np.isfinite(c)):
            raise ActionError(f"command: must be finite, got {c.tolist()}")
        self._command[:] = c

    def read_frame(self) -> SensorFrame:
        """Fly one period under the held command and return the sensor frame at its end."""
        self._check_open()
        if self._truth is None:
            raise RuntimeError("read_frame: call reset() first")
        collision, min_clearance = self._fly()
        self._steps += 1
        self._truth = self._ground_truth(collision, min_clearance)
        self._frame = self._sense(self._steps * self.dt)
        return self._frame

    def ground_truth(self) -> GroundTruth | None:
        """The true state at the end of the last period (``None`` before the first reset)."""
        return self._truth

    def close(self) -> None:
        """Disconnect PyBullet; calling it twice is harmless."""
        if not self._closed:
            self.geometry.close()
            self._closed = True

    # --- rendering -----------------------------------------------------------------------------

    def render(self) -> np.ndarray | None:
        """``rgb_array``: a (height, width, 3) uint8 chase-camera image; ``human``: update the GUI."""
        self._check_open()
        if self.render_mode is None:
            return None
        q = self.vehicle
        yaw = float(q.attitude[2])
        if self.render_mode == "human":
            self.geometry.show(q.position, q.quaternion, yaw)
            return None
        w, h = self.render_size
        return self.geometry.render_rgb(q.position, q.quaternion, yaw, w, h)

    # --- internals -----------------------------------------------------------------------------

    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError("the backend is closed")

    def _query(self, position: np.ndarray, reach: float) -> tuple[float, list[tuple[np.ndarray, float]]]:
        """Clearance at ``position`` (exact: PyBullet within ``reach``, ``World.distance`` beyond)."""
        clearance, near = self.geometry.closest(position, reach)
        if clearance == math.inf:
            clearance = float(self.world.distance(position)) - self._r
        return clearance, near

    def _resolve(self, near: list[tuple[np.ndarray, float]]) -> None:
        for normal, distance in near:
            if distance < 0.0:
                self.vehicle.resolve_contact(normal, -distance)

    def _fly(self) -> tuple[bool, float]:
        """Integrate one period with contact handling; returns (collision, min clearance)."""
        quad, cmd = self.vehicle, self._command
        c = self._clearance
        speed = _norm(quad.velocity)
        a = self._a_max
        if speed * self.dt + 0.5 * a * self.dt * self.dt <= c + SKIN:
            quad.step(cmd, self.dt)  # cannot reach anything this period
            c, near = self._query(quad.position, QUERY_DISTANCE)
            collision = c <= CONTACT_TOLERANCE
            if c < 0.0:
                self._resolve(near)
            self._clearance = max(c, 0.0)
            return collision, max(c, 0.0)
        collision = False
        min_c = math.inf
        left = self._n_sub
        h = self._h_sub
        while left > 0:
            budget = max(c, 0.0) + SKIN
            # Largest n with speed*t + a t^2/2 <= budget, t = n h: t = (sqrt(v^2 + 2 a b) - v) / a.
            t = (math.sqrt(speed * speed + 2.0 * a * budget) - speed) / a
            n = min(left, max(1, int(t / h)))
            quad.step(cmd, n * h)
            left -= n
            c, near = self._query(quad.position, QUERY_DISTANCE)
            if c <= CONTACT_TOLERANCE:
                collision = True
                self._resolve(near)
            min_c = min(min_c, c)
            speed = _norm(quad.velocity)
        self._clearance = max(c, 0.0)
        return collision, max(min_c, 0.0)

    def _ground_truth(self, collision: bool, min_clearance: float) -> GroundTruth:
        q = self.vehicle
        pos = q.position
        x, y, z = pos.tolist()
        lo, hi = self._bounds
        oob = not (lo[0] <= x <= hi[0] and lo[1] <= y <= hi[1] and lo[2] <= z <= hi[2])
        return GroundTruth(
            position=pos,
            velocity=q.velocity,
            attitude=q.attitude,
            collision=bool(collision),
            min_clearance=float(min_clearance),
            out_of_bounds=oob,
        )

    def _sense(self, t: float) -> SensorFrame:
        q = self.vehicle
        truth = self._truth
        pos = truth.position
        R = q.rotation
        sonars, alt = self.sonars, self.altimeter
        m = sonars.num_rays
        due = sonars.due(t)
        alt_due = alt is not None and alt.due(t)
        starts, ends = self._starts, self._ends
        _kernels.ray_endpoints(self._ray_origins, self._ray_dirs, self._ray_lengths, pos, R, starts, ends)
        if due.all() and (alt is None or alt_due):
            fraction, normal = self.geometry.cast(starts, ends, normals=sonars.needs_incidence)
        else:  # cast only the rays of the sensors due for a reading
            mask = np.zeros(len(starts), dtype=bool)
            mask[:m] = due[sonars.ray_sonar]
            if alt is not None:
                mask[m] = alt_due
            rows = np.flatnonzero(mask)
            fraction = np.ones(len(starts))
            normal = np.zeros((len(starts), 3)) if sonars.needs_incidence else None
            if len(rows):
                f, nrm = self.geometry.cast(starts[rows], ends[rows], normals=sonars.needs_incidence)
                fraction[rows] = f
                if normal is not None:
                    normal[rows] = nrm
        rng = self._rng
        if due.any():
            cos_inc = None
            if normal is not None:
                cos_inc = self._cos_inc
                _kernels.incidence_cosines(starts[:m], ends[:m], normal[:m], cos_inc)
            sonars.update(t, due, fraction[:m], rng, cos_inc)
        altitude = math.nan
        if alt is not None:
            if alt_due:
                f = float(fraction[m])
                alt.update(t, f * alt.config.max_range if f < 1.0 else math.inf, float(R[2, 2]), rng)
            altitude = alt.altitude
        attitude = self.imu.read(truth.attitude, rng)
        if self.flow is not None:
            velocity = self.flow.read(truth.velocity, float(pos[2]) - self.world.floor_z, rng)
        else:
            velocity = self._nan3
        return SensorFrame(
            t=t,
            sonar_range=sonars.range,
            sonar_status=sonars.status,
            altitude=altitude,
            attitude=attitude,
            velocity=velocity,
            layout=self.layout,
        )


register_backend("sim", SimBackend, "the PyBullet simulator: numba rigid body, sonar cones, ground truth")
