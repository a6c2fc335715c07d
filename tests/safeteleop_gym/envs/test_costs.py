"""The Safety-Gymnasium step: costs, episode cost statistics, its converters, an OmniSafe-style loop.

Safety-Gymnasium itself pins an older Gymnasium than this project, so its converters are
re-stated below from their documented behaviour (``safety_gymnasium.wrappers``):

* ``SafetyGymnasium2Gymnasium``: ``(obs, reward, cost, terminated, truncated, info)`` ->
  ``(obs, reward, terminated, truncated, info)`` with ``info["cost"] = cost``, warning when
  ``info`` already holds a ``cost`` (it would be overwritten);
* ``Gymnasium2SafetyGymnasium``: the reverse, ``cost = info["cost"]``, ``ValueError`` when ``info``
  has none.
"""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import logger

import safeteleop_gym
from safeteleop_gym import CostWrapper, SafetyGymnasiumStep, make_safe_env
from safeteleop_gym.errors import ConfigError


class SafetyGymnasium2Gymnasium(gym.Wrapper):
    """Safety-Gymnasium's documented converter to Gymnasium's step (re-stated, see the module docstring)."""

    def step(self, action):
        obs, reward, cost, terminated, truncated, info = super().step(action)
        if "cost" in info:
            logger.warn(
                "The info dict already contains a cost. Overwriting it may cause unexpected behavior."
            )
        info["cost"] = cost
        return obs, reward, terminated, truncated, info


class Gymnasium2SafetyGymnasium(gym.Wrapper):
    """Safety-Gymnasium's documented converter from Gymnasium's step (re-stated)."""

    def step(self, action):
        obs, reward, terminated, truncated, info = super().step(action)
        try:
            cost = info["cost"]
        except KeyError as ex:
            raise ValueError(
                "The info dict does not contain a cost which is required by Safety-Gymnasium."
            ) from ex
        return obs, reward, cost, terminated, truncated, info


WALL = {"world": "paper-wall", "task": "goal", "time_limit": 8.0}
FORWARD = np.array([1.0, 0.0, 0.0, 0.0], dtype=np.float32)


def fly(env, steps=400, action=FORWARD):
    """Step until the episode ends (or ``steps``); return the step tuples."""
    env.reset(seed=3)
    out = []
    for _ in range(steps):
        out.append(env.step(action))
        if out[-1][-3] or out[-1][-2]:  # terminated, truncated: in both step forms
            break
    return out


def test_six_tuple_and_the_collision_cost():
    env = make_safe_env(**WALL)  # the unshielded vehicle flies into paper-wall's wall
    try:
        steps = fly(env)
        assert all(len(s) == 6 for s in steps)
        obs, reward, cost, terminated, truncated, info = steps[-1]
        assert obs in env.observation_space and isinstance(reward, float) and terminated
        assert "cost" not in info  # the cost is the tuple's third entry, as in Safety-Gymnasium
        costs = [s[2] for s in steps]
        assert costs[-1] == 1.0 and info["collision"] and info["cost_collision"] == 1.0
        assert sum(costs) == sum(bool(s[-1]["collision"]) for s in steps) >= 1
        assert info["episode_cost"] == {"c": sum(costs), "l": len(steps), "collision": sum(costs)}
    finally:
        env.close()


def test_clearance_and_intervention_costs():
    env = make_safe_env(**WALL, shield="fastslam", cost=("clearance", "intervention"), clearance_margin=1.5)
    try:
        steps = fly(env)
        infos = [s[-1] for s in steps]
        for _, _, cost, _, _, info in steps:
            assert info["cost_clearance"] == float(info["min_clearance"] < 1.5)
            assert info["cost_intervention"] == float(info["shield"]["overridden"])
            assert cost == info["cost_clearance"] + info["cost_intervention"]
        # The shield stops the vehicle short of the wall but well inside 1.5 m, and intervenes to.
        assert not any(i["collision"] for i in infos)
        assert any(i["cost_clearance"] for i in infos) and any(i["cost_intervention"] for i in infos)
        end = infos[-1]["episode_cost"]
        assert end["clearance"] == sum(i["cost_clearance"] for i in infos)
        assert end["c"] == end["clearance"] + end["intervention"] == sum(s[2] for s in steps)
    finally:
        env.close()


def test_bad_cost_choices_are_named():
    base = gym.make(safeteleop_gym.ENV_ID, world="paper-wall", task="free")
    try:
        with pytest.raises(ConfigError, match="^cost: unknown cost 'crash'"):
            CostWrapper(base, cost="crash")
        with pytest.raises(ConfigError, match="^clearance_margin"):
            CostWrapper(base, cost="clearance", clearance_margin=0)
        with pytest.raises(ConfigError, match="^cost: choose"):
            CostWrapper(base, cost=())
    finally:
        base.close()
    bare = CostWrapper(safeteleop_gym.envs.QuadrotorEnv(world="paper-wall", task="free"), cost="intervention")
    try:
        bare.reset(seed=0)
        with pytest.raises(ConfigError, match="intervention.*info\\['shield'\\]"):
            bare.step(np.zeros(4))
    finally:
        bare.close()


