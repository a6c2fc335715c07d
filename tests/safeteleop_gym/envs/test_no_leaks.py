"""No simulator outlives its env: failed makes close what they opened, dropped envs are finalized,
and close() closes the backend even when the flight recorder cannot finish its log."""

from __future__ import annotations

import gc

import gymnasium as gym
import numpy as np
import pybullet as p
import pytest

import safeteleop_gym  # noqa: F401 - registers the env
from safeteleop_gym.backends import pybullet_world
from safeteleop_gym.backends.flight_log import FlightRecorder
from safeteleop_gym.errors import ConfigError, FlightLogError

MAKE = {"world": "paper-wall", "task": "free"}


@pytest.fixture
def clients(monkeypatch):
    """The PyBullet client ids connected during the test."""
    opened: list[int] = []
    connect = pybullet_world.p.connect

    def recording(*args, **kwargs):
        cid = connect(*args, **kwargs)
        opened.append(cid)
        return cid

    monkeypatch.setattr(pybullet_world.p, "connect", recording)
    return opened


def connected(cid: int) -> bool:
    return bool(p.getConnectionInfo(physicsClientId=cid)["isConnected"])


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"faults": {"stuck_sonar": 17}}, "faults.stuck_sonar: index 17 out of range"),
        ({"record": "/nonexistent-dir/flight.jsonl"}, "record: cannot write a flight log"),
        ({"shield": "reactive", "shield_kwargs": {"no_such": 1}}, "no_such"),
        (
            {"shield": "fastslam", "shield_kwargs": {"num_particles": 10**6}},
            "num_particles: 1000000 particles",
        ),
    ],
)
def test_a_failed_make_closes_what_it_opened(clients, kwargs, message):
    with pytest.raises(ConfigError, match=message):
        gym.make("SafeTeleop/Quadrotor-v0", **MAKE, **kwargs)
    assert clients and not any(connected(c) for c in clients)


def test_an_env_dropped_without_close_releases_its_client(clients):
    env = gym.make("SafeTeleop/Quadrotor-v0", shield="reactive", **MAKE)
    env.reset(seed=0)
    env.step(np.zeros(4, np.float32))
    (cid,) = clients
    assert connected(cid)
    del env
    gc.collect()
    assert not connected(cid)


def test_close_closes_the_backend_even_when_the_recorder_fails(clients, tmp_path, monkeypatch):
    env = gym.make("SafeTeleop/Quadrotor-v0", record=tmp_path / "f.jsonl", **MAKE)
    env.reset(seed=0)
    recorder = env
    while not isinstance(recorder, FlightRecorder):  # inside gym.make's own wrappers
        recorder = recorder.env

    def full_disk():
        raise FlightLogError("flight log 'f.jsonl': cannot write: No space left on device")

    monkeypatch.setattr(recorder.writer, "close", full_disk)
    with pytest.raises(FlightLogError, match="No space left"):
        env.close()
    (cid,) = clients
    assert not connected(cid)
