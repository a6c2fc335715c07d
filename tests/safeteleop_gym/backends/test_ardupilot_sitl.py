"""A genuine ArduCopter SITL flying in the project's world, with and without the fastslam shield.

The autopilot is the prebuilt ``arducopter`` (ArduPilot's own firmware built for Linux) found by
:func:`~safeteleop_gym.backends.ardupilot.launcher.find_binary`; this project's simulator is its
physics over the JSON interface. Each test boots it (about 40 s of simulated boot, run at 8x), then
flies in real time:

- with the shield: one command (``safeteleop sitl --autopilot ardupilot``) serves paper-wall, the
  env on ``backend="mavlink"`` takes off in GUIDED, flies full ahead at the wall with the fastslam
  shield (given the autopilot's stopping model), stops, lands; the physics' ground truth says the
  hull kept >= 0.3 m from the wall, and the autopilot's own dataflash log says the same;
- without a shield, on ``backend="ardupilot-sitl"`` (the same autopilot with ground truth in
  ``info``), the same flight ends in the wall.

About 1.5 minutes of wall-clock time each; the two run side by side under ``-n 2`` (separate
ArduPilot instances).
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import safeteleop_gym  # noqa: F401 - registers the environment
from safeteleop_gym.backends.ardupilot.backend import LINK_DEFAULTS
from safeteleop_gym.backends.ardupilot.braking import GuidedBraking
from safeteleop_gym.backends.ardupilot.launcher import find_binary

ROOT = Path(__file__).resolve().parents[3]
WALL_FACE_X = 19.9  # paper-wall: the wall's near face, m ahead of the start
HULL = 0.38
FULL_AHEAD = np.array([1.0, 0.0, 0.0, 0.0], dtype=np.float32)
STEPS = 360  # 18 s at 20 Hz: reach the wall 20 m ahead at up to 5 m/s and stop (or hit it)

pytestmark = pytest.mark.timeout(400)


def test_ardupilot_sitl_binary_is_found():
    # A missing binary is a failure here, not a skip: CI has it beside the repository.
    assert find_binary().is_file()


def _wait_for_line(proc: subprocess.Popen, needle: str, timeout: float) -> str:
    deadline = time.monotonic() + timeout
    seen = []
    while time.monotonic() < deadline:
        line = proc.stderr.readline().decode(errors="replace")
        if line:
            seen.append(line.strip())
            if needle in line:
                return line
        elif proc.poll() is not None:
            break
    raise AssertionError(f"no {needle!r} from the sitl within {timeout:g} s: {seen[-5:]}")


def _log_north_extent(path: Path) -> tuple[float, list[int]]:
    """The autopilot's own largest EKF north position (XKF1, core 0) and its flight modes, from its log."""
    from pymavlink import mavutil

    log = mavutil.mavlink_connection(str(path))
    north, modes = -math.inf, []
    while (msg := log.recv_match(type=["XKF1", "MODE"])) is not None:
        if msg.get_type() == "MODE":
            modes.append(int(msg.Mode))
        elif msg.C == 0:
            north = max(north, float(msg.PN))
    return north, modes


def test_ardupilot_sitl_fastslam_stops_before_the_wall_and_lands(tmp_path):
    env = gym.make(
        "SafeTeleop/Quadrotor-v0",
        world="paper-wall",
        task="free",
        shield="fastslam",
        shield_kwargs={"vehicle": GuidedBraking()},
        backend="mavlink",
        # A lock-step SITL on a loaded machine may pause for a moment (the vehicle with it): 2 s.
        backend_kwargs={"url": "udpin:127.0.0.1:0", "takeoff_altitude": 1.5, **LINK_DEFAULTS},
    )
    port = env.unwrapped.backend.conn.port.getsockname()[1]
    cmd = [
        sys.executable, "-m", "safeteleop_gym.cli", "sitl", "--autopilot", "ardupilot",
        "--world", "paper-wall", "--mavlink", f"udpout:127.0.0.1:{port}", "--log-dir", str(tmp_path),
    ]  # fmt: skip
    proc = subprocess.Popen(
        cmd,
        cwd=ROOT,
        env=dict(os.environ, PYTHONPATH=str(ROOT)),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    try:
        _wait_for_line(proc, "ready", timeout=180.0)
        env.reset(seed=0)
        backend = env.unwrapped.backend
        assert backend.armed
        levels = []
        for _ in range(STEPS):
            _, _, terminated, truncated, info = env.step(FULL_AHEAD)
            levels.append(info["shield"]["level"])
            assert not (terminated or truncated), info.get("link_lost")
        assert "stop" in levels  # the shield stopped the pilot's full-ahead command
        north = backend.local_position()[0]
        assert north > 15.0  # it did fly most of the way
        backend.land()
        deadline = time.monotonic() + 40.0
        while backend.armed and time.monotonic() < deadline:
            time.sleep(0.2)
        assert not backend.armed, "the autopilot did not land and disarm"
    finally:
        env.close()
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=60)
    summary = json.loads(out.decode().strip().splitlines()[-1])
    assert summary["collisions"] == 0
    assert summary["min_clearance_m"] >= 0.3, summary
    assert summary["final_position"][2] < 0.2  # back on the floor
    # The autopilot's own record of the flight: GUIDED, then LAND; its EKF's furthest north keeps
    # the hull >= 0.3 m from the wall (north is measured from the start, as the world's x).
    (log,) = (Path(p) for p in summary["logs"])
    assert log.stat().st_size > 100_000
    north, modes = _log_north_extent(log)
    assert 4 in modes and modes[-1] == 9  # GUIDED ... LAND
    assert 15.0 < north <= WALL_FACE_X - HULL - 0.3 + 0.05  # 5 cm: the EKF's error against truth


def test_ardupilot_sitl_without_a_shield_flies_into_the_wall():
    env = gym.make(
        "SafeTeleop/Quadrotor-v0", world="paper-wall", task="free", shield=None, backend="ardupilot-sitl"
    )
    try:
        env.reset(seed=0)
        collided = False
        for _ in range(STEPS):
            _, _, terminated, truncated, info = env.step(FULL_AHEAD)
            assert not truncated, info.get("link_lost")
            if info["collision"]:
                collided = True
                break
        assert collided, f"no contact; closest {info['min_clearance']:.2f} m at {info['position']}"
        assert info["position"][0] > WALL_FACE_X - HULL - 0.1
    finally:
        env.close()
