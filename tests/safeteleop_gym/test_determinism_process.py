"""A seed gives the same episode in a fresh worker process (``spawn``) as in this one.

Each episode is hashed over every observation and every ``info`` (ground truth, the sensor frame
the shield saw, the shield's decision) for 100 steps of a seeded random pilot. A worker process
started with ``spawn`` shares no state with this one (no RNG, no cache, no PyBullet client), so
equal hashes mean the episode depends on its seed alone.
"""

from __future__ import annotations

import hashlib
import multiprocessing as mp
from collections.abc import Mapping
from typing import Any

import numpy as np
import pytest

STEPS = 100


def _feed(h, value: Any) -> None:
    """Hash ``value`` exactly (arrays by their bytes; NaN hashes as NaN)."""
    if isinstance(value, Mapping):
        for k in sorted(value):
            h.update(str(k).encode())
            _feed(h, value[k])
    elif isinstance(value, list | tuple):
        for v in value:
            _feed(h, v)
    elif hasattr(value, "sonar_range"):  # a SensorFrame
        for name in ("t", "sonar_range", "sonar_status", "altitude", "attitude", "velocity"):
            _feed(h, getattr(value, name))
    elif isinstance(value, np.ndarray | np.generic | float | int | bool):
        a = np.asarray(value)
        h.update(str(a.dtype).encode() + a.tobytes())
    else:
        h.update(repr(value).encode())


def episode_hash(seed: int, kwargs: dict[str, Any], steps: int = STEPS) -> str:
    """Fly ``steps`` steps of a seeded random pilot (reset on termination); hash everything seen."""
    import gymnasium as gym

    import safeteleop_gym  # noqa: F401

    env = gym.make("SafeTeleop/Quadrotor-v0", **kwargs)
    try:
        pilot = np.random.default_rng(seed + 1)
        h = hashlib.sha256()
        obs, info = env.reset(seed=seed)
        _feed(h, obs)
        _feed(h, info)
        for _ in range(steps):
            action = np.clip(pilot.normal([0.6, 0.0, 0.0, 0.0], 0.5), -1, 1).astype(np.float32)
            obs, reward, terminated, truncated, info = env.step(action)
            _feed(h, (obs, reward, terminated, truncated, info))
            if terminated or truncated:
                obs, info = env.reset()
                _feed(h, (obs, info))
        return h.hexdigest()
    finally:
        env.close()


CASES = {
    "plain": {"world": "room", "task": "goal"},
    "clutter-harsh": {"world": "clutter", "task": "goal", "faults": "harsh"},
    "fastslam-harsh": {"world": "room", "task": "goal", "shield": "fastslam", "faults": "harsh"},
}


@pytest.mark.parametrize("case", list(CASES))
def test_a_seed_gives_the_same_episode_in_a_spawned_worker(case):
    kwargs = CASES[case]
    here = episode_hash(7, kwargs)
    assert episode_hash(7, kwargs) == here  # and twice in this process
    with mp.get_context("spawn").Pool(1) as pool:
        there = pool.apply(episode_hash, (7, kwargs))
    assert there == here
    assert episode_hash(8, kwargs) != here  # the hash sees the seed