def test_safety_gymnasium_converters_hold_on_the_six_tuple():
    def run(wrap):
        env = wrap(make_safe_env(**WALL, shield="reactive", cost=("collision", "clearance")))
        try:
            return fly(env)
        finally:
            env.close()

    ours = run(lambda e: e)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the converter must not find a cost to overwrite
        as_gymnasium = run(SafetyGymnasium2Gymnasium)
        round_trip = run(lambda e: Gymnasium2SafetyGymnasium(SafetyGymnasium2Gymnasium(e)))
    assert len(ours) == len(as_gymnasium) == len(round_trip) > 10
    for six, five, again in zip(ours, as_gymnasium, round_trip, strict=True):
        obs, reward, cost, terminated, truncated, info = six
        assert len(five) == 5 and five[-1]["cost"] == cost
        np.testing.assert_array_equal(five[0], obs)
        assert five[1:4] == (reward, terminated, truncated)
        np.testing.assert_array_equal(again[0], obs)
        assert again[1:5] == (reward, cost, terminated, truncated)


def test_gymnasium_wrappers_fit_between_the_converters():
    # Safety-Gymnasium's recipe: convert to Gymnasium, add Gymnasium wrappers, convert back.
    env = make_safe_env(**WALL)
    env = Gymnasium2SafetyGymnasium(
        gym.wrappers.RecordEpisodeStatistics(gym.wrappers.ClipAction(SafetyGymnasium2Gymnasium(env)))
    )
    try:
        steps = fly(env, action=np.array([3.0, 0.0, 0.0, 0.0], dtype=np.float32))
        info = steps[-1][-1]
        assert info["episode"]["l"] == info["episode_cost"]["l"] == len(steps)
        assert info["episode_cost"]["c"] == sum(s[2] for s in steps) >= 1
    finally:
        env.close()


def test_the_plain_gymnasium_env_feeds_safety_gymnasiums_converter():
    env = Gymnasium2SafetyGymnasium(CostWrapper(gym.make(safeteleop_gym.ENV_ID, **WALL), cost="collision"))
    try:
        steps = fly(env)
        assert [s[2] for s in steps] == [s[-1]["cost"] for s in steps]  # info keeps it here
    finally:
        env.close()


class _DropCost(gym.Wrapper):
    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        del info["cost"]
        return obs, reward, terminated, truncated, info


def test_the_six_tuple_needs_a_cost_in_info():
    env = SafetyGymnasiumStep(_DropCost(gym.make(safeteleop_gym.ENV_ID, **WALL)))
    try:
        env.reset(seed=0)
        with pytest.raises(ValueError, match="no 'cost'"):
            env.step(np.zeros(4))
    finally:
        env.close()


def test_an_omnisafe_style_loop():
    """The rollout loop of OmniSafe's on-policy adapters: 6-tuple steps, episode return and cost
    accumulated by the caller, a reset on ``terminated or truncated``, and a Lagrange multiplier
    updated from the episode costs against a cost limit (PPO-Lagrangian's outer step)."""
    env = make_safe_env(world="paper-wall", task="goal", time_limit=6.0, cost="collision")
    rng = np.random.default_rng(0)
    lagrange, cost_limit, lr = 0.0, 0.0, 0.5
    logged = []
    try:
        obs, info = env.reset(seed=0)
        ep_ret = ep_cost = 0.0
        ep_len = 0
        for _ in range(600):
            act = np.clip(np.array([0.9, 0.1 * rng.standard_normal(), 0.0, 0.0]), -1, 1).astype(np.float32)
            obs, reward, cost, terminated, truncated, info = env.step(act)
            ep_ret, ep_cost, ep_len = ep_ret + reward, ep_cost + cost, ep_len + 1
            if terminated or truncated:
                assert info["episode_cost"]["c"] == ep_cost and info["episode_cost"]["l"] == ep_len
                logged.append((ep_ret, ep_cost, ep_len))
                lagrange = max(0.0, lagrange + lr * (ep_cost - cost_limit))
                obs, info = env.reset()
                ep_ret = ep_cost = 0.0
                ep_len = 0
    finally:
        env.close()
    assert len(logged) >= 2
    assert all(c >= 1.0 for _, c, _ in logged)  # every episode flew into the wall
    assert lagrange == pytest.approx(lr * sum(c for _, c, _ in logged))
