"""``SB3VecEnv``: the shared-memory vector env under Stable-Baselines3's ``VecEnv`` conventions."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.vec_env import DummyVecEnv

import safeteleop_gym
from safeteleop_gym.envs.sb3_vec import SB3VecEnv, split_info
from shields import ShieldWrapper

KWARGS = {"world": "room", "time_limit": 0.5}  # episodes of 10 steps: autoresets within the test


def _assert_numeric_equal(info: dict, want: dict, where: str) -> None:
    """``info`` holds every entry of ``want`` that is a number (info="numeric"), equal; nothing else."""
    for key, value in want.items():
        if isinstance(value, dict):
            _assert_numeric_equal(info[key], value, f"{where}: {key}")
        elif isinstance(value, (bool, int, float, np.ndarray)):
            np.testing.assert_array_equal(info[key], value, err_msg=f"{where}: {key}")
        else:  # a SensorFrame, a string, None: not carried
            assert key not in info, f"{where}: {key}"


def test_same_steps_and_infos_as_sb3s_own_vec_env():
    ours = SB3VecEnv(gym.make_vec(safeteleop_gym.ENV_ID, num_envs=2, **KWARGS))
    theirs = DummyVecEnv([lambda: gym.make(safeteleop_gym.ENV_ID, **KWARGS) for _ in range(2)])
    try:
        ours.seed(3)
        theirs.seed(3)
        np.testing.assert_array_equal(ours.reset(), theirs.reset())
        dones = 0
        for t, actions in enumerate(np.random.default_rng(0).uniform(-1, 1, (30, 2, 4)).astype(np.float32)):
            obs, reward, done, infos = ours.step(actions)
            obs_b, reward_b, done_b, infos_b = theirs.step(actions)
            np.testing.assert_array_equal(obs, obs_b, err_msg=f"step {t}")
            np.testing.assert_array_equal(reward.astype(np.float32), reward_b)  # DummyVecEnv keeps float32
            np.testing.assert_array_equal(done, done_b)
            for info, info_b in zip(infos, infos_b, strict=True):
                _assert_numeric_equal(info, info_b, f"step {t}")
            dones += int(done.sum())
        assert dones >= 4
        assert ours.get_attr("dt") == [0.05, 0.05]
        assert ours.env_method("get_wrapper_attr", "max_speed", indices=[1]) == [5.0]
        for wrapper in (ShieldWrapper, gym.wrappers.TimeLimit):
            assert ours.env_is_wrapped(wrapper) == theirs.env_is_wrapped(wrapper)
    finally:
        ours.close()
        theirs.close()


def test_split_info_undoes_the_merge():
    info = {
        "t": np.array([0.1, 0.2]),
        "_t": np.array([True, False]),
        "shield": {"ttc": np.array([1.0, 2.0]), "_ttc": np.array([True, True])},
        "_shield": np.array([True, True]),
    }
    assert split_info(info, 2) == [{"t": 0.1, "shield": {"ttc": 1.0}}, {"shield": {"ttc": 2.0}}]


def test_a_generic_vector_env_is_refused():
    envs = gym.make_vec(safeteleop_gym.ENV_ID, num_envs=1, vectorization_mode="sync", **KWARGS)
    try:
        with pytest.raises(TypeError, match="package's vector env"):
            SB3VecEnv(envs)
    finally:
        envs.close()
