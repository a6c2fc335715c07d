"""``SB3VecEnv``: a :class:`~safeteleop_gym.envs.vector.QuadrotorVectorEnv` as a Stable-Baselines3 ``VecEnv``.

SB3's ``SubprocVecEnv`` pickles every step of every sub-env (the ``SensorFrame`` and the shield's
info included) through a pipe; this adapter gives SB3 the shared-memory vector env instead::

    import gymnasium as gym
    from stable_baselines3 import PPO
    from safeteleop_gym.envs.sb3_vec import SB3VecEnv

    venv = SB3VecEnv(gym.make_vec("SafeTeleop/Quadrotor-v0", num_envs=2, shield="fastslam"))
    model = PPO("MlpPolicy", venv)

It keeps SB3's conventions: ``done = terminated or truncated``; a sub-env that is done is reset
in the same step, its last observation in ``info["terminal_observation"]`` and
``info["TimeLimit.truncated"]`` set when the episode was cut by the time limit; ``seed(s)`` seeds
sub-env ``i`` with ``s + i`` at the next ``reset()``; one ``info`` dict per sub-env.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.env_util import is_wrapped
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvStepReturn

from safeteleop_gym.envs.vector import QuadrotorVectorEnv


def split_info(info: dict[str, Any], num_envs: int) -> list[dict[str, Any]]:
    """A vector env's merged ``info`` (arrays and ``_key`` masks) as one dict per sub-env."""
    out: list[dict[str, Any]] = [{} for _ in range(num_envs)]
    for key, value in info.items():
        if key.startswith("_"):
            continue
        mask = info.get(f"_{key}")
        parts = split_info(value, num_envs) if isinstance(value, dict) else None
        for i in range(num_envs):
            if mask is not None and not mask[i]:
                continue
            out[i][key] = parts[i] if parts is not None else value[i]
    return out


class SB3VecEnv(VecEnv):
    """Stable-Baselines3's ``VecEnv`` over a :class:`QuadrotorVectorEnv` (SB3's autoreset on top).

    Parameters
    ----------
    venv : QuadrotorVectorEnv
        The vector env (``gymnasium.make_vec("SafeTeleop/Quadrotor-v0", num_envs=N, ...)``);
        this adapter owns it and closes it.
    """

    def __init__(self, venv: gym.vector.VectorEnv) -> None:
        if not isinstance(venv.unwrapped, QuadrotorVectorEnv):
            raise TypeError(
                "venv: expected the package's vector env, gymnasium.make_vec('SafeTeleop/Quadrotor-v0', ...) "
                f"with its default vectorization mode, got {venv!r}"
            )
        self.venv = venv
        self._actions: np.ndarray | None = None
        super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)

    def reset(self) -> np.ndarray:
        options = self._options[0] if all(o == self._options[0] for o in self._options) else None
        if options is None:
            raise ValueError("set_options: the sub-envs of one vector env take the same options")
        obs, info = self.venv.reset(seed=list(self._seeds), options=options or None)
        self.reset_infos = split_info(info, self.num_envs)
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        obs, reward, terminated, truncated, info = self.venv.step(self._actions)
        infos = split_info(info, self.num_envs)
        for i, cut in enumerate((truncated & ~terminated).tolist()):
            infos[i]["TimeLimit.truncated"] = cut
        dones = terminated | truncated
        if dones.any():
            # SB3 resets in the same step: the next observation is the new episode's.
            reset_obs, reset_info = self.venv.reset(options={"reset_mask": dones})
            reset_infos = split_info(reset_info, self.num_envs)
            for i in np.flatnonzero(dones).tolist():
                infos[i]["terminal_observation"] = obs[i]
                self.reset_infos[i] = reset_infos[i]
            obs = reset_obs
        return obs, reward, dones, infos

    def close(self) -> None:
        self.venv.close()

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        values = self.venv.unwrapped.call("get_wrapper_attr", attr_name)
        return [values[i] for i in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        if indices is not None and list(self._get_indices(indices)) != list(range(self.num_envs)):
            raise ValueError("set_attr: the sub-envs of one vector env are set together (indices=None)")
        self.venv.unwrapped.call("set_wrapper_attr", attr_name, value)

    def env_method(
        self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **method_kwargs: Any
    ) -> list[Any]:
        results = self.venv.unwrapped.call(method_name, *method_args, **method_kwargs)
        return [results[i] for i in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        # Every sub-env is built by the same factory call, so the first one answers for all.
        wrapped = is_wrapped(self.venv.unwrapped.local_envs[0], wrapper_class)
        return [wrapped for _ in self._get_indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        return list(self.venv.render() or [None] * self.num_envs)


__all__ = ["SB3VecEnv", "split_info"]
