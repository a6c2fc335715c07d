"""The safe-RL convention: a cost per step, per-episode cost statistics, and the Safety-Gymnasium step.

Constrained RL separates what a pilot is paid (the reward) from what it must keep small (the
cost). Safety-Gymnasium's environments step as ``(obs, reward, cost, terminated, truncated,
info)``; :func:`make_safe_env` gives a SafeTeleop env that does the same::

    env = make_safe_env(world="room", shield="fastslam", cost=("collision", "clearance"))
    obs, info = env.reset(seed=0)
    obs, reward, cost, terminated, truncated, info = env.step(env.action_space.sample())

It is two wrappers: :class:`CostWrapper` (a Gymnasium env whose ``info["cost"]`` is the chosen
cost, with ``info["episode_cost"]`` at the end of every episode) and, outermost,
:class:`SafetyGymnasiumStep` (the 6-tuple). They follow Safety-Gymnasium's own converters:
``Gymnasium2SafetyGymnasium`` reads the cost from ``info["cost"]`` exactly as
:class:`SafetyGymnasiumStep` does, and ``SafetyGymnasium2Gymnasium`` turns the 6-tuple back into
Gymnasium's 5-tuple with ``info["cost"]``, so Gymnasium wrappers can sit in between.

Costs, each an indicator (0 or 1) per step; several chosen add up:

============== =====================================================================
``collision``  the hull touched an obstacle or the floor during the step
               (``info["collision"]``; the env's own ``info["cost"]``)
``clearance``  the true hull clearance fell below ``clearance_margin`` m during the step
               (``info["min_clearance"] < clearance_margin``; a collision counts too)
``intervention`` the shield overrode the pilot (``info["shield"]["overridden"]``): the
               price of being corrected, for pilots that should learn not to need the shield
============== =====================================================================

``clearance`` needs ground truth (the simulator); on hardware ``min_clearance`` is NaN and the
step raises :class:`~safeteleop_gym.errors.ConfigError`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import gymnasium as gym

from safeteleop_gym import validation
from safeteleop_gym.errors import ConfigError

COSTS = ("collision", "clearance", "intervention")
"""The costs :class:`CostWrapper` can charge (see the module docstring)."""
DEFAULT_CLEARANCE_MARGIN = 0.5
"""m: the decision block's default margin, so ``clearance`` charges what the shield tries to keep."""


def _cost_names(cost: str | Sequence[str]) -> tuple[str, ...]:
    names = (cost,) if isinstance(cost, str) else tuple(cost)
    if not names:
        raise ConfigError(f"cost: choose at least one of {', '.join(COSTS)}")
    for name in names:
        if name not in COSTS:
            raise ConfigError(f"cost: unknown cost {name!r}; choose from {', '.join(COSTS)}")
    return tuple(dict.fromkeys(names))


