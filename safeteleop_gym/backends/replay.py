"""``backend="replay"``: a recorded flight played back through the environment.

:class:`ReplayBackend` serves the sensor frames of a flight log (:mod:`.flight_log`) in order,
one per control period, and the logged ground truth where there was one. The commands it is sent
go nowhere (they are kept in :attr:`ReplayBackend.commands`): the vehicle's motion is the
recorded one. Fed the logged pilot actions, a shield (with the same parameters and seed) sees
exactly the frames and commands it saw live and so re-takes every decision; this is offline
evaluation as the paper did it with its real-world recordings (Sec. IV, motors off).

Usage::

    env = gym.make("SafeTeleop/Quadrotor-v0", world="paper-wall", task="free", shield="fastslam",
                   backend="replay", backend_kwargs={"path": "flight.jsonl"})
    replayed = replay_episode("flight.jsonl", shield="fastslam", world="paper-wall", task="free")

When the log runs out the backend keeps returning its last frame and reports
:attr:`ReplayBackend.link_lost`, so an environment that honours link loss truncates there.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from safeteleop_gym.backends.base import GroundTruth, VehicleBackend
from safeteleop_gym.backends.flight_log import Episode, FlightLog, decisions_equal, read_flight_log
from safeteleop_gym.backends.registry import register_backend
from safeteleop_gym.errors import ConfigError
from safeteleop_gym.sensor_frame import SensorFrame
from safeteleop_gym.worlds import load_world


class ReplayBackend(VehicleBackend):
    """Play the frames of a flight log back as a :class:`~safeteleop_gym.backends.base.VehicleBackend`.

    Parameters
    ----------
    path : str or Path, or FlightLog
        The flight log (or one already read).
    episode : int, optional
        Replay this episode on every reset. Default: successive resets replay the episodes in
        order, starting again from the first after the last.
    dt : float, optional
        The env's control period; must equal the log's.
    world : World, optional
        The env's world. When given, every replayed episode must have been flown in it (the log
        records each episode's world key): replaying into another world is a ``ConfigError``.
    sensors, max_speed, render_mode
        Accepted from the environment and ignored: the log fixes the sensors and the motion.
    """

    def __init__(
        self,
        path: str | Path | FlightLog,
        *,
        episode: int | None = None,
        dt: float | None = None,
        world: Any = None,
        sensors: Any = None,
        max_speed: float | None = None,
        render_mode: str | None = None,
    ) -> None:
        self.log = path if isinstance(path, FlightLog) else read_flight_log(path)
        if not self.log.episodes:
            raise ConfigError(f"backend_kwargs.path: flight log {str(self.log.path)!r} holds no episode")
        n_ep = len(self.log.episodes)
        if episode is not None and not (isinstance(episode, int) and 0 <= episode < n_ep):
            raise ConfigError(f"backend_kwargs.episode: must be an index in 0..{n_ep - 1}, got {episode!r}")
        if dt is not None and not math.isclose(float(dt), self.log.dt, rel_tol=1e-9):
            raise ConfigError(f"dt: the flight log was recorded at dt={self.log.dt} s, not {dt} s")
        self.layout = self.log.layout
        self.dt = self.log.dt
        meta = self.log.meta
        if "command_limits" in meta:
            self.command_limits = tuple(float(x) for x in meta["command_limits"])
            """The live backend's ``(max_speed, max_vertical_speed, max_yaw_rate)``, where it had them."""
        if "vehicle" in meta:
            from safeteleop_gym.vehicle import QuadrotorParams

            try:
                vehicle = {k: tuple(v) if isinstance(v, list) else v for k, v in meta["vehicle"].items()}
                self.params = QuadrotorParams(**vehicle)
                """The live vehicle's parameters (shields derive braking thresholds from them)."""
            except (TypeError, ValueError) as e:
                raise ConfigError(f"backend_kwargs.path: unusable vehicle parameters in the log ({e})") from e
        self._world = None if world is None else load_world(world)
        self._fixed = episode
        self._next_episode = 0
        self.episode_index = -1
        self.episode: Episode | None = None
        self._k = 0
        self.exhausted = False
        self.commands: list[np.ndarray] = []
        """The commands sent this episode (world frame, m/s and rad/s), for inspection."""
        self._closed = False

    def reset(self, seed: int | None = None) -> SensorFrame:
        """Start the next (or the chosen) episode and return its first frame; ``seed`` is ignored."""
        if self._fixed is not None:
            self.episode_index = self._fixed
        else:
            self.episode_index = self._next_episode
            self._next_episode = (self._next_episode + 1) % len(self.log.episodes)
        self.episode = self.log.episodes[self.episode_index]
        self._check_world(self.episode)
        self._k = 0
        self.exhausted = False
        self.commands = []
        return self.episode.frames[0]

    def send_command(self, command: np.ndarray) -> None:
        """Keep the command (it moves nothing: the recorded motion is replayed)."""
        c = np.asarray(command, dtype=np.float64)
        if c.shape != (4,) or not np.all(np.isfinite(c)):
            raise ValueError(f"command: expected 4 finite numbers (vx, vy, vz, yaw_rate), got {command!r}")
        self.commands.append(c.copy())

    def read_frame(self) -> SensorFrame:
        """The next recorded frame; past the end, the last one (and :attr:`link_lost` turns True)."""
        ep = self._episode()
        if self._k < ep.steps:
            self._k += 1
        else:
            self.exhausted = True
        return ep.frames[self._k]

    def ground_truth(self) -> GroundTruth | None:
        """The logged ground truth of the current frame (None where the log has none)."""
        return self._episode().truths[self._k]

    @property
    def link_lost(self) -> bool:
        """True once the episode's frames are used up."""
        return self.exhausted

    @property
    def pilot_actions(self) -> np.ndarray:
        """The logged pilot actions of the current episode, (steps, 4)."""
        return self._episode().pilot_actions

    @property
    def step_index(self) -> int:
        """Index of the frame last served (0 after reset)."""
        return self._k

    def close(self) -> None:
        """Nothing to release; calling it twice is harmless."""
        self._closed = True

    def _check_world(self, episode: Episode) -> None:
        if self._world is None or episode.world_key is None:
            return  # a log from before world keys were recorded, or no world to compare with
        world = self._world
        if world.is_procedural:
            if episode.world_seed is None:
                raise ConfigError(
                    f"world: episode {self.episode_index} of {str(self.log.path)!r} flew a fixed world "
                    f"({episode.world_key}), not the procedural {world.name or 'world'} given"
                )
            world = world.realize(episode.world_seed)
        if world.key != episode.world_key:
            logged = self.log.meta.get("world")
            raise ConfigError(
                f"world: episode {self.episode_index} of {str(self.log.path)!r} was flown in world "
                f"{logged or ''} ({episode.world_key}), not in {world.name or 'the world given'} "
                f"({world.key}); give the env the recorded world"
            )

    def _episode(self) -> Episode:
        if self.episode is None:
            raise RuntimeError("replay: call reset() first")
        return self.episode


