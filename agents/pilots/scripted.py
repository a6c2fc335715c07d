"""Scripted pilots: the fixed operators of the paper's experiments and two simple baselines.

- :class:`StraightPilot` (``straight``): a constant command, full speed along +x by default: the
  paper's scenario 1 ("ordered a full speed movement towards a wall out of its sensor range").
- :class:`WallFollowPilot` (``wall-follow``): the paper's scenario 2 ("initialized far from a wall
  and a velocity imposed towards it; a movement along the wall; a separation and
  re-approximation to the wall. ... All movements were performed at full speed").
- :class:`WaypointPilot` (``waypoint``): greedy toward the goal, blind to obstacles.
- :class:`RandomPilot` (``random``): smooth random commands (low-passed Ornstein-Uhlenbeck noise).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from agents.base import (
    DEFAULT_DT,
    DEFAULT_MAX_SPEED,
    DEFAULT_MAX_VERTICAL_SPEED,
    BasePilot,
    SmoothNoise,
    check_positive,
    goal_vector,
    height,
    velocity_to_action,
)
from agents.registry import register_pilot
from safeteleop_gym import validation
from safeteleop_gym.errors import ConfigError


def _direction(owner: str, value: Sequence[float]) -> np.ndarray:
    d = np.asarray(value, dtype=np.float64)
    if d.shape != (3,) or not np.all(np.isfinite(d)) or not np.any(d):
        raise ConfigError(f"{owner}: must be 3 finite numbers, not all zero, got {value!r}")
    return d / np.linalg.norm(d)


def _fraction(owner: str, value: float) -> float:
    return validation.in_range(owner, value, 0.0, 1.0)


def _sim_time(info: Mapping[str, Any], steps: int, dt: float) -> float:
    """Episode time, s: ``info["t"]`` where finite, else steps taken times ``dt``."""
    t = info.get("t")
    try:
        t = float(t)
    except (TypeError, ValueError):
        return steps * dt
    return t if np.isfinite(t) else steps * dt


def _finite_positive(value: Any, default: float) -> float:
    try:
        value = float(value)
    except (TypeError, ValueError):
        return default
    return value if np.isfinite(value) and value > 0 else default


class StraightPilot(BasePilot):
    """A constant command: paper scenario 1 (full speed at a wall out of sonar range).

    The action is ``speed * max_speed * direction`` (world frame, m/s) scaled to ``[-1, 1]`` by
    :func:`agents.base.velocity_to_action`, so the default is exactly ``(1, 0, 0, 0)``.

    Parameters
    ----------
    direction : 3 numbers
        World-frame direction of flight (normalised here); default +x.
    speed : float in [0, 1]
        Fraction of full speed; default 1 (the paper's 5 m/s).
    yaw_rate : float in [-1, 1]
        Constant yaw-rate command (fraction of ``max_yaw_rate``); default 0.
    max_speed, max_vertical_speed : float
        The environment's scales, m/s, used to keep a climbing direction straight.
    seed : int or None
        Unused (the pilot is deterministic); accepted so every pilot takes one.
    """

    name = "straight"

    def __init__(
        self,
        direction: Sequence[float] = (1.0, 0.0, 0.0),
        speed: float = 1.0,
        yaw_rate: float = 0.0,
        max_speed: float = DEFAULT_MAX_SPEED,
        max_vertical_speed: float = DEFAULT_MAX_VERTICAL_SPEED,
        seed: int | None = None,
    ) -> None:
        check_positive("straight", max_speed=max_speed, max_vertical_speed=max_vertical_speed)
        direction = _direction("straight.direction", direction)
        speed = _fraction("straight.speed", speed)
        if not (isinstance(yaw_rate, (int, float, np.floating)) and -1.0 <= yaw_rate <= 1.0):
            raise ConfigError(f"straight.yaw_rate: must be a number in [-1, 1], got {yaw_rate!r}")
        self._action = velocity_to_action(
            speed * max_speed * direction, float(yaw_rate), max_speed, max_vertical_speed
        )
        super().__init__(seed)

    def _act(self, obs: np.ndarray, info: Mapping[str, Any]) -> np.ndarray:
        return self._action


class WallFollowPilot(BasePilot):
    """Paper scenario 2: approach a wall, fly along it, separate, and re-approach; all at full speed.

    The phases are timed from the start of the episode (``info["t"]``, else steps times ``dt``):

    ===========  ======================  ===============================================
    phase        until ``t`` (s)         command (defaults; world frame)
    ===========  ======================  ===============================================
    approach     ``approach_s`` = 4      full speed toward the wall, +y
    follow       ``+ follow_s`` = 4      full speed along the wall, +x
    separate     ``+ separate_s`` = 1.5  full speed away from the wall, -y
    re-approach  end of the episode      full speed toward the wall, +y
    ===========  ======================  ===============================================

    The defaults match the ``paper-wall-follow`` preset: the vehicle starts at the origin, 8.9 m
    from the face of a wall that runs along x from -2 m to 42 m at y = 9 m. At 5 m/s the approach
    covers that in under 2 s, so 4 s leave a shield time to bring the vehicle to rest at the wall
    (the paper's first near collision; an unshielded pilot's crash). 4 s along the wall at 5 m/s
    cover at most 20 m, well inside the wall's length. 1.5 s of separation (and the vehicle's
    momentum when it turns back) take it 6-7 m from the wall, out of the 5 m sonar range, so only
    the map remembers the wall; the re-approach then pushes into it until the episode ends: the
    paper's second near collision, where memory lets the shield stop earlier.

    Parameters
    ----------
    toward_wall, along_wall : 3 numbers
        World-frame directions of the approach and of the follow (normalised); separation is
        ``-toward_wall``. Defaults +y and +x.
    approach_s, follow_s, separate_s : float
        Phase durations, s.
    speed : float in [0, 1]
        Fraction of full speed; default 1.
    dt : float
        Control period, s, to count time when ``info`` carries no ``t``.
    max_speed, max_vertical_speed : float
        The environment's scales, m/s.
    seed : int or None
        Unused (deterministic).
    """

    name = "wall-follow"
    PHASES = ("approach", "follow", "separate", "re-approach")

    def __init__(
        self,
        toward_wall: Sequence[float] = (0.0, 1.0, 0.0),
        along_wall: Sequence[float] = (1.0, 0.0, 0.0),
        approach_s: float = 4.0,
        follow_s: float = 4.0,
        separate_s: float = 1.5,
        speed: float = 1.0,
        dt: float = DEFAULT_DT,
        max_speed: float = DEFAULT_MAX_SPEED,
        max_vertical_speed: float = DEFAULT_MAX_VERTICAL_SPEED,
        seed: int | None = None,
    ) -> None:
        check_positive(
            "wall-follow",
            approach_s=approach_s,
            follow_s=follow_s,
            separate_s=separate_s,
            dt=dt,
            max_speed=max_speed,
            max_vertical_speed=max_vertical_speed,
        )
        toward = _direction("wall-follow.toward_wall", toward_wall)
        along = _direction("wall-follow.along_wall", along_wall)
        speed = _fraction("wall-follow.speed", speed)
        self._ends = np.cumsum([approach_s, follow_s, separate_s])
        self._actions = [
            velocity_to_action(speed * max_speed * d, 0.0, max_speed, max_vertical_speed)
            for d in (toward, along, -toward, toward)
        ]
        self._dt = float(dt)
        super().__init__(seed)

    def _reset_state(self) -> None:
        self._steps = 0

    def phase(self, t: float) -> str:
        """Name of the phase at episode time ``t`` (s)."""
        return self.PHASES[int(np.searchsorted(self._ends, t, side="right"))]

    def _act(self, obs: np.ndarray, info: Mapping[str, Any]) -> np.ndarray:
        t = _sim_time(info, self._steps, self._dt)
        self._steps += 1
        return self._actions[int(np.searchsorted(self._ends, t, side="right"))]


class WaypointPilot(BasePilot):
    """Greedy toward the goal at full speed, ignoring obstacles; slows inside the goal radius.

    With ``e = goal - position`` (world frame, m; from ``info`` or the observation's goal entries),
    the commanded velocity is ``v = max_speed * min(1, |e| / goal_radius) * e / |e|`` (m/s), scaled to
    an action keeping its direction. Without a goal (task ``free``) it hovers (zero command).

    Parameters
    ----------
    goal_radius : float
        Radius (m) inside which the speed falls linearly to zero at the goal; default 1 m, the
        world schema's default goal radius. ``info["goal_radius"]``, when present, takes precedence.
    max_speed, max_vertical_speed : float
        The environment's scales, m/s.
    seed : int or None
        Unused (deterministic).
    """

    name = "waypoint"

    def __init__(
        self,
        goal_radius: float = 1.0,
        max_speed: float = DEFAULT_MAX_SPEED,
        max_vertical_speed: float = DEFAULT_MAX_VERTICAL_SPEED,
        seed: int | None = None,
    ) -> None:
        check_positive(
            "waypoint", goal_radius=goal_radius, max_speed=max_speed, max_vertical_speed=max_vertical_speed
        )
        self._radius = float(goal_radius)
        self._max_speed = float(max_speed)
        self._max_vz = float(max_vertical_speed)
        super().__init__(seed)

    def _act(self, obs: np.ndarray, info: Mapping[str, Any]) -> np.ndarray:
        e = goal_vector(obs, info)
        if e is None:
            return np.zeros(4)
        dist = float(np.linalg.norm(e))
        if dist < 1e-9:
            return np.zeros(4)
        radius = _finite_positive(info.get("goal_radius"), self._radius)
        v = self._max_speed * min(1.0, dist / radius) * e / dist
        return velocity_to_action(v, 0.0, self._max_speed, self._max_vz)


class RandomPilot(BasePilot):
    """Smooth random commands: band-limited Gaussian noise on every action channel.

    Each channel is an Ornstein-Uhlenbeck process low-passed once more with the same time
    constant (:class:`agents.base.SmoothNoise`): a critically damped Gauss-Markov process with
    stationary distribution ``N(mu, sigma^2)``, smooth enough to look like a person wandering with
    a stick rather than 20 Hz jitter, and sampled exactly so its statistics do not depend on ``dt``.
    The action is the process clipped to ``[-1, 1]``; an episode starts from the stationary
    distribution (mid-manoeuvre, not from rest).

    Random vertical commands integrate to a random walk in height, so left alone the pilot would
    mostly test the floor. With ``altitude_gain`` > 0 the vertical channel also pulls toward the
    height the episode started at, ``vz += altitude_gain (z_0 - z) / max_vertical_speed``
    (``z`` from ``info["position"]``, else the observed altitude), so the wandering stays mostly
    horizontal, among the obstacles.

    Parameters
    ----------
    time_constant : float
        Correlation time of the commands, s; default 2 s (manoeuvres, not jitter).
    sigma : float or 4 numbers
        Stationary standard deviation per channel (vx, vy, vz, yaw rate), in action units; default
        (0.6, 0.6, 0.2, 0.3): mostly horizontal flight, with gentle climbs so the pilot does not
        spend its episodes on the floor or leaving the volume through the top.
    mu : float or 4 numbers
        Mean command; default 0.
    altitude_gain : float
        Gain of the pull toward the starting height, 1/s; default 1 (a 1 s time constant); 0 turns
        it off.
    dt : float
        Control period, s (the environment's ``dt``).
    max_vertical_speed : float
        The environment's vertical scale, m/s.
    seed : int or None
        Seed of the generator the noise is drawn from.
    """

    name = "random"

    def __init__(
        self,
        time_constant: float = 2.0,
        sigma: float | Sequence[float] = (0.6, 0.6, 0.2, 0.3),
        mu: float | Sequence[float] = 0.0,
        altitude_gain: float = 1.0,
        dt: float = DEFAULT_DT,
        max_vertical_speed: float = DEFAULT_MAX_VERTICAL_SPEED,
        seed: int | None = None,
    ) -> None:
        check_positive("random", time_constant=time_constant, dt=dt, max_vertical_speed=max_vertical_speed)
        if not (isinstance(altitude_gain, (int, float, np.floating)) and 0 <= altitude_gain < np.inf):
            raise ConfigError(f"random.altitude_gain: must be a finite number >= 0, got {altitude_gain!r}")
        self._altitude_gain = float(altitude_gain) / float(max_vertical_speed)
        self._mu = self._channels("random.mu", mu)
        self._noise = SmoothNoise(self._channels("random.sigma", sigma, nonneg=True), time_constant, dt)
        super().__init__(seed)

    @staticmethod
    def _channels(owner: str, value: float | Sequence[float], nonneg: bool = False) -> np.ndarray:
        try:
            arr = np.broadcast_to(np.asarray(value, dtype=np.float64), (4,)).copy()
        except (TypeError, ValueError):
            raise ConfigError(f"{owner}: must be a number or 4 numbers, got {value!r}") from None
        if not np.all(np.isfinite(arr)) or (nonneg and np.any(arr < 0)):
            what = "finite and non-negative" if nonneg else "finite"
            raise ConfigError(f"{owner}: must be {what}, got {value!r}")
        return arr

    def _reset_state(self) -> None:
        self._noise.reset()
        self._z0: float | None = None

    def _act(self, obs: np.ndarray, info: Mapping[str, Any]) -> np.ndarray:
        a = self._mu + self._noise.sample(self.rng)
        if self._altitude_gain:
            z = height(obs, info)
            if z is not None:
                if self._z0 is None:
                    self._z0 = z
                a[2] += self._altitude_gain * (self._z0 - z)
        return a


register_pilot("straight", StraightPilot, "constant full-speed command (paper scenario 1)")
register_pilot("wall-follow", WallFollowPilot, "approach, follow, separate, re-approach (scenario 2)")
register_pilot("waypoint", WaypointPilot, "greedy toward the goal, blind to obstacles")
register_pilot("random", RandomPilot, "smooth random commands (Ornstein-Uhlenbeck)")
