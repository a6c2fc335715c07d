"""Gymnasium's and SB3's env checkers pass headless, for both tasks, without flags or warnings."""

from __future__ import annotations

import warnings

import gymnasium as gym
import pytest
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import safeteleop_gym


@pytest.fixture
def headless(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)


@pytest.mark.parametrize("task", ["goal", "free"])
def test_gymnasium_check_env(task, headless):
    env = gym.make(safeteleop_gym.ENV_ID, world="room", task=task)
    try:
        assert "human" not in env.unwrapped.metadata["render_modes"]  # no GUI without a display
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            check_env(env.unwrapped)  # every declared render mode is made and rendered, too
    finally:
        env.close()


@pytest.mark.parametrize("task", ["goal", "free"])
def test_sb3_check_env(task, headless):
    env = gym.make(safeteleop_gym.ENV_ID, world="room", task=task, shield="fastslam")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            sb3_check_env(env)
            sb3_check_env(env.unwrapped)
    finally:
        env.close()


def test_human_mode_is_declared_where_a_display_is(monkeypatch):
    monkeypatch.setenv("DISPLAY", ":0")
    env = safeteleop_gym.envs.QuadrotorEnv(world="room")
    try:
        assert env.metadata["render_modes"] == ["human", "rgb_array"]
    finally:
        env.close()