def replay_episode(path: str | Path, episode: int = 0, **make_kwargs: Any) -> dict[str, Any]:
    """Replay one logged episode through ``gym.make`` with the logged pilot actions.

    Parameters
    ----------
    path : str or Path
        The flight log.
    episode : int
        Which episode.
    **make_kwargs
        Arguments of ``gym.make("SafeTeleop/Quadrotor-v0", ...)`` (``world``, ``task``, ``shield``,
        ``shield_kwargs``, ...): give the live run's, so the shield is the same.

    Returns
    -------
    dict
        ``decisions``: the replayed ``info["shield"]`` of every step; ``logged``: the recorded ones;
        ``mismatches``: the step indices (from 1) where the two differ; ``steps``.
    """
    import gymnasium as gym

    import safeteleop_gym  # noqa: F401 - registers the environment

    log = read_flight_log(path)
    ep = log.episodes[episode]
    env = gym.make(
        "SafeTeleop/Quadrotor-v0",
        backend="replay",
        backend_kwargs={"path": log, "episode": episode},
        dt=log.dt,
        **make_kwargs,
    )
    decisions = []
    try:
        env.reset(seed=ep.seed)
        for action in ep.pilot_actions:
            _, _, terminated, truncated, info = env.step(action)
            decisions.append(info.get("shield"))
            if terminated or truncated:
                break
    finally:
        env.close()
    mismatches = [
        k + 1 for k, (a, b) in enumerate(zip(decisions, ep.shield, strict=False)) if not decisions_equal(a, b)
    ]
    if len(decisions) != len(ep.shield):
        mismatches.append(min(len(decisions), len(ep.shield)) + 1)
    return {"decisions": decisions, "logged": ep.shield, "mismatches": mismatches, "steps": len(decisions)}


register_backend("replay", ReplayBackend, "the sensor frames of a flight log, played back")
