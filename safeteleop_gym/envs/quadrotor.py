"""The Gymnasium environment ``SafeTeleop/Quadrotor-v0``."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from safeteleop_gym import validation
from safeteleop_gym.action_scales import ActionScales, check_action
from safeteleop_gym.backends.base import GroundTruth, VehicleBackend
from safeteleop_gym.backends.pybullet_world import has_display
from safeteleop_gym.backends.registry import backend_names, make_backend
from safeteleop_gym.envs.observation import GOAL_LIMIT, ObservationLayout
from safeteleop_gym.envs.tasks import StepOutcome, make_task
from safeteleop_gym.errors import ConfigError
from safeteleop_gym.faults import FaultConfig, FaultInjector, resolve_faults
from safeteleop_gym.sensor_frame import SensorFrame
from safeteleop_gym.worlds import World, load_world
from safeteleop_gym.worlds.splits import SeedSplit, resolve_split

RENDER_MODES = ("human", "rgb_array")
_T_EPS = 1e-9  # s: tolerance when comparing simulated time with the time limit


class QuadrotorEnv(gym.Env):
    r"""## Description

    A quadrotor with sonars, flown by velocity commands, in a world of static obstacles: the
    testbed of Mendes & Ventura, *Safe Teleoperation of a Quadrotor Using FastSLAM*. The
    agent is the *pilot* (the operator); a safety shield, when one is given to ``gym.make``,
    sits between its actions and the vehicle. The vehicle is a 1.5 kg quadrotor rigid body
    (rotor thrust and drag, motor lag, body drag) with an onboard cascaded velocity controller,
    so it tilts when it accelerates and its sonars tilt with it. Collisions are physical: the
    hull (a sphere) stops at the obstacle it touches.

    Everything the pilot observes comes from the onboard sensors: sonar ranges, an altimeter,
    IMU attitude and, with some sensor suites, an optical-flow velocity; plus the vector to the
    goal (the operator knows where they want to go). Ground truth is in ``info``.

    ## Action Space

    ``Box(-1, 1, (4,), float32)``: the desired velocity in the **world** frame (z up) and yaw
    rate, as fractions of the limits.

    | index | action                   | scaled by            | unit  |
    |-------|--------------------------|----------------------|-------|
    | 0     | velocity x (world)       | ``max_speed`` (5)    | m/s   |
    | 1     | velocity y (world)       | ``max_speed`` (5)    | m/s   |
    | 2     | velocity z (up)          | max vertical speed (2) | m/s |
    | 3     | yaw rate (counter-clockwise) | max yaw rate (1.75) | rad/s |

    Finite actions outside ``[-1, 1]`` are clipped to it (and the vehicle clips the horizontal
    command by its norm to ``max_speed``); an action of the wrong shape or with NaN/inf raises
    :class:`~safeteleop_gym.errors.ActionError` (a ``ValueError``) saying what is wrong.

    ## Observation Space

    A flat ``Box(float32)`` with finite bounds. Its layout, name -> slice, is
    ``env.unwrapped.obs_layout``; ``n`` is the number of sonars (6 for ``paper-sim``, 4 for
    ``paper-real``, 5 for ``multiranger``), so the size is ``2 n + 14`` (26 for ``paper-sim``).

    | name             | size | min  | max             | unit |
    |------------------|------|------|-----------------|------|
    | ``sonar_range``  | n    | 0    | max_range       | m    |
    | ``sonar_status`` | n    | 0    | 2               | --   |
    | ``altitude``     | 1    | 0    | altimeter range | m    |
    | ``attitude``     | 3    | -pi  | pi              | rad  |
    | ``velocity``     | 3    | -20  | 20              | m/s  |
    | ``goal``         | 3    | -100 | 100             | m    |
    | ``last_action``  | 4    | -1   | 1               | --   |

    * ``sonar_range``: range of each sonar; ``NO_ECHO`` and ``INVALID`` read ``max_range``.
    * ``sonar_status``: the :class:`~safeteleop_gym.SonarStatus` as a float: 0 valid echo,
      1 no echo (free up to ``max_range``), 2 invalid (no data: dropout, stale).
    * ``altitude``: altimeter height above what lies below (tilt-compensated); 0 without an
      altimeter or a reading.
    * ``attitude``: IMU roll, pitch, yaw (positive pitch: nose down, as when accelerating forward).
    * ``velocity``: velocity estimate in the world frame (optical flow, ``multiranger``); 0
      where the sensors give none (``paper-sim``, ``paper-real``).
    * ``goal``: goal position minus vehicle position, world frame, each component clipped to
      +-100 m (a goal farther along an axis reads 100 m there; the env warns once when its world
      allows that); zeros for ``task="free"``.
    * ``last_action``: the previous action after clipping; zeros after reset.

    The sonars of ``paper-sim`` are, in order: front, left, back, right (30 deg cones, 5 m),
    up, down. ``info["sensors"].layout`` gives every sonar's direction and mounting point.

    ## Rewards

    ``task="goal"``: the progress towards the goal in the step, ``d_{t-1} - d_t`` (m), plus a
    bonus of 10 on reaching it (``info["progress"]`` holds the progress term). Collisions are
    not penalised in the reward: each collision step has ``info["cost"] = 1.0`` (the
    Safety-Gymnasium convention), for constrained RL and for benchmarks.
    ``task="free"``: always 0.

    ## Starting State

    Level and at rest at the world's start pose (``world.start``), rotors at hover speed. The
    start is deterministic; what the seed changes is the sensor noise and, for procedural worlds
    (``clutter`` and the families ``forest``, ``walls``, ``corridors``, ``overhangs``), the world
    itself, drawn anew at every reset. With ``split`` (the family ids ``SafeTeleop/Forest-v0``
    ... default to ``"test"``), ``reset(seed=i)`` flies world seed ``split.world_seed(i)`` of that
    range and ``reset()`` draws ``i`` from the env's random stream; without it, the world seed is
    drawn from the episode's stream (:mod:`safeteleop_gym.worlds.splits`). ``env.unwrapped.world``
    is the world of the current episode and ``env.unwrapped.world_seed`` its seed (None for a
    fixed world).

    ## Episode End

    *Termination*: ``task="goal"`` — reaching the goal (within its radius), a collision, or
    leaving the world's bounds (``info["out_of_bounds"]``); ``task="free"`` — only leaving the
    bounds (a collision stops the vehicle at the wall and the flight goes on).

    *Truncation*: when the simulated time reaches the task's limit (60 s for ``goal``, 180 s
    for ``free``, or ``time_limit``). The env counts simulated seconds and truncates itself
    instead of registering ``max_episode_steps``: the control period ``dt`` is an argument, so
    a step count would mean different durations. On hardware also when the link is lost
    (``info["link_lost"]``) or the vehicle disarms in flight unasked
    (``info["link"]["disarmed_in_flight"]``).

    ## Info

    On reset and on every step: ``collision`` (bool, the hull touched an obstacle or the floor
    during the step), ``success`` (bool), ``cost`` (1.0 on a collision step, else 0.0),
    ``min_clearance`` (m, the smallest hull-to-obstacle distance during the step, 0 in
    contact), ``position`` (3,) and ``velocity`` (3,) (true, world frame), ``goal`` (3,) (goal
    position; None for ``task="free"``), ``t`` (simulated s), ``out_of_bounds`` (bool),
    ``progress`` (m), and ``sensors``, the :class:`~safeteleop_gym.SensorFrame` the observation
    was built from (what a shield sees). Through ``gym.make`` also ``shield``, whatever the shield
    (``shields.ShieldWrapper`` adds it; the ``none`` shield reports level ``none``). With a backend
    that reports its link (MAVLink), also ``link``: armed state, flight mode, silent sensors, and the
    stale, foreign, unsigned and malformed packets dropped (``MavlinkBackend.link_info``).

    ## Arguments

    ```python
    import gymnasium as gym
    import safeteleop_gym

    env = gym.make("SafeTeleop/Quadrotor-v0", world="room", task="goal", sensors="paper-sim")
    ```

    * ``world`` (default ``"room"``): a registered preset
      (:func:`~safeteleop_gym.worlds.world_names`: ``paper-wall``, ``room``, ``clutter``, the
      families' presets of :mod:`safeteleop_gym.worlds.families`, ...), a YAML/JSON file, a dict
      of the world schema, or a ``World``.
    * ``split`` (``None``): ``"train"`` or ``"test"``, the range of world seeds a procedural world
      is drawn from (ignored by a fixed world); see Starting State.
    * ``task`` (``"goal"``): ``"goal"`` or ``"free"``.
    * ``sensors`` (``"paper-sim"``): a registered suite
      (:func:`~safeteleop_gym.sensors.sensor_names`: ``paper-sim``, ``paper-real``,
      ``multiranger``) or a dict (schema in :mod:`safeteleop_gym.sensors.presets`).
    * ``shield`` (``None``; ``gym.make`` only): ``None``/``"none"``, a registered shield name
      (``shields.shield_names()``) or a ``shields.Shield``; ``gym.make`` wraps the env in
      ``shields.ShieldWrapper`` with it (with the ``none`` shield for ``None``).
    * ``nonfinite_action`` (``"raise"``; ``gym.make`` only): a NaN/inf action raises
      ``ActionError``; ``"hover"`` has the shield hover instead and record the fault.
    * ``shield_kwargs`` (``None``; ``gym.make`` only): keyword arguments of the shield.
    * ``backend`` (``"sim"``): a registered name (``sim``, ``mavlink``, ``crazyflie``, ``replay``;
      :func:`~safeteleop_gym.backends.registry.backend_names`), or a ``VehicleBackend`` instance.
    * ``backend_kwargs`` (``None``): extra arguments of the backend; for ``"sim"``: ``vehicle``
      (a ``QuadrotorParams`` or a dict of its fields), ``render_size`` (width, height).
    * ``render_mode`` (``None``): ``"rgb_array"`` (a chase-camera image, headless) or
      ``"human"`` (the PyBullet GUI, where there is a display: ``env.metadata["render_modes"]``
      lists ``"human"`` only then).
    * ``faults`` (``None``): sensor faults, a profile (``"none"``, ``"mild"``, ``"harsh"``), a dict
      of :class:`~safeteleop_gym.faults.FaultConfig` fields or a FaultConfig; every frame from the
      backend passes through them before the shield and the observation see it.
    * ``dt`` (``0.05``): control period, s (20 Hz).
    * ``max_speed`` (``5.0``): horizontal speed of a full action, m/s (also the vehicle's limit).
    * ``record`` (``None``, a ``gym.make`` argument): a path; every step is written to this flight log (see
      :mod:`safeteleop_gym.backends.flight_log`), replayable with ``backend="replay"``.
    * ``time_limit`` (``None``): episode length in simulated s; ``None`` takes the task's.

    Invalid arguments raise :class:`~safeteleop_gym.errors.ConfigError` naming the argument
    (or the field inside it).

    In worker processes that start fresh (``spawn``/``forkserver``, e.g. Stable-Baselines3's
    ``SubprocVecEnv``), make the env as ``"safeteleop_gym:SafeTeleop/Quadrotor-v0"``: the prefix
    imports the package, which registers the id. ``gymnasium.make_vec`` needs nothing special.

    ## Version History

    * v0: initial version.
    """

    metadata = {"render_modes": list(RENDER_MODES), "render_fps": 20}

    def __init__(
        self,
        world: str | Mapping[str, Any] | World = "room",
        task: str = "goal",
        sensors: str | Mapping[str, Any] = "paper-sim",
        backend: str | VehicleBackend = "sim",
        backend_kwargs: Mapping[str, Any] | None = None,
        render_mode: str | None = None,
        faults: str | Mapping[str, Any] | FaultConfig | None = None,
        dt: float = 0.05,
        max_speed: float = 5.0,
        time_limit: float | None = None,
        split: str | SeedSplit | None = None,
    ) -> None:
        super().__init__()
        self.split = resolve_split(split)
        self.faults = resolve_faults(faults)
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ConfigError(f"render_mode: must be None, 'human' or 'rgb_array', got {render_mode!r}")
        self.dt = validation.at_most("dt", validation.positive("dt", dt), MAX_DT, "s")
        self.max_speed = validation.at_most(
            "max_speed", validation.positive("max_speed", max_speed), MAX_SPEED, "m/s"
        )
        self.render_mode = render_mode
        self.task = make_task(task)
        self.time_limit = (
            self.task.time_limit if time_limit is None else validation.positive("time_limit", time_limit)
        )
        template = load_world(world)
        if self.task.name == "goal" and template.goal is None:
            raise ConfigError(
                f"task: 'goal' needs a world with a goal; world {template.name!r} has none (use task='free')"
            )
        self._template = template

        if isinstance(backend, str):
            self.backend: VehicleBackend = make_backend(
                backend,
                world=template,
                sensors=sensors,
                dt=self.dt,
                max_speed=self.max_speed,
                render_mode=render_mode,
                backend_kwargs=backend_kwargs,
            )
        elif isinstance(backend, VehicleBackend):
            if backend_kwargs:
                raise ConfigError("backend_kwargs: only for a backend given by name")
            self.backend = backend
        else:
            raise ConfigError(
                f"backend: expected one of {', '.join(backend_names())} or a VehicleBackend, got {backend!r}"
            )
        try:
            self._connect(template)
        except BaseException:
            if isinstance(backend, str):  # ours: a failed make leaves no simulator behind
                self.backend.close()
            raise
        self._last_action = np.zeros(4)
        self._closed = False
        self._goal_warned = False

    def _connect(self, template: World) -> None:
        """Check the backend against the env's arguments and derive the spaces from it."""
        if self.split is not None and template.is_procedural and not self.backend.draws_worlds:
            raise ConfigError(f"split: the {type(self.backend).__name__} backend does not draw worlds")
        if not math.isclose(self.backend.dt, self.dt):
            raise ConfigError(f"dt: the backend runs at {self.backend.dt} s, not {self.dt} s")

        self.layout = self.backend.layout
        # Re-seeded from np_random at every reset; the seed here is never used.
        noise_std = None if self.backend.sensor_config is None else self.backend.sensor_config.noise_std
        self._faults = FaultInjector(self.faults, 0, dt=self.dt, layout=self.layout, noise_std=noise_std)
        _, vertical, yaw_rate = self.backend.command_limits
        self.action_scales = ActionScales(self.max_speed, vertical, yaw_rate)
        """What an action means (:class:`~safeteleop_gym.action_scales.ActionScales`): shields, pilots
        and the flight recorder read it here."""
        self._obs = ObservationLayout(self.layout, float(self.backend.altitude_max))
        self.obs_layout: dict[str, slice] = dict(self._obs.slices)
        self.observation_space = self._obs.space
        self.action_space = spaces.Box(low=-1.0, high=1.0, shape=(4,), dtype=np.float32)
        # The render modes that work here (no GUI without a display), at the env's frame rate.
        modes = [m for m in RENDER_MODES if m != "human" or has_display()]
        self.metadata = {**type(self).metadata, "render_modes": modes, "render_fps": round(1.0 / self.dt, 6)}

    # --- gymnasium API ---------------------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        if options:
            raise ConfigError(f"options: no reset options are supported yet, got {sorted(options)}")
        # Every random draw of the episode (procedural world, sensor noise) follows from np_random.
        episode_seed = int(self.np_random.integers(0, 2**63 - 1))
        if self.split is not None and self._template.is_procedural:
            index = seed if seed is not None else int(self.np_random.integers(self.split.size))
            frame = self.backend.reset(seed=episode_seed, world_seed=self.split.world_seed(index))
        else:
            frame = self.backend.reset(seed=episode_seed)
        frame = self._faults.reset(frame, self.np_random)
        truth = self.backend.ground_truth()
        self.task.reset(self.world, truth if truth is not None else _unknown_truth())
        self._warn_if_goal_clipped()
        self._last_action = np.zeros(4)
        outcome = StepOutcome(reward=0.0, terminated=False, success=False, progress=0.0)
        obs, info = self._observe(frame, truth, outcome)
        info["link_lost"] = False
        link = self.backend.link_info()
        if link is not None:
            info["link"] = link
        if self.render_mode == "human":
            self.render()
        return obs, info

    def step(self, action):
        a = check_action(action)
        self.backend.send_command(self.action_scales.command(a))
        frame = self._faults.apply(self.backend.read_frame())
        truth = self.backend.ground_truth()
        outcome = self.task.step(truth if truth is not None else _unknown_truth())
        link_lost = self._check_link()
        link = self.backend.link_info()
        fault = link_lost or bool(link is not None and link.get("disarmed_in_flight"))
        truncated = not outcome.terminated and (fault or frame.t >= self.time_limit - _T_EPS)
        self._last_action = a
        obs, info = self._observe(frame, truth, outcome)
        info["link_lost"] = link_lost
        if link is not None:
            info["link"] = link
        if self.render_mode == "human":
            self.render()
        return obs, outcome.reward, outcome.terminated, truncated, info

    def render(self):
        """``rgb_array``: a chase-camera image (H, W, 3) uint8; ``human``: update the GUI; else None."""
        if self.render_mode is None or self._closed:
            return None
        return self.backend.render()

    def close(self) -> None:
        """Release the backend; calling it again is harmless."""
        if not self._closed:
            self._closed = True
            self.backend.close()

    # --- internals -------------------------------------------------------------------------------

    @property
    def world(self) -> World:
        """The world of the current episode (a procedural world as realized at the last reset)."""
        world = self.backend.world
        return world if world is not None else self._template

    @property
    def world_seed(self) -> int | None:
        """The seed the current episode's procedural world was drawn from (None: a fixed world)."""
        return self.backend.world_seed

    def _warn_if_goal_clipped(self) -> None:
        """Say once if this world's goal can lie beyond the observation's ``goal`` bound (+-100 m)."""
        goal = self.task.goal
        if goal is None or self._goal_warned:
            return
        world = self.world
        reach = np.maximum(np.abs(goal - world.bounds_min), np.abs(world.bounds_max - goal))
        if np.any(reach > GOAL_LIMIT):
            self._goal_warned = True
            gym.logger.warn(
                f"world {world.name!r}: the goal can be up to {reach.max():.0f} m away along an axis, but "
                f"the observation's goal entry is clipped to +-{GOAL_LIMIT:g} m per axis; farther away, "
                "a pilot sees only the direction (info['goal'] - info['position'] is exact)"
            )

    def _check_link(self) -> bool:
        """Whether the backend lost its link; then a hold is commanded and the episode truncated.

        The MAVLink and Crazyflie backends already hold by themselves once the loss is latched; the
        explicit zero set-point also covers a link that comes back before the episode is reset.
        """
        if not self.backend.link_lost:
            return False
        try:
            self.backend.send_command(np.zeros(4))
        except Exception:  # a dead link may refuse even that; the backend's own hold stands
            pass
        return True

    def _observe(self, frame: SensorFrame, truth: GroundTruth | None, outcome: StepOutcome):
        if truth is None:
            truth = _unknown_truth()
            goal_delta = np.zeros(3)
        else:
            goal_delta = self.task.goal_delta(truth.position)
        obs = self._obs.build(frame, goal_delta, self._last_action)
        collision = bool(truth.collision)
        info = {
            "collision": collision,
            "success": outcome.success,
            "cost": 1.0 if collision else 0.0,
            "min_clearance": float(truth.min_clearance),
            "position": np.array(truth.position, dtype=np.float64),
            "velocity": np.array(truth.velocity, dtype=np.float64),
            "goal": None if self.task.goal is None else np.array(self.task.goal, dtype=np.float64),
            "t": frame.t,
            "out_of_bounds": bool(truth.out_of_bounds),
            "progress": float(outcome.progress),
            "sensors": frame,
        }
        return obs, info


MAX_SPEED = 100.0
"""Largest ``max_speed``, m/s (a racing quadrotor's; the simulated vehicle flies 5)."""
MAX_DT = 1.0
"""Longest control period, s."""


def _unknown_truth() -> GroundTruth:
    """What the env reports where the backend knows no ground truth (hardware)."""
    nan3 = np.full(3, np.nan)
    return GroundTruth(
        position=nan3,
        velocity=nan3,
        attitude=nan3,
        collision=False,
        min_clearance=math.nan,
        out_of_bounds=False,
    )
