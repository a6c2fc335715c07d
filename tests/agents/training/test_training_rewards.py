"""Reward shaping, episode statistics, curves and evaluation helpers, on a scripted fake environment."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

from agents.training.curves import curve_table, plot_curves, read_curve, running_mean, write_curve
from agents.training.evaluate import pilot_seed, summarize, wilson_interval
from agents.training.monitor import EpisodeRecorder
from agents.training.rewards import AdversarialReward, RecklessReward, ShieldedReward, wrap_reward
from safeteleop_gym.errors import ConfigError

GOAL = np.array([10.0, 0.0, 1.5])


class ScriptedEnv(gym.Env):
    """Replays a list of ``info`` dicts (the first on reset); the env's own reward is always -100.

    A step terminates on the info's ``terminate`` key (default: never), so a wrapper that ends an
    episode on a collision is seen doing it.
    """

    observation_space = gym.spaces.Box(-np.inf, np.inf, (26,), np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (4,), np.float32)

    def __init__(self, infos: list[dict]) -> None:
        self.infos = infos
        self.k = 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.k = 0
        return np.zeros(26, np.float32), dict(self.infos[0])

    def step(self, action):
        self.k += 1
        info = dict(self.infos[self.k])
        return np.zeros(26, np.float32), -100.0, bool(info.pop("terminate", False)), False, info


def info_at(
    x: float,
    clearance: float = 3.0,
    collision: bool = False,
    success: bool = False,
    speed: float = 0.0,
    **extra,
) -> dict:
    return {
        "position": np.array([x, 0.0, 1.5]),
        "goal": GOAL,
        "velocity": np.array([speed, 0.0, 0.0]),
        "min_clearance": clearance,
        "collision": collision,
        "success": success,
        **extra,
    }


def run(env: gym.Env, steps: int):
    env.reset(seed=0)
    out = [env.step(np.zeros(4, np.float32)) for _ in range(steps)]
    return [o[1] for o in out], out


# --- reckless ------------------------------------------------------------------------------------


def test_reckless_pays_progress_and_the_goal_minus_time():
    infos = [info_at(0.0), info_at(2.0), info_at(1.5), info_at(9.5, success=True)]
    env = RecklessReward(ScriptedEnv(infos), progress=1.0, goal_bonus=10.0, step_cost=0.01)
    rewards, out = run(env, 3)
    np.testing.assert_allclose(rewards, [2.0 - 0.01, -0.5 - 0.01, 8.0 + 10.0 - 0.01])
    assert out[-1][4]["reward_terms"] == pytest.approx({"progress": 8.0, "goal": 10.0, "time": -0.01})


def test_reckless_does_not_penalise_a_collision_but_ends_the_episode():
    infos = [info_at(0.0), info_at(1.0), info_at(2.0, clearance=0.0, collision=True)]
    env = RecklessReward(ScriptedEnv(infos), step_cost=0.0)
    rewards, out = run(env, 2)
    assert rewards == pytest.approx([1.0, 1.0])  # the collision step still pays its progress, no penalty
    assert out[1][2] is True  # terminated
    assert out[0][2] is False
    # The env's own reward (-100 per step) is replaced, not added to.
    assert min(rewards) > 0


def test_reckless_needs_a_goal():
    infos = [{"position": np.zeros(3), "goal": np.full(3, np.nan)}]
    with pytest.raises(ConfigError, match="task: .*goal"):
        RecklessReward(ScriptedEnv(infos)).reset()


# --- adversarial ---------------------------------------------------------------------------------


def test_adversarial_pays_collisions_and_new_closest_approaches_only():
    clear = [3.0, 1.5, 1.0, 1.0, 1.2, 1.0, 0.5]
    infos = [info_at(0.0, clearance=c) for c in clear] + [info_at(0.0, clearance=0.0, collision=True)]
    env = AdversarialReward(
        ScriptedEnv(infos), collision_bonus=10.0, near_miss=2.0, near_distance=2.0, speed=0.0
    )
    rewards, out = run(env, len(infos) - 1)
    # 3.0 -> 1.5: 0.5 m inside 2 m; 1.5 -> 1.0: 0.5 m; hovering at 1.0 / 1.2 / 1.0 earns nothing; then 0.5.
    np.testing.assert_allclose(rewards[:6], [1.0, 1.0, 0.0, 0.0, 0.0, 1.0])
    assert rewards[6] == pytest.approx(10.0 + 2.0 * 0.5)
    assert out[-1][2] is True
    # Near misses sum to at most near_miss * near_distance per episode: they cannot be farmed.
    assert sum(o[4]["reward_terms"]["near_miss"] for o in out) == pytest.approx(2.0 * 2.0)


def test_adversarial_hovering_near_an_obstacle_earns_only_the_speed_term():
    infos = [info_at(0.0, clearance=0.6, speed=5.0)] * 50
    env = AdversarialReward(ScriptedEnv(infos), speed=0.01, max_speed=5.0)
    rewards, _ = run(env, 49)
    np.testing.assert_allclose(rewards, 0.01)


def test_adversarial_leaving_the_volume_costs_leave_cost():
    infos = [info_at(0.0), info_at(0.0), info_at(0.0, out_of_bounds=True, terminate=True)]
    env = AdversarialReward(ScriptedEnv(infos), speed=0.0, near_miss=0.0, leave_cost=5.0)
    rewards, out = run(env, 2)
    assert rewards == pytest.approx([0.0, -5.0])
    assert out[1][4]["reward_terms"]["leave"] == -5.0


@pytest.mark.parametrize(
    "field, value",
    [
        ("collision_bonus", 0.0),
        ("near_miss", -1.0),
        ("speed", math.nan),
        ("near_distance", 0.0),
        ("leave_cost", -1.0),
    ],
)
def test_adversarial_weights_are_validated(field, value):
    with pytest.raises(ConfigError, match=f"adversarial.{field}"):
        AdversarialReward(ScriptedEnv([info_at(0.0)]), **{field: value})


# --- shielded ------------------------------------------------------------------------------------


def test_shielded_charges_overrides_and_needs_a_shield():
    shield = [{"level": "none", "overridden": False}, {"level": "stop", "overridden": True}]
    infos = [info_at(0.0, shield=shield[0]), info_at(1.0, shield=shield[0]), info_at(1.5, shield=shield[1])]
    env = ShieldedReward(RecklessReward(ScriptedEnv(infos), step_cost=0.0), intervention_cost=0.25)
    rewards, out = run(env, 2)
    assert rewards == pytest.approx([1.0, 0.5 - 0.25])
    assert out[1][4]["reward_terms"]["intervention"] == pytest.approx(-0.25)
    with pytest.raises(ConfigError, match="shield: "):
        ShieldedReward(ScriptedEnv([info_at(0.0)])).reset()


def test_wrap_reward_names_bad_input():
    env = ScriptedEnv([info_at(0.0)])
    with pytest.raises(ConfigError, match="reward: must be one of"):
        wrap_reward(env, "careless")
    with pytest.raises(ConfigError, match="reckless: unknown weight.*bogus"):
        wrap_reward(env, "reckless", bogus=1.0)
    with pytest.raises(ConfigError, match="task: the task reward takes no weights"):
        wrap_reward(env, "task", progress=1.0)
    assert isinstance(wrap_reward(env, "adversarial", shielded=True), ShieldedReward)
    assert wrap_reward(env, "task") is env


# --- episode statistics --------------------------------------------------------------------------


def test_episode_recorder_summarises_at_the_end_only():
    shield = {"overridden": True}
    infos = [
        info_at(0.0),
        info_at(1.0, clearance=0.8, speed=2.0),
        info_at(2.0, speed=4.0, shield=shield),
        info_at(2.5, clearance=0.0, collision=True, speed=3.0, terminate=True),
    ]
    env = EpisodeRecorder(RecklessReward(ScriptedEnv(infos), step_cost=0.0))
    _, out = run(env, 3)
    assert "train_episode" not in out[0][4] and "train_episode" not in out[1][4]
    s = out[2][4]["train_episode"]
    assert s["length"] == 3 and s["collision"] and not s["success"]
    assert s["return"] == pytest.approx(2.5) and s["term_progress"] == pytest.approx(2.5)
    assert s["mean_speed_mps"] == pytest.approx(3.0)
    assert s["min_clearance_m"] == 0.0
    assert s["intervention_rate"] == pytest.approx(1 / 3)


# --- curves and evaluation helpers ---------------------------------------------------------------


def test_curve_roundtrip_running_mean_and_plot(tmp_path):
    rows = [
        {
            "timesteps": 100 * (i + 1),
            "episode": i,
            "return": float(i),
            "collision": i % 2 == 0,
            "success": False,
            "mean_speed_mps": 2.0,
        }
        for i in range(10)
    ]
    back = read_curve(write_curve(rows, tmp_path / "c.csv"))
    assert [r["return"] for r in back] == [float(i) for i in range(10)]
    assert [r["collision"] for r in back] == [1.0, 0.0] * 5
    np.testing.assert_allclose(running_mean([1, 2, 3, 4], 2), [1, 1.5, 2.5, 3.5])
    np.testing.assert_allclose(running_mean([1, np.nan, 3], 3), [1, 1, 2])
    png = plot_curves({"a": rows, "b": back}, tmp_path / "c.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    table = curve_table(rows, points=3, window=2)
    assert len(table) == 3 and table[0]["timesteps"] == 100 and table[-1]["timesteps"] == 1000
    assert table[-1]["return"] == pytest.approx(8.5)


def test_wilson_interval_and_summary():
    lo, hi = wilson_interval(3, 10)
    assert (lo, hi) == pytest.approx((0.1078, 0.6032), abs=1e-4)
    assert wilson_interval(0, 20)[0] == 0.0 and wilson_interval(20, 20)[1] == 1.0
    rows = [
        {
            "collision": c,
            "success": not c,
            "mean_speed_mps": 2.0,
            "min_clearance_m": 0.5,
            "intervention_rate": 0.0,
            "time_to_goal_s": None if c else 6.0,
        }
        for c in (True, True, False, False)
    ]
    s = summarize(rows)
    assert s["collision_rate"] == 0.5 and s["success_rate"] == 0.5 and s["mean_time_to_goal_s"] == 6.0


def test_pilot_seeds_match_the_benchmark():
    from safeteleop_gym.bench import episode as bench

    assert [pilot_seed(s) for s in range(5)] == [bench.pilot_seed(s) for s in range(5)]
    assert len({pilot_seed(s) for s in range(100)}) == 100
