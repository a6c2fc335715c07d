"""Faults in the environment: ``gym.make(..., faults=...)``, what the shield sees, the harsh-wall result."""

from __future__ import annotations

import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest

import agents
import safeteleop_gym  # noqa: F401  (registers the env)
from safeteleop_gym import SonarStatus
from safeteleop_gym.errors import ConfigError
from safeteleop_gym.faults import PROFILES

ENV_ID = "SafeTeleop/Quadrotor-v0"


def fly(env, seed: int, steps: int, action=(0.6, 0.2, 0.0, 0.0)):
    obs, info = env.reset(seed=seed)
    out = [(obs, info)]
    for _ in range(steps):
        obs, _, terminated, truncated, info = env.step(np.array(action, dtype=np.float32))
        out.append((obs, info))
        if terminated or truncated:
            break
    return out


@pytest.mark.parametrize(
    ("faults", "message"),
    [
        ({"sonar_dropout": 1.5}, r"^faults\.sonar_dropout: must be a probability in \[0, 1\], got 1\.5"),
        ({"latency": 0.07}, r"^faults\.latency: must be a whole number of control periods \(dt = 0\.05 s\)"),
        ({"stuck_sonar": 6}, r"^faults\.stuck_sonar: index 6 out of range for 6 sonars"),
        ({"yaw_bias": -4.0}, r"^faults\.yaw_bias: must be in \[-pi, pi\] rad"),
        ({"dropout": 0.1}, r"^faults: unknown field dropout; fields are sonar_dropout"),
        ("brutal", r"^faults: unknown profile 'brutal'; profiles are none, mild, harsh"),
    ],
)
def test_out_of_range_fault_setting_is_rejected_by_gym_make_naming_the_field(faults, message):
    with pytest.raises(ConfigError, match=message):
        gym.make(ENV_ID, world="paper-wall", task="free", faults=faults)


def test_bench_rejects_an_unknown_profile_naming_the_flag(tmp_path):
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "safeteleop_gym.cli",
            "bench",
            "--pilots",
            "straight",
            "--shields",
            "none",
            "--worlds",
            "paper-wall",
            "--faults",
            "none,brutal",
            "--episodes",
            "1",
            "--out",
            str(tmp_path / "b"),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 2
    assert "faults: unknown name 'brutal'; choose from none, mild, harsh" in done.stderr


def test_profile_none_is_bit_identical_to_no_faults_and_faults_keep_the_world_draws():
    plain = gym.make(ENV_ID, world="clutter", task="goal")
    none = gym.make(ENV_ID, world="clutter", task="goal", faults="none")
    harsh = gym.make(ENV_ID, world="clutter", task="goal", faults="harsh")
    try:
        a, b, c = fly(plain, 3, 40), fly(none, 3, 40), fly(harsh, 3, 40)
        for (oa, ia), (ob, ib) in zip(a, b, strict=True):
            assert np.array_equal(oa, ob) and np.array_equal(ia["position"], ib["position"])
        # Same seed, same clutter realization and vehicle flight under the same commands: the
        # injector draws from its own streams, not from the env's.
        assert plain.unwrapped.world.to_dict() == harsh.unwrapped.world.to_dict()
        assert np.array_equal(a[10][1]["position"], c[10][1]["position"])
        assert not all(np.array_equal(oa, oc) for (oa, _), (oc, _) in zip(a, c, strict=False))
    finally:
        for env in (plain, none, harsh):
            env.close()


def test_shield_and_observation_see_the_faulty_frame():
    env = gym.make(ENV_ID, world="paper-wall", task="free", shield="fastslam", faults={"sonar_dropout": 1.0})
    try:
        for obs, info in fly(env, 0, 5):
            frame = info["sensors"]
            assert np.all(frame.sonar_status == SonarStatus.INVALID) and np.all(np.isnan(frame.sonar_range))
            assert np.all(obs[env.unwrapped.obs_layout["sonar_status"]] == 2.0)
    finally:
        env.close()


def test_latency_delays_the_frames_by_whole_periods():
    plain = gym.make(ENV_ID, world="paper-wall", task="free")
    late = gym.make(ENV_ID, world="paper-wall", task="free", faults={"latency": 0.1})
    try:
        a, b = fly(plain, 5, 30), fly(late, 5, 30)
        ra = [i["sensors"].sonar_range for _, i in a]
        rb = [i["sensors"].sonar_range for _, i in b]
        for k in range(2, len(a)):
            assert np.array_equal(rb[k], ra[k - 2], equal_nan=True)
            assert b[k][1]["sensors"].t == a[k][1]["sensors"].t
    finally:
        plain.close()
        late.close()


def test_harsh_faults_fastslam_still_stops_a_full_speed_straight_pilot_at_the_wall():
    """Must show (issue: faults): at least 9 of 10 seeds stop at the paper-wall, task free."""
    assert PROFILES["harsh"].active
    env = gym.make(
        ENV_ID, world="paper-wall", task="free", shield="fastslam", faults="harsh", time_limit=20.0
    )
    pilot = agents.make_pilot("straight")
    stopped = []
    try:
        for seed in range(10):
            obs, info = env.reset(seed=seed)
            pilot.reset(seed=seed)
            collided = False
            while True:
                obs, _, terminated, truncated, info = env.step(pilot.act(obs, info))
                collided |= info["collision"]
                assert info["shield"]["pilot_action"][0] == 1.0  # full speed at the wall, all along
                if terminated or truncated:
                    break
            at_rest = np.linalg.norm(info["velocity"]) < 0.3
            stopped.append(not collided and at_rest and info["position"][0] > 15.0)
    finally:
        env.close()
    assert sum(stopped) >= 9, stopped
