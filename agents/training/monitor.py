"""Per-episode training statistics: a wrapper that sums an episode and a callback that collects them.

:class:`EpisodeRecorder` wraps each training environment, inside SB3's ``Monitor`` (which keeps
the return, length and time SB3's logger reports). On the last step of an episode it puts the
episode's summary in ``info["train_episode"]`` (see :data:`EPISODE_FIELDS`): what ``Monitor``
cannot keep, since its ``info_keywords`` copy the last step's values and these are sums, minima and
rates over the episode. :class:`CurveCallback` picks them up from the vectorised environments and
keeps them, with the number of environment steps taken so far, as the rows of the learning curve.
Checkpoints are SB3's own ``CheckpointCallback``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from agents.training.rewards import clearance, speed

EPISODE_FIELDS = (
    "return",
    "length",
    "collision",
    "success",
    "out_of_bounds",
    "mean_speed_mps",
    "min_clearance_m",
    "intervention_rate",
)
"""Summary of one training episode: the shaped return, steps, whether it ended in a collision,
reached the goal or left the volume, mean ground-truth speed (m/s), closest approach to an
obstacle (m) and the fraction of steps the shield overrode the pilot (0 without a shield).
Each reward term's sum follows as ``term_<name>``."""


class EpisodeRecorder(gym.Wrapper):
    """Sum one episode's reward, terms and safety statistics; report them when it ends."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self._clear()

    def _clear(self) -> None:
        self._return = 0.0
        self._steps = 0
        self._speed_sum = 0.0
        self._overrides = 0
        self._collision = False
        self._success = False
        self._closest = math.inf
        self._terms: dict[str, float] = {}

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self._clear()
        self._closest = clearance(info)
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._return += float(reward)
        self._steps += 1
        self._speed_sum += speed(info)
        self._collision |= bool(info.get("collision"))
        self._success |= bool(info.get("success"))
        self._closest = min(self._closest, clearance(info))
        shield = info.get("shield")
        if isinstance(shield, Mapping) and shield.get("overridden"):
            self._overrides += 1
        for key, value in (info.get("reward_terms") or {}).items():
            self._terms[key] = self._terms.get(key, 0.0) + float(value)
        if terminated or truncated:
            info["train_episode"] = self.summary(bool(info.get("out_of_bounds")))
        return obs, reward, terminated, truncated, info

    def summary(self, out_of_bounds: bool = False) -> dict[str, Any]:
        """The running episode's statistics (see :data:`EPISODE_FIELDS`)."""
        n = max(self._steps, 1)
        row = {
            "return": self._return,
            "length": self._steps,
            "collision": self._collision,
            "success": self._success,
            "out_of_bounds": out_of_bounds,
            "mean_speed_mps": self._speed_sum / n,
            "min_clearance_m": self._closest if math.isfinite(self._closest) else math.nan,
            "intervention_rate": self._overrides / n,
        }
        row.update({f"term_{k}": v for k, v in sorted(self._terms.items())})
        return row


class CurveCallback(BaseCallback):
    """Collect the ``train_episode`` summaries as learning-curve rows, with a progress bar.

    Each row is an :data:`EPISODE_FIELDS` summary plus ``timesteps`` (environment steps taken when
    the episode ended), ``episode`` (its index) and ``wall_time_s`` (since training started).

    Parameters
    ----------
    total_timesteps : int
        For the progress bar.
    progress_bar : bool
        Show a tqdm bar with the recent return, collision and success rates (SB3's own bar needs
        ``rich``, which this project does not depend on).
    window : int
        Episodes in the running means shown on the bar.
    """

    def __init__(self, total_timesteps: int, progress_bar: bool = True, window: int = 20) -> None:
        super().__init__()
        self.total = int(total_timesteps)
        self.show_bar = bool(progress_bar)
        self.window = int(window)
        self.rows: list[dict[str, Any]] = []
        self._bar = None
        self._t0 = 0.0

    def _on_training_start(self) -> None:
        self._t0 = time.perf_counter()
        if self.show_bar:
            from tqdm.auto import tqdm

            self._bar = tqdm(total=self.total, unit="step", dynamic_ncols=True, smoothing=0.05)

    def _on_step(self) -> bool:
        for info in self.locals.get("infos", ()):
            summary = info.get("train_episode")
            if summary is not None:
                row = {
                    "timesteps": int(self.num_timesteps),
                    "episode": len(self.rows),
                    "wall_time_s": time.perf_counter() - self._t0,
                }
                row.update(summary)
                self.rows.append(row)
        if self._bar is not None:
            self._bar.update(self.training_env.num_envs)
            if self.rows and self.n_calls % 50 == 0:
                self._bar.set_postfix(self.recent(), refresh=False)
        return True

    def recent(self) -> dict[str, str]:
        """Running means over the last ``window`` episodes, formatted for the bar."""
        recent = self.rows[-self.window :]
        return {
            "return": f"{np.mean([r['return'] for r in recent]):.2f}",
            "coll": f"{np.mean([r['collision'] for r in recent]):.0%}",
            "goal": f"{np.mean([r['success'] for r in recent]):.0%}",
        }

    def _on_training_end(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None
