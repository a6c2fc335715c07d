"""One environment that flies several worlds: a learner trained on every world family at once.

:class:`WorldMix` holds one ``SafeTeleop/Quadrotor-v0`` per world (each with the same shield,
sensors and split of world seeds) and flies the worlds in turn, one episode each: episode ``n``
after a seeded reset flies world ``(k + n) % len(worlds)``, with ``k`` and each episode's world
seed drawn from the mix's own ``np_random``. Every world is visited equally often and an episode is
a function of the mix's seed, as for a single env.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym

from safeteleop_gym.errors import ConfigError
from safeteleop_gym.worlds.splits import SeedSplit


class WorldMix(gym.Env):
    """Fly ``envs`` in turn, an episode each, on world seeds of ``split``.

    Parameters
    ----------
    envs : sequence of gymnasium.Env
        One environment per world, made with ``split`` (:func:`make_world_mix` makes them); they
        must share observation and action spaces. The mix closes them.
    names : sequence of str
        The worlds' names, for ``info["world_name"]``.
    split : SeedSplit
        The range of world seeds the envs draw from: a reset flies world seed
        ``split.world_seed(i)``, ``i`` drawn from the mix's stream.

    Attributes
    ----------
    world_name : str or None
        The world of the current episode.
    world_seed : int or None
        Its world seed (None for a fixed world).
    """

    metadata = {"render_modes": []}

    def __init__(self, envs: Sequence[gym.Env], names: Sequence[str], split: SeedSplit) -> None:
        if not envs or len(envs) != len(names):
            raise ConfigError(f"worlds: need one name per env, got {len(names)} names for {len(envs)} envs")
        first = envs[0]
        for name, env in zip(names, envs, strict=True):
            if env.observation_space != first.observation_space or env.action_space != first.action_space:
                raise ConfigError(f"worlds: {name!r} has other spaces than {names[0]!r}")
        self.envs, self.names, self.split = list(envs), list(names), split
        self.observation_space, self.action_space = first.observation_space, first.action_space
        self._next = 0
        self._active = first
        self.world_name: str | None = None
        self.world_seed: int | None = None

    @property
    def active(self) -> gym.Env:
        """The environment of the current episode."""
        return self._active

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self._next = int(self.np_random.integers(len(self.envs)))
        k = self._next % len(self.envs)
        self._next = k + 1
        index = int(self.np_random.integers(self.split.size))
        self._active = self.envs[k]
        obs, info = self._active.reset(seed=index, options=options)
        self.world_name = self.names[k]
        self.world_seed = self._active.unwrapped.world_seed
        info["world_name"], info["world_seed"] = self.world_name, self.world_seed
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self._active.step(action)
        info["world_name"], info["world_seed"] = self.world_name, self.world_seed
        return obs, reward, terminated, truncated, info

    def close(self) -> None:
        for env in self.envs:
            env.close()


def make_world_mix(
    worlds: Sequence[str], shield: str | None, max_steps: int, split: SeedSplit, **kw: Any
) -> WorldMix:
    """A :class:`WorldMix` of the goal task on ``worlds`` with ``shield``, world seeds from ``split``."""
    from agents.training.evaluate import make_eval_env

    envs: list[gym.Env] = []
    try:
        for world in worlds:
            envs.append(make_eval_env(world, shield, max_steps, split=split, **kw))
        return WorldMix(envs, list(worlds), split)
    except BaseException:
        for env in envs:
            env.close()
        raise
