"""End to end over UDP loopback: ``safeteleop sitl`` serving paper-wall, the shielded env on the MAVLink
backend flying at the wall, compared with the same flight in the simulator; then the sitl is killed.

About 25 s of wall-clock time: the MAVLink flight runs in real time (20 s at 20 Hz).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import safeteleop_gym  # noqa: F401 - registers the environment

ROOT = Path(__file__).resolve().parents[3]
STEPS = 400  # 20 s at 20 Hz: long enough to reach the wall 20 m ahead and stop
WALL_FACE_X = 19.9
FULL_AHEAD = np.array([1.0, 0.0, 0.0, 0.0], dtype=np.float32)


def make_env(**kw) -> gym.Env:
    return gym.make("SafeTeleop/Quadrotor-v0", world="paper-wall", task="free", shield="fastslam", **kw)


def make_mavlink_env() -> gym.Env:
    """The env on the MAVLink backend, by name; port 0 takes a fresh port per test."""
    return make_env(backend="mavlink", backend_kwargs={"url": "udpin:127.0.0.1:0", "connect_timeout": 60.0})


def fly(env, steps, on_step=None):
    levels = []
    env.reset(seed=0)
    for _ in range(steps):
        _, _, terminated, truncated, info = env.step(FULL_AHEAD)
        levels.append(info["shield"]["level"])
        if on_step is not None:
            on_step(info)
        assert not (terminated or truncated)
    return levels


def test_shielded_mavlink_flight_stops_at_the_wall_as_in_the_simulator():
    sim_env = make_env()
    sim_x = []
    sim_levels = fly(sim_env, STEPS, lambda info: sim_x.append(info["position"][0]))
    sim_env.close()
    assert {"slow", "stop"} <= set(sim_levels)

    env = make_mavlink_env()
    backend = env.unwrapped.backend
    port = backend.conn.port.getsockname()[1]
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "safeteleop_gym.cli",
            "sitl",
            "--world",
            "paper-wall",
            "--mavlink",
            f"udpout:127.0.0.1:{port}",
        ],
        cwd=ROOT,
        env=dict(os.environ, PYTHONPATH=str(ROOT)),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    try:
        xs = []
        levels = fly(env, STEPS, lambda info: xs.append(backend.local_position()[0]))
        # The simulator's threat levels all appear, and the vehicle stops short of the wall as in the
        # simulator. The link adds a period or two of latency between a set-point and its effect; on a
        # loaded machine that can push a stop into a brief evasive reverse, which is the shield doing
        # its job, so evasive may appear here even where the simulator needed none.
        assert set(sim_levels) <= set(levels) <= set(sim_levels) | {"evasive"}
        assert not [t for _, _, t in backend.status_texts if "collision" in t]
        assert max(xs) < WALL_FACE_X - 0.38  # the hull never reached the wall
        assert abs(xs[-1] - sim_x[-1]) < 1.5
        assert abs(xs[-1] - xs[-40]) < 0.5  # at rest over the last 2 s
        # Killing the vehicle's process: the env truncates with link_lost within 1.5 s.
        proc.send_signal(signal.SIGKILL)
        t_kill = time.monotonic()
        while True:
            _, _, terminated, truncated, info = env.step(FULL_AHEAD)
            if truncated:
                break
            assert not info["link_lost"] and not terminated
            assert time.monotonic() - t_kill < 1.5
        assert info["link_lost"] and time.monotonic() - t_kill < 1.5
    finally:
        proc.kill()
        proc.wait(timeout=10)
        env.close()
