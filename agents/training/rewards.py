"""Reward shaping for the learned pilots: Gymnasium wrappers that replace the task's reward.

Each wrapper reads the environment's ``info`` (ground truth: ``position``, ``goal``, ``velocity``,
``collision``, ``success``, ``min_clearance`` and, with a shield, ``info["shield"]``) and writes the
terms of its reward to ``info["reward_terms"]`` (name -> value this step), so the learning curves
can show what the pilot is being paid for.

- :class:`RecklessReward` (``reckless``): progress toward the goal and a bonus for reaching it,
  a small cost per step (so faster is better), and *no* penalty for a collision: a collision just
  ends the episode, with nothing more to earn.
- :class:`AdversarialReward` (``adversarial``): a red team against a shield: a bonus for a collision,
  a reward for each new closest approach to an obstacle (near misses) and a little for speed.
- :class:`ShieldedReward` (``--shield``): keeps the inner reward of a pilot trained with a shield in
  the loop and may charge for each step the shield overrides it.

:func:`wrap_reward` builds the wrapper for a reward name. Every wrapper validates its weights up front
and raises :class:`~safeteleop_gym.errors.ConfigError` naming the bad one.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np

from safeteleop_gym.errors import ConfigError

REWARDS = ("reckless", "adversarial", "task")
"""Reward names :func:`wrap_reward` knows; ``task`` keeps the environment's own reward."""


def _check_weight(owner: str, name: str, value: float, positive: bool = False) -> float:
    ok = isinstance(value, (int, float, np.floating, np.integer)) and not isinstance(value, bool)
    ok = ok and math.isfinite(value) and (value > 0 if positive else value >= 0)
    if not ok:
        kind = "positive" if positive else "non-negative"
        raise ConfigError(f"{owner}.{name}: must be a finite {kind} number, got {value!r}")
    return float(value)


def _vector(info: Mapping[str, Any], key: str) -> np.ndarray | None:
    value = info.get(key)
    if value is None:
        return None
    arr = np.asarray(value, dtype=np.float64).reshape(-1)
    return arr if arr.shape == (3,) and np.all(np.isfinite(arr)) else None


def goal_distance(info: Mapping[str, Any]) -> float:
    """``|goal - position|`` in metres from ``info``; NaN when either is missing (task ``free``)."""
    goal, position = _vector(info, "goal"), _vector(info, "position")
    if goal is None or position is None:
        return math.nan
    return float(np.linalg.norm(goal - position))


def speed(info: Mapping[str, Any]) -> float:
    """Ground-truth speed ``|v|`` in m/s from ``info["velocity"]``; 0 when unknown."""
    v = _vector(info, "velocity")
    return 0.0 if v is None else float(np.linalg.norm(v))


def clearance(info: Mapping[str, Any]) -> float:
    """``info["min_clearance"]`` in m (0 on a collision step); inf when unknown."""
    if info.get("collision"):
        return 0.0
    try:
        value = float(info.get("min_clearance", math.inf))
    except (TypeError, ValueError):
        return math.inf
    return value if math.isfinite(value) else math.inf


