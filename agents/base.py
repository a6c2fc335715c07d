"""The pilot interface, a base class that seeds and validates, and helpers to read what a pilot sees.

A pilot is the operator whose commands a shield filters. It sees the flat observation and the
``info`` dict the environment returns, never the environment itself, and answers with an action:
a float32 array ``(vx, vy, vz, yaw_rate)`` in ``[-1, 1]``, the world-frame velocity scaled by the
environment's ``max_speed`` (horizontal), ``max_vertical_speed`` and the yaw rate by ``max_yaw_rate``.

An operator sees the vehicle, so scripted pilots may read ground truth from ``info``
(``position``, ``velocity``, ``goal``); where it is missing or NaN (hardware), the helpers here fall
back on the observation's own entries, found through its layout
(:func:`~safeteleop_gym.envs.observation.obs_layout_for_size`, the env's ``obs_layout``).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Protocol, runtime_checkable

import numpy as np

from safeteleop_gym import validation
from safeteleop_gym.action_scales import DEFAULT_DT as DEFAULT_DT  # the pilots' default period
from safeteleop_gym.action_scales import DEFAULT_SCALES, ActionScales
from safeteleop_gym.envs.observation import obs_layout_for_size
from safeteleop_gym.errors import ActionError

ACTION_DIM = 4
"""``(vx, vy, vz, yaw_rate)``."""

DEFAULT_MAX_SPEED = DEFAULT_SCALES.max_speed
"""Horizontal speed an action of 1 commands, m/s (the environment's default; paper's full speed)."""
DEFAULT_MAX_VERTICAL_SPEED = DEFAULT_SCALES.max_vertical_speed
"""Vertical speed an action of 1 commands, m/s (the environment's default)."""


@runtime_checkable
class Pilot(Protocol):
    """An operator: anything with ``reset`` and ``act``.

    ``reset(seed)`` starts an episode (a seed makes the pilot's random draws repeatable);
    ``act(obs, info)`` returns a float32 action of shape (4,) in ``[-1, 1]``.
    """

    def reset(self, seed: int | None = None) -> None:
        """Start an episode; with a seed, restart the pilot's random generator from it."""
        ...

    def act(self, obs: np.ndarray, info: Mapping[str, Any]) -> np.ndarray:
        """The command for this control period, float32 (4,) in [-1, 1]."""
        ...


class BasePilot:
    """Seeding, per-episode state and output validation shared by the built-in pilots.

    Subclasses implement :meth:`_act` (any finite array-like of 4 numbers; it is clipped to
    ``[-1, 1]`` and cast to float32 here) and, when they hold per-episode state,
    :meth:`_reset_state`. Random draws come only from ``self.rng``, a
    :class:`numpy.random.Generator` made from the seed with :func:`numpy.random.default_rng`.

    Parameters
    ----------
    seed : int or None
        Seed of ``self.rng``. ``reset(seed=s)`` restarts it from ``s``; ``reset()`` without a seed
        keeps drawing from the current generator (Gymnasium's convention for ``env.reset``).
    """

    name: str = "pilot"

    def __init__(self, seed: int | None = None) -> None:
        self._seed = seed
        self.rng: np.random.Generator = np.random.default_rng(seed)
        self._reset_state()

    def reset(self, seed: int | None = None) -> None:
        """Start an episode; with ``seed``, restart the random generator from it."""
        if seed is not None:
            self._seed = seed
            self.rng = np.random.default_rng(seed)
        self._reset_state()

    def act(self, obs: np.ndarray, info: Mapping[str, Any] | None = None) -> np.ndarray:
        """The command for this period: :meth:`_act` clipped to ``[-1, 1]`` as float32 (4,).

        Raises
        ------
        ActionError
            If the pilot produced the wrong shape or a non-finite value (a bug in the pilot,
            reported rather than passed on to the vehicle).
        """
        raw = np.asarray(self._act(np.asarray(obs), {} if info is None else info), dtype=np.float64)
        if raw.shape != (ACTION_DIM,):
            raise ActionError(f"{self.name}: action must have shape (4,), got {raw.shape}")
        if not np.all(np.isfinite(raw)):
            raise ActionError(f"{self.name}: action holds non-finite values {raw.tolist()}")
        return np.clip(raw, -1.0, 1.0).astype(np.float32)

    def close(self) -> None:
        """Release any resource (window, device). Harmless to call twice."""

    def _act(self, obs: np.ndarray, info: Mapping[str, Any]) -> np.ndarray:
        raise NotImplementedError

    def _reset_state(self) -> None:
        """Clear per-episode state; called on construction and on every reset."""

    def __repr__(self) -> str:
        return f"{type(self).__name__}(name={self.name!r}, seed={self._seed!r})"


def info_vector(info: Mapping[str, Any], key: str) -> np.ndarray | None:
    """``info[key]`` as a finite float64 (3,) array, or None when absent, misshapen or non-finite."""
    value = info.get(key)
    if value is None:
        return None
    try:
        arr = np.asarray(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        return None
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        return None
    return arr


def _obs_part(obs: np.ndarray, name: str) -> np.ndarray | None:
    """The ``name`` entries of a flat observation (by its layout), or None if absent or non-finite."""
    obs = np.asarray(obs, dtype=np.float64).reshape(-1)
    layout = obs_layout_for_size(obs.size)
    if layout is None:
        return None
    arr = obs[layout[name]]
    return arr if np.all(np.isfinite(arr)) else None


def goal_vector(obs: np.ndarray, info: Mapping[str, Any]) -> np.ndarray | None:
    """Goal minus position, world frame, m; None when there is no goal (task ``free``).

    From ground truth (``info["goal"] - info["position"]``) where known, else the observation's
    goal entries; all zeros there mean "no goal".
    """
    goal, position = info_vector(info, "goal"), info_vector(info, "position")
    if goal is not None and position is not None:
        return goal - position
    if "goal" in info and goal is None:
        return None  # the env says there is no goal (NaNs)
    vec = _obs_part(obs, "goal")
    if vec is None or not np.any(vec):
        return None
    return vec


def height(obs: np.ndarray, info: Mapping[str, Any]) -> float | None:
    """Height, m: ``info["position"][2]`` where known, else the observed altitude (0 means none)."""
    position = info_vector(info, "position")
    if position is not None:
        return float(position[2])
    altitude = _obs_part(obs, "altitude")
    z = None if altitude is None else float(altitude[0])
    return z if z is not None and z > 0 else None


def velocity(obs: np.ndarray, info: Mapping[str, Any]) -> np.ndarray:
    """Vehicle velocity, world frame, m/s: ground truth where known, else the observation's, else 0."""
    v = info_vector(info, "velocity")
    if v is None:
        v = _obs_part(obs, "velocity")
    return np.zeros(3) if v is None else v


def velocity_to_action(
    v: np.ndarray,
    yaw_rate: float = 0.0,
    max_speed: float = DEFAULT_MAX_SPEED,
    max_vertical_speed: float = DEFAULT_MAX_VERTICAL_SPEED,
) -> np.ndarray:
    """A world-frame velocity (m/s) as an action, direction kept when it saturates
    (:meth:`ActionScales.velocity_action <safeteleop_gym.action_scales.ActionScales.velocity_action>`)."""
    return ActionScales(max_speed, max_vertical_speed).velocity_action(v, yaw_rate)


def check_positive(owner: str, **values: float) -> None:
    """Raise ``ConfigError`` naming (``owner.key``) the first value that is not a positive number."""
    for key, value in values.items():
        validation.positive(f"{owner}.{key}", value)


class SmoothNoise:
    """Band-limited Gaussian noise for pilots: an Ornstein-Uhlenbeck process through a first-order lag.

    White noise at the control rate would make a stick twitch; an Ornstein-Uhlenbeck (OU) process
    alone is continuous but rough (its increments scale with ``sqrt(dt)``). Low-passing the OU
    state ``x`` once more, with the same time constant ``tau``, gives a smooth, critically damped
    Gauss-Markov process. Per period, with ``c = exp(-dt / tau)`` and ``eps ~ N(0, 1)``::

        x[k+1] = c x[k] + sqrt(1 - c^2) eps        # exact OU sampling, unit variance
        y[k+1] = c y[k] + (1 - c) x[k+1]           # the lag
        out    = sd * y / sqrt((1 + c^2) / (1 + c)^2)

    ``(1 + c^2) / (1 + c)^2`` is the stationary variance of ``y`` (from
    ``y[k] = (1 - c) sum_j c^j x[k-j]`` and ``E[x[k] x[k-j]] = c^j``), so ``out`` has standard
    deviation ``sd`` whatever ``dt`` is. The first state is drawn from the stationary joint
    distribution (``x ~ N(0, 1)``, ``y | x ~ N(x / (1 + c), c^2 / (1 + c)^2)``): no warm-up transient.

    Parameters
    ----------
    sd : float or array
        Stationary standard deviation of each channel.
    time_constant : float
        ``tau``, s; the correlation time of the noise.
    dt : float
        Sampling period, s.
    """

    def __init__(self, sd: float | np.ndarray, time_constant: float, dt: float) -> None:
        self.sd = np.atleast_1d(np.asarray(sd, dtype=np.float64))
        c = float(np.exp(-dt / time_constant))
        self._c, self._kick = c, float(np.sqrt(1.0 - c * c))
        self._norm = float(np.sqrt(1.0 + c * c) / (1.0 + c))
        self._x: np.ndarray | None = None
        self._y = np.zeros_like(self.sd)

    def reset(self) -> None:
        """Forget the state; the next :meth:`sample` starts from the stationary distribution."""
        self._x = None

    def sample(self, rng: np.random.Generator) -> np.ndarray:
        """The next value, shape ``sd.shape``; draws exactly ``2 * sd.size`` normals from ``rng``."""
        eps = rng.standard_normal((2,) + self.sd.shape)
        c = self._c
        if self._x is None:
            self._x = eps[0]
            self._y = self._x / (1.0 + c) + eps[1] * c / (1.0 + c)
        else:
            self._x = c * self._x + self._kick * eps[0]
            self._y = c * self._y + (1.0 - c) * self._x
        return self.sd * self._y / self._norm
