"""What an episode is for: ``goal`` (fly to the world's goal) and ``free`` (teleoperation, no goal).

A task sees the ground truth after each control period and returns the reward, whether the
episode has ended, and the reward's terms. Time limits are in simulated seconds (the env
truncates; see :class:`~safeteleop_gym.envs.quadrotor.QuadrotorEnv`).

``goal``
    reward per step = progress towards the goal, ``d_{t-1} - d_t`` (m; ``d`` the distance from
    the centre of mass to the goal position), plus ``success_bonus`` on the step the vehicle
    comes within the goal's radius. Terminates on success, on a collision and on leaving the
    bounds. Collisions carry no reward penalty: they are the separate ``cost`` signal
    (Safety-Gymnasium's convention), so a safe-RL method can weigh them. Time limit 60 s.
``free``
    reward 0. Never terminates on a collision (the vehicle stops at the wall and flies on, as in
    teleoperation); terminates only on leaving the bounds. Time limit 180 s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from safeteleop_gym.backends.base import GroundTruth
from safeteleop_gym.errors import ConfigError
from safeteleop_gym.worlds.world import World


@dataclass
class StepOutcome:
    """A task's verdict on one step: ``reward``, ``terminated``, ``success``, and ``progress`` (m)."""

    reward: float
    terminated: bool
    success: bool
    progress: float


class GoalTask:
    """Fly to the world's goal. See the module docstring."""

    name = "goal"
    time_limit = 60.0
    success_bonus = 10.0

    def __init__(self) -> None:
        self.goal = np.full(3, np.nan)
        self.radius = math.nan
        self._distance = math.nan

    def reset(self, world: World, truth: GroundTruth) -> None:
        if world.goal is None:
            raise ConfigError(
                f"task: 'goal' needs a world with a goal; world {world.name!r} has none (use task='free')"
            )
        self.goal = np.array(world.goal.position, dtype=np.float64)
        self.radius = float(world.goal.radius)
        self._distance = self.distance(truth.position)

    def distance(self, position: np.ndarray) -> float:
        d = position - self.goal
        return math.sqrt(float(d @ d))

    def step(self, truth: GroundTruth) -> StepOutcome:
        dist = self.distance(truth.position)
        progress = self._distance - dist
        self._distance = dist
        success = dist <= self.radius
        reward = progress + (self.success_bonus if success else 0.0)
        terminated = success or truth.collision or truth.out_of_bounds
        return StepOutcome(
            reward=float(reward), terminated=bool(terminated), success=bool(success), progress=progress
        )

    def goal_delta(self, position: np.ndarray) -> np.ndarray:
        """Goal minus position, world frame, m."""
        return self.goal - position


class FreeTask:
    """No goal, no reward: fly until the time limit. See the module docstring."""

    name = "free"
    time_limit = 180.0

    def __init__(self) -> None:
        self.goal = None  # no goal: ``info["goal"]`` is None

    def reset(self, world: World, truth: GroundTruth) -> None:
        pass

    def step(self, truth: GroundTruth) -> StepOutcome:
        return StepOutcome(reward=0.0, terminated=bool(truth.out_of_bounds), success=False, progress=0.0)

    def goal_delta(self, position: np.ndarray) -> np.ndarray:
        return np.zeros(3)


TASKS = {"goal": GoalTask, "free": FreeTask}


def make_task(name: str) -> GoalTask | FreeTask:
    """The task called ``name`` (``"goal"`` or ``"free"``)."""
    if not isinstance(name, str) or name not in TASKS:
        raise ConfigError(f"task: must be one of {', '.join(map(repr, TASKS))}, got {name!r}")
    return TASKS[name]()