class CostWrapper(gym.Wrapper):
    """Set ``info["cost"]`` to the chosen cost, and add the episode's cost statistics at its end.

    Every step's ``info`` gets ``cost`` (the sum of the chosen costs) and ``cost_<name>`` for each
    chosen cost (0.0 or 1.0). On the step that ends an episode (terminated or truncated),
    ``info["episode_cost"]`` holds ``{"c": total cost, "l": steps, "<name>": steps charged by that
    cost}``, as Gymnasium's ``RecordEpisodeStatistics`` puts the return in ``info["episode"]``.

    Parameters
    ----------
    env : gymnasium.Env
        A SafeTeleop env (``gym.make("SafeTeleop/...")``, which reports ``info["shield"]``).
    cost : str or sequence of str
        One or several of :data:`COSTS` (default ``"collision"``, the env's own cost).
    clearance_margin : float
        m, for the ``clearance`` cost (default 0.5).

    Raises
    ------
    ConfigError
        An unknown cost or a non-positive margin; at a step, a cost the env cannot compute
        (``clearance`` without ground truth, ``intervention`` without ``info["shield"]``).
    """

    def __init__(
        self,
        env: gym.Env,
        cost: str | Sequence[str] = "collision",
        clearance_margin: float = DEFAULT_CLEARANCE_MARGIN,
    ) -> None:
        self.costs = _cost_names(cost)
        self.clearance_margin = validation.positive("clearance_margin", clearance_margin)
        super().__init__(env)
        self._totals = dict.fromkeys(self.costs, 0)
        self._steps = 0

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        self._totals = dict.fromkeys(self.costs, 0)
        self._steps = 0
        info["cost"] = 0.0
        for name in self.costs:
            info[f"cost_{name}"] = 0.0
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        total = 0.0
        for name in self.costs:
            charged = self._charge(name, info)
            info[f"cost_{name}"] = 1.0 if charged else 0.0
            self._totals[name] += charged
            total += charged
        info["cost"] = total
        self._steps += 1
        if terminated or truncated:
            info["episode_cost"] = {"c": float(sum(self._totals.values())), "l": self._steps, **self._totals}
        return obs, reward, terminated, truncated, info

    def _charge(self, name: str, info: dict[str, Any]) -> bool:
        if name == "collision":
            return bool(info["collision"])
        if name == "clearance":
            clearance = float(info["min_clearance"])
            if math.isnan(clearance):
                raise ConfigError(
                    "cost: 'clearance' needs ground truth, and this backend has none "
                    "(info['min_clearance'] is NaN); use 'collision' or 'intervention'"
                )
            return clearance < self.clearance_margin
        shield = info.get("shield")
        if shield is None:
            raise ConfigError(
                "cost: 'intervention' needs info['shield']; make the env with gym.make "
                "(every SafeTeleop env then has a shield, 'none' included) or wrap it in ShieldWrapper"
            )
        return bool(shield["overridden"])


class SafetyGymnasiumStep(gym.Wrapper):
    """Step as Safety-Gymnasium does: ``(obs, reward, cost, terminated, truncated, info)``.

    The cost is ``info["cost"]`` of the wrapped env, moved out of ``info`` (Safety-Gymnasium's
    envs keep their cost out of ``info`` too, so its ``SafetyGymnasium2Gymnasium`` converter
    puts it back without overwriting anything). ``reset`` is Gymnasium's ``(obs, info)``.
    Put it outermost: Gymnasium wrappers expect the 5-tuple.

    Raises
    ------
    ValueError
        At a step whose ``info`` has no ``cost`` (as Safety-Gymnasium's own converter does).
    """

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        try:
            cost = float(info.pop("cost"))
        except KeyError:
            raise ValueError("info: no 'cost' in the wrapped env's info (wrap it in CostWrapper)") from None
        return obs, reward, cost, terminated, truncated, info


def make_safe_env(
    env_id: str = "SafeTeleop/Quadrotor-v0",
    *,
    cost: str | Sequence[str] = "collision",
    clearance_margin: float = DEFAULT_CLEARANCE_MARGIN,
    **kwargs: Any,
) -> SafetyGymnasiumStep:
    """``gym.make(env_id, **kwargs)`` stepping as Safety-Gymnasium: ``(obs, reward, cost, terminated,
    truncated, info)``.

    Parameters
    ----------
    env_id : str
        A SafeTeleop id (``SafeTeleop/Quadrotor-v0``, a world family's ``SafeTeleop/<Family>-v0``).
    cost, clearance_margin
        See :class:`CostWrapper`.
    **kwargs
        The ``gym.make`` arguments (``world``, ``shield``, ...).

    Examples
    --------
    >>> from safeteleop_gym import make_safe_env
    >>> env = make_safe_env(world="paper-wall", task="free", cost=("collision", "intervention"))
    >>> obs, info = env.reset(seed=0)
    >>> obs, reward, cost, terminated, truncated, info = env.step([0.0, 0.0, 0.0, 0.0])
    >>> cost, info["cost_collision"], info["cost_intervention"]
    (0.0, 0.0, 0.0)
    >>> env.close()
    """
    env = gym.make(env_id, **kwargs)
    try:
        return SafetyGymnasiumStep(CostWrapper(env, cost, clearance_margin))
    except Exception:
        env.close()
        raise
