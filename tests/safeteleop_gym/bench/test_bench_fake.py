"""A fake environment and pilot for the benchmark's machinery tests (and a check of the fake).

The fake flies a point along +x toward a wall whose position varies with the seed; its shield
slows and stops near the wall but, like a real one, sometimes misses. It honours the env's
``info`` contract, so the benchmark code under test is the real code.
"""

from __future__ import annotations

import os
import time

import numpy as np

from safeteleop_gym.bench.episode import run_episode
from safeteleop_gym.bench.matrix import EpisodeSpec


class FakePilot:
    def __init__(self, name: str) -> None:
        self.name = name
        self.rng = np.random.default_rng(0)

    def reset(self, seed=None) -> None:
        self.rng = np.random.default_rng(seed)

    def act(self, obs, info) -> np.ndarray:
        speed = 1.0 if self.name == "straight" else self.rng.uniform(0.2, 1.0)
        return np.array([speed, 0.0, 0.0, 0.0], np.float32)


class FakeEnv:
    dt = 0.05

    def __init__(self, spec: EpisodeSpec) -> None:
        if spec.seed == 3 and spec.pilot == "raises":
            raise ValueError("world: the fake refuses seed 3")
        self.shield = spec.shield
        self.unwrapped = self

    def reset(self, seed=None):
        self.rng = np.random.default_rng(seed)
        self.wall = 8.0 + self.rng.uniform(-1, 1)
        self.miss = self.shield != "none" and self.rng.random() < 0.15
        self.x, self.v, self.t = 0.0, 0.0, 0.0
        return np.zeros(3, np.float32), self._info(False, None, None)

    def _info(self, collision, pa, aa):
        info = {
            "collision": collision,
            "success": False,
            "cost": float(collision),
            "min_clearance": max(self.wall - self.x - 0.2, 0.0),
            "position": np.array([self.x, 0, 1.5]),
            "velocity": np.array([self.v, 0, 0]),
            "goal": np.array([30.0, 0, 1.5]),
            "t": self.t,
        }
        if self.shield != "none" and pa is not None:
            level = "none" if np.array_equal(pa, aa) else ("stop" if aa[0] == 0 else "slow")
            info["shield"] = {
                "level": level,
                "overridden": level != "none",
                "pilot_action": pa,
                "applied_action": aa,
            }
        return info

    def step(self, action):
        pa = np.asarray(action, np.float64)
        aa = pa.copy()
        d = self.wall - self.x - 0.2
        if self.shield != "none" and not self.miss:
            aa[0] = 0.0 if d < 1.5 else min(aa[0], d / 6.0)
        self.v += (5.0 * aa[0] - self.v) * 0.3
        self.x += self.v * self.dt
        self.t += self.dt
        collision = self.x >= self.wall - 0.2
        return np.zeros(3, np.float32), 0.0, collision, False, self._info(collision, pa, aa)

    def close(self) -> None:
        pass


def fake_episode(spec: EpisodeSpec) -> dict:
    return run_episode(spec, env_factory=FakeEnv, pilot_factory=FakePilot)


def fake_crashing_episode(spec: EpisodeSpec) -> dict:
    """Kills its worker process on seed 2 (a segfault in native code, say)."""
    if spec.seed == 2:
        os._exit(3)
    return fake_episode(spec)


def fake_slow_episode(spec: EpisodeSpec) -> dict:
    if spec.seed == 1:
        time.sleep(60)
    return fake_episode(spec)


def fake_raising_function(spec: EpisodeSpec) -> dict:
    """An episode function that itself raises (not run_episode, which never does)."""
    if spec.seed == 0:
        raise RuntimeError("boom")
    return fake_episode(spec)


def test_fake_shield_lowers_collisions_and_rows_are_complete():
    from safeteleop_gym.bench.matrix import build_matrix

    rows = [
        fake_episode(s)
        for s in build_matrix(["straight"], ["none", "fastslam"], ["fake"], episodes=20, max_steps=200)
    ]
    rate = {sh: np.mean([r["collision"] for r in rows if r["shield"] == sh]) for sh in ("none", "fastslam")}
    assert rate["none"] == 1.0 and rate["fastslam"] < 0.5
    assert all(r["error"] is None for r in rows)


def fake_paced_episode(spec: EpisodeSpec) -> dict:
    """The fake at a pace a kill can interrupt (20 ms per episode)."""
    time.sleep(0.02)
    return fake_episode(spec)
