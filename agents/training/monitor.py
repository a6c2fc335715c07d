"""Per-episode training statistics: a wrapper that sums an episode and a callback that collects them.

:class:`EpisodeRecorder` wraps each training environment, inside SB3's ``Monitor`` (which keeps
the return, length and time SB3's logger reports). On the last step of an episode it puts the
episode's summary in ``info["train_episode"]`` (see :data:`EPISODE_FIELDS`): what ``Monitor``
cannot keep, since its ``info_keywords`` copy the last step's values and these are sums, minima and
rates over the episode. :class:`CurveCallback` picks them up from the vectorised environments and
keeps them, with the number of environment steps taken so far, as the rows of the learning curve.
Checkpoint selection is SB3's own ``EvalCallback`` on held-out seeds, with :class:`KeepBest` after
each evaluation: it keeps the checkpoint whose episodes most often did what the reward is after
(collided, for the adversary), counted from ``info["is_success"]``, which the recorder of the
selection environment sets (``EvalCallback`` counts that key).
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from pathlib import Path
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
With a :class:`~agents.training.world_mix.WorldMix` also ``world_name`` and ``world_seed``. Each
reward term's sum follows as ``term_<name>``."""


class EpisodeRecorder(gym.Wrapper):
    """Sum one episode's reward, terms and safety statistics; report them when it ends.

    Parameters
    ----------
    env : gymnasium.Env
    success : str or None
        An episode flag (``"collision"`` or ``"success"``) to report as ``info["is_success"]`` on
        the episode's last step: what SB3's ``EvalCallback`` counts in checkpoint selection.
    """

    def __init__(self, env: gym.Env, success: str | None = None) -> None:
        if success not in (None, "collision", "success"):
            raise ValueError(f"success: must be None, 'collision' or 'success', got {success!r}")
        super().__init__(env)
        self.success = success
        self._world: dict[str, Any] = {}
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
        self._world = {k: info[k] for k in ("world_name", "world_seed") if k in info}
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
            info["train_episode"] = summary = self.summary(bool(info.get("out_of_bounds")))
            if self.success is not None:
                info["is_success"] = bool(summary[self.success])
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
        row.update(self._world)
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


class KeepBest(BaseCallback):
    """After each of SB3's ``EvalCallback`` evaluations: keep the checkpoint if it scored best.

    Use as ``EvalCallback(eval_env, callback_after_eval=KeepBest(eval_env, seed, folder))``. The
    score is the share of the evaluation's episodes with ``info["is_success"]`` (the parent's
    success buffer); a score at least the best so far saves the model as
    ``<folder>/step_<steps>.zip`` (ties: the later checkpoint). Then ``eval_env`` is re-seeded
    with ``seed``, so that every evaluation flies the same episodes (SB3 applies a VecEnv's seed
    at its next reset, the first of the next evaluation).

    Parameters
    ----------
    eval_env : VecEnv
        The evaluation environment of the parent ``EvalCallback``; seeded here at once.
    seed : int
        Its seed before every evaluation.
    folder : path
        Where the checkpoints go.
    metric : str
        Name of the score, for the record.
    """

    def __init__(self, eval_env, seed: int, folder: str | Path, metric: str = "is_success") -> None:
        super().__init__()
        self.eval_env, self.seed, self.folder, self.metric = eval_env, int(seed), Path(folder), metric
        self.scores: list[dict[str, Any]] = []
        self.best_path: Path | None = None
        self._best = -math.inf
        eval_env.seed(self.seed)

    def _on_step(self) -> bool:
        from agents.learned import MODE_ATTRIBUTE

        flags = list(self.parent._is_success_buffer)
        score = float(np.mean(flags)) if flags else math.nan
        steps = int(self.num_timesteps)
        path = self.folder / f"step_{steps}.zip"
        self.scores.append({"steps": steps, "file": path.name, "episodes": len(flags), self.metric: score})
        if math.isfinite(score) and score >= self._best:
            self._best = score
            self.model.save(path, include=[MODE_ATTRIBUTE])
            self.best_path = path
        self.eval_env.seed(self.seed)
        return True

    def record(self) -> dict[str, Any]:
        """What the selection did: the metric, each evaluation's steps and score, the chosen steps."""
        chosen = int(self.best_path.name[len("step_") : -len(".zip")]) if self.best_path else None
        return {
            "metric": self.metric,
            "episodes": self.parent.n_eval_episodes if self.parent is not None else None,
            "candidates": list(self.scores),
            "chosen_steps": chosen,
        }
