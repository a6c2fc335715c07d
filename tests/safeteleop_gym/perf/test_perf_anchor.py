"""``safeteleop perf anchor``: its error path without gym-pybullet-drones and its arithmetic.

Nothing here is timed: a fake anchor env on a fake clock stands in for gym-pybullet-drones, and
our env's figures are fixed, so every printed number is known beforehand.
"""

from __future__ import annotations

import sys

import numpy as np
import pytest

from safeteleop_gym import cli
from safeteleop_gym.perf import anchor


class FakeClock:
    def __init__(self):
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


class FakeAviary:
    """The slice of CtrlAviary's interface the anchor flies; each step costs ``cost`` fake CPU s."""

    CTRL_TIMESTEP = 1.0 / 48
    MAX_SPEED_KMH = 30.0

    def __init__(self, clock: FakeClock, cost: float):
        self.clock, self.cost = clock, cost
        self.actions = []
        self.closed = False

    def reset(self, seed=None):
        return np.zeros((1, 20)), {}

    def step(self, action):
        self.clock.now += self.cost
        self.actions.append(action)
        return np.zeros((1, 20)), -1, False, False, {}

    def close(self):
        self.closed = True


class FakePID:
    def __init__(self):
        self.targets = []

    def computeControlFromState(self, control_timestep, state, target_pos, target_rpy, target_vel):
        self.targets.append((target_pos, target_vel))
        return np.full(4, 14468.0), None, None

    def reset(self):
        pass


def test_without_gym_pybullet_drones_one_line_names_the_install(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "gym_pybullet_drones", None)  # import fails as if not installed
    assert cli.main(["perf", "anchor", "--rounds", "1"]) == 2
    out, err = capsys.readouterr()
    assert out == ""
    (line,) = err.strip().splitlines()
    assert "gym-pybullet-drones is not installed" in line
    assert f"git+https://github.com/utiasDSL/gym-pybullet-drones@{anchor.UPSTREAM_COMMIT[:7]}" in line


def test_anchor_real_time_factor_is_simulated_over_cpu_seconds():
    clock = FakeClock()
    made = []

    def make():
        made.append((FakeAviary(clock, cost=0.002), FakePID()))
        return made[-1]

    r = anchor.measure_anchor(seconds=10.0, hold=1.0, seed=3, make=make, clock=clock)
    env, pid = made[0]
    assert r["steps"] == 480 and r["sim_s"] == pytest.approx(10.0)
    assert r["cpu_s"] == pytest.approx(480 * 0.002)  # the untimed warm-up second is not counted
    assert r["rtf_cpu"] == pytest.approx((1 / 48) / 0.002)
    assert env.closed and len(env.actions) == 48 + 480
    # the PID's targets: 1 m of altitude, a horizontal velocity within the speed limit held 1 s
    speed = 0.03 * 30.0 / 3.6
    vels = np.array([v for _, v in pid.targets])
    assert np.all(np.abs(vels[:, :2]) <= speed) and np.all(vels[:, 2] == 0.0)
    assert np.all(np.array([p[2] for p, _ in pid.targets]) == anchor.ALTITUDE)
    assert len({tuple(v) for v in vels[48 : 48 + 48]}) == 1


def test_ratios_are_paired_by_round():
    rounds = [
        {anchor.ANCHOR: 10.0, "none": 70.0, "fastslam": 40.0},
        {anchor.ANCHOR: 5.0, "none": 30.0, "fastslam": 15.0},  # a slower round: both slow
        {anchor.ANCHOR: 8.0, "none": 52.0, "fastslam": 30.0},
    ]
    q = anchor.paired_ratios(rounds)
    assert set(q) == {"none", "fastslam"}
    assert q["none"] == pytest.approx({"rounds": 3, "median": 6.5, "min": 6.0, "max": 7.0, "rtf": 52.0})
    assert q["fastslam"] == pytest.approx({"rounds": 3, "median": 3.75, "min": 3.0, "max": 4.0, "rtf": 30.0})
    with pytest.raises(ValueError, match="gym-pybullet-drones"):
        anchor.paired_ratios([{"none": 1.0}])


def test_the_command_prints_each_ratio_and_its_verdict(monkeypatch, capsys):
    from safeteleop_gym.perf import shield

    clock = FakeClock()
    measure_anchor = anchor.measure_anchor

    def fake_anchor(seconds, hold, seed):  # 10.4x real time
        make = lambda: (FakeAviary(clock, 0.002), FakePID())  # noqa: E731
        return measure_anchor(seconds, hold, seed, make=make, clock=clock)

    ours = {None: 70.0, "fastslam": 40.0, "fastslam-guard": 20.0}
    monkeypatch.setattr(anchor, "load_anchor", lambda: None)
    monkeypatch.setattr(anchor, "measure_anchor", fake_anchor)
    monkeypatch.setattr(shield, "measure_env", lambda s, *_: {"rtf_cpu": ours[s]})
    assert cli.main(["perf", "anchor", "--rounds", "2", "--seconds", "1"]) == 1  # the guard misses 3x
    out = capsys.readouterr().out
    base = (1 / 48) / 0.002
    assert f"gym-pybullet-drones: {base:.1f}x real time (median)" in out
    lines = {line.split()[0]: line for line in out.splitlines() if line.strip()}
    assert f"{70 / base:5.2f}x gym-pybullet-drones" in lines["none"] and "met" in lines["none"]
    assert f"{40 / base:5.2f}x" in lines["fastslam"] and "not met" not in lines["fastslam"]
    assert f"{20 / base:5.2f}x" in lines["fastslam-guard"] and "not met" in lines["fastslam-guard"]
