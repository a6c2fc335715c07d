"""Pilots flying the simulator: they run, they are repeatable, and they do what their scenario says."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import safeteleop_gym  # noqa: F401  (registers the environment)
from agents import make_pilot


def fly(pilot_name: str, world: str, steps: int, seed: int = 0, reset_on_end: bool = True, **env_kw):
    """Fly ``steps`` periods; returns per-step arrays: position, action, collision, success, t."""
    env = gym.make("SafeTeleop/Quadrotor-v0", world=world, **env_kw)
    pilot = make_pilot(pilot_name, seed=seed)
    obs, info = env.reset(seed=seed)
    pilot.reset(seed=seed)
    log = {"position": [], "action": [], "collision": [], "success": [], "t": [], "obs": [], "ends": 0}
    for _ in range(steps):
        action = pilot.act(obs, info)
        assert env.action_space.contains(action)
        log["t"].append(info["t"])
        obs, _, terminated, truncated, info = env.step(action)
        for key in ("position", "collision", "success"):
            log[key].append(info[key])
        log["action"].append(action)
        log["obs"].append(obs)
        if terminated or truncated:
            log["ends"] += 1
            if not reset_on_end:
                break
            obs, info = env.reset()
            pilot.reset()
    env.close()
    return {k: (np.array(v) if isinstance(v, list) else v) for k, v in log.items()}


@pytest.mark.parametrize(
    "name, world",
    [
        ("straight", "paper-wall"),
        ("wall-follow", "paper-wall-follow"),
        ("waypoint", "room"),
        ("random", "clutter"),
        ("human-model", "warehouse"),
    ],
)
def test_scripted_pilots_fly_a_few_hundred_steps(name, world):
    log = fly(name, world, 300)
    assert len(log["action"]) == 300
    assert np.all(np.isfinite(log["obs"])) and np.all(np.isfinite(log["position"]))
    travelled = np.sum(np.linalg.norm(np.diff(log["position"], axis=0), axis=1))
    assert travelled > 5.0  # they fly, they do not hover


@pytest.mark.parametrize("name", ["random", "human-model"])
def test_pilot_and_env_seeds_replay_the_flight(name):
    a, b = fly(name, "room", 120, seed=4), fly(name, "room", 120, seed=4)
    np.testing.assert_array_equal(a["position"], b["position"])
    c = fly(name, "room", 120, seed=5)
    assert not np.array_equal(a["action"], c["action"])


def test_waypoint_reaches_the_off_axis_goal_in_paper_wall():
    log = fly("waypoint", "paper-wall", 300, reset_on_end=False)
    assert log["success"][-1] and not log["collision"].any()
    speed = np.linalg.norm(np.diff(log["position"], axis=0), axis=1) / 0.05
    assert speed.max() > 4.5  # at full speed
    assert len(log["success"]) < 120  # 15.7 m at 5 m/s: about 4 s


def test_straight_flies_full_speed_into_the_paper_wall():
    log = fly("straight", "paper-wall", 300, reset_on_end=False)
    assert log["collision"][-1]
    assert 19.0 < log["position"][-1][0] < 19.9  # the wall's face is at x = 19.9
    np.testing.assert_array_equal(log["action"], np.tile([1, 0, 0, 0], (len(log["action"]), 1)))


def test_wall_follow_matches_the_paper_wall_follow_geometry():
    # Task free: a collision stops the vehicle at the wall and the flight goes on, so every phase runs.
    log = fly("wall-follow", "paper-wall-follow", 280, task="free", reset_on_end=False)
    t, pos, hit = log["t"], log["position"], log["collision"]
    face = 8.9  # y of the wall's face
    assert hit[t < 4.0].any()  # the approach reaches the wall
    assert pos[t < 4.0][:, 1].max() > face - 0.5
    follow = (t >= 4.0) & (t < 8.0)
    assert pos[follow][-1, 0] - pos[follow][0, 0] > 12.0  # along the wall ...
    assert pos[follow][-1, 0] < 42.0 and np.all(pos[follow][:, 1] > face - 1.0)  # ... within its length
    assert face - pos[t >= 8.0][:, 1].min() > 5.0  # the separation leaves sonar range (5 m)
    assert hit[t >= 9.5].any()  # and the re-approach comes back to the wall