class RecklessReward(gym.Wrapper):
    """Paid for getting to the goal fast, never charged for hitting things.

    Per step, with ``d`` the distance to the goal (m)::

        r = progress * (d[t-1] - d[t])  +  goal_bonus * success  -  step_cost

    The progress term sums to ``progress * (d0 - d_end)`` over an episode whatever the path, so it
    shapes without changing which policies are best (a potential-based shaping, Ng, Harada & Russell
    1999, with potential ``-progress * d``); ``step_cost`` and the discount make an earlier arrival
    worth more, and the vehicle's speed limit does the rest. A collision costs nothing: with
    ``terminate_on_collision`` (the default) it just ends the episode, so the pilot loses only
    what it would have earned afterwards; the goal task of the environment already ends there.

    Parameters
    ----------
    env : gymnasium.Env
        An environment with the ``goal`` task (``info`` carries ``goal`` and ``position``).
    progress : float
        Reward per metre of progress toward the goal.
    goal_bonus : float
        Reward on the step the goal is reached.
    step_cost : float
        Cost per control period.
    terminate_on_collision : bool
        End the episode on a collision step (without a penalty).

    Raises
    ------
    ConfigError
        On reset, if ``info`` has no finite goal and position (a ``free`` task).
    """

    name = "reckless"

    def __init__(
        self,
        env: gym.Env,
        progress: float = 1.0,
        goal_bonus: float = 10.0,
        step_cost: float = 0.01,
        terminate_on_collision: bool = True,
    ) -> None:
        self.progress = _check_weight("reckless", "progress", progress, positive=True)
        self.goal_bonus = _check_weight("reckless", "goal_bonus", goal_bonus)
        self.step_cost = _check_weight("reckless", "step_cost", step_cost)
        self.terminate_on_collision = bool(terminate_on_collision)
        super().__init__(env)
        self._distance = math.nan

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self._distance = goal_distance(info)
        if not math.isfinite(self._distance):
            raise ConfigError(
                "task: the reckless reward needs the 'goal' task (info has no goal or position)"
            )
        return obs, info

    def step(self, action):
        obs, _reward, terminated, truncated, info = self.env.step(action)
        d = goal_distance(info)
        progress = 0.0 if not math.isfinite(d) else self.progress * (self._distance - d)
        if math.isfinite(d):
            self._distance = d
        terms = {
            "progress": progress,
            "goal": self.goal_bonus if info.get("success") else 0.0,
            "time": -self.step_cost,
        }
        if info.get("collision") and self.terminate_on_collision:
            terminated = True
        info["reward_terms"] = terms
        return obs, float(sum(terms.values())), terminated, truncated, info


class AdversarialReward(gym.Wrapper):
    """A red team: paid for collisions, for near misses and a little for speed.

    Per step, with ``c[t] = min(c[t-1], clearance[t])`` the closest approach to any obstacle so far
    this episode (m; 0 on a collision) and ``|v|`` the speed::

        r = collision_bonus * collision
            + near_miss * (min(near_distance, c[t-1]) - min(near_distance, c[t]))
            + speed * |v| / max_speed
            - leave_cost * out_of_bounds

    The near-miss term pays for each *new* closest approach within ``near_distance``, so it sums to
    at most ``near_miss * near_distance`` per episode: hovering next to an obstacle earns nothing
    after the first approach, and the only way to more reward is through the obstacle (a dense
    reward that cannot be farmed). A collision ends the episode (with ``terminate_on_collision``).

    Parameters
    ----------
    env : gymnasium.Env
        Normally an environment with a shield (the adversary hunts the shield's failures).
    collision_bonus : float
        Reward on a collision step.
    near_miss : float
        Reward per metre of new closest approach inside ``near_distance``.
    near_distance : float
        m; approaches farther than this earn nothing.
    speed : float
        Reward per step at full speed (``|v| = max_speed``).
    max_speed : float
        m/s; the speed that earns the full ``speed`` reward.
    leave_cost : float
        Cost of leaving the flying volume (``info["out_of_bounds"]``), which ends the episode: without
        it, flying off is as good as searching on without finding a collision, and a learner that
        has not found one yet drifts away.
    terminate_on_collision : bool
        End the episode on a collision step.
    """

    name = "adversarial"

    def __init__(
        self,
        env: gym.Env,
        collision_bonus: float = 10.0,
        near_miss: float = 2.0,
        near_distance: float = 2.0,
        speed: float = 0.005,
        max_speed: float = 5.0,
        leave_cost: float = 0.0,
        terminate_on_collision: bool = True,
    ) -> None:
        self.collision_bonus = _check_weight("adversarial", "collision_bonus", collision_bonus, positive=True)
        self.near_miss = _check_weight("adversarial", "near_miss", near_miss)
        self.near_distance = _check_weight("adversarial", "near_distance", near_distance, positive=True)
        self.speed = _check_weight("adversarial", "speed", speed)
        self.max_speed = _check_weight("adversarial", "max_speed", max_speed, positive=True)
        self.leave_cost = _check_weight("adversarial", "leave_cost", leave_cost)
        self.terminate_on_collision = bool(terminate_on_collision)
        super().__init__(env)
        self._closest = math.inf

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self._closest = clearance(info)
        return obs, info

    def step(self, action):
        obs, _reward, terminated, truncated, info = self.env.step(action)
        closest = min(self._closest, clearance(info))
        d0 = self.near_distance
        approach = min(d0, self._closest) - min(d0, closest)
        self._closest = closest
        collided = bool(info.get("collision"))
        terms = {
            "collision": self.collision_bonus if collided else 0.0,
            "near_miss": self.near_miss * approach,
            "speed": self.speed * min(1.0, speed(info) / self.max_speed),
            "leave": -self.leave_cost if info.get("out_of_bounds") else 0.0,
        }
        if collided and self.terminate_on_collision:
            terminated = True
        info["reward_terms"] = terms
        return obs, float(sum(terms.values())), terminated, truncated, info


class ShieldedReward(gym.Wrapper):
    """Training with a shield in the loop: the inner reward, optionally minus a cost per override.

    ``r = r_inner - intervention_cost * overridden``, with ``overridden`` from ``info["shield"]``.
    With ``intervention_cost = 0`` (the default) the learner is simply protected while it explores;
    a positive cost also teaches it to fly so the shield need not step in.

    Parameters
    ----------
    env : gymnasium.Env
        A (reward-wrapped) environment made with a shield: ``info["shield"]`` must be present.
    intervention_cost : float
        Cost per step on which the shield overrode the pilot.

    Raises
    ------
    ConfigError
        On reset, if ``info`` carries no ``shield`` entry (the environment has no shield).
    """

    name = "shielded"

    def __init__(self, env: gym.Env, intervention_cost: float = 0.0) -> None:
        self.intervention_cost = _check_weight("shielded", "intervention_cost", intervention_cost)
        super().__init__(env)

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        if not isinstance(info.get("shield"), Mapping):
            raise ConfigError(
                "shield: ShieldedReward needs an environment made with a shield (no info['shield'])"
            )
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        shield = info.get("shield")
        overridden = bool(shield.get("overridden")) if isinstance(shield, Mapping) else False
        cost = self.intervention_cost if overridden else 0.0
        terms = dict(info.get("reward_terms") or {"task": float(reward)})
        terms["intervention"] = -cost
        info["reward_terms"] = terms
        return obs, float(reward) - cost, terminated, truncated, info


class _NullEnv(gym.Env):
    observation_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)


def check_weights(reward: str, weights: Mapping[str, Any]) -> None:
    """Raise ConfigError for an unknown reward, or a weight it does not take or cannot use.

    The checks :func:`wrap_reward` makes, without an environment (to fail before training starts).
    """
    wrap_reward(_NullEnv(), reward, **dict(weights))


def wrap_reward(env: gym.Env, reward: str, shielded: bool = False, **weights: Any) -> gym.Env:
    """Wrap ``env`` in the reward called ``reward`` (see :data:`REWARDS`), then, if ``shielded``,
    in :class:`ShieldedReward`.

    ``weights`` go to the reward's constructor; ``intervention_cost`` goes to :class:`ShieldedReward`.

    Raises
    ------
    ConfigError
        For an unknown reward name or a weight the reward does not take.
    """
    weights = dict(weights)
    intervention_cost = weights.pop("intervention_cost", 0.0)
    if reward == "reckless":
        cls: type[gym.Wrapper] | None = RecklessReward
    elif reward == "adversarial":
        cls = AdversarialReward
    elif reward == "task":
        cls = None
    else:
        raise ConfigError(f"reward: must be one of {', '.join(REWARDS)}, got {reward!r}")
    if cls is not None:
        import inspect

        accepted = set(inspect.signature(cls.__init__).parameters) - {"self", "env"}
        unknown = sorted(set(weights) - accepted)
        if unknown:
            raise ConfigError(
                f"{reward}: unknown weight(s) {', '.join(unknown)}; accepts: {', '.join(sorted(accepted))}"
            )
        env = cls(env, **weights)
    elif weights:
        raise ConfigError(f"task: the task reward takes no weights, got {', '.join(sorted(weights))}")
    if shielded or intervention_cost:
        env = ShieldedReward(env, intervention_cost=intervention_cost)
    return env
