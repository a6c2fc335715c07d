"""Arguments beyond what the machine can hold or the vehicle can mean are one ConfigError naming
them, raised before anything large is allocated (never a MemoryError, OverflowError or a hang)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import safeteleop_gym  # noqa: F401 - registers the env
from safeteleop_gym import memory_budget
from safeteleop_gym.errors import ConfigError
from safeteleop_gym.worlds import load_world

MAKE = {"world": "room", "task": "free"}


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"faults": {"latency": 1e12}}, r"^faults.latency: must be at most 10 s, got 1e\+12$"),
        (
            {"faults": {"yaw_bias": 10**400}},
            r"^faults.yaw_bias: must be finite, got <an integer of about 401 digits>",
        ),
        ({"faults": {"velocity_bias": range(10**18)}}, r"^faults.velocity_bias: expected 3 numbers"),
        ({"max_speed": 1e308}, r"^max_speed: must be at most 100 m/s, got 1e\+308$"),
        ({"max_speed": 10**400}, r"^max_speed: must be a positive number, got <an integer"),
        ({"dt": 5.0}, r"^dt: must be at most 1 s, got 5$"),
        (
            {"backend_kwargs": {"vehicle": {"physics_hz": 1e9}}},
            r"^vehicle.physics_hz: must be at most 100000 Hz",
        ),
        ({"shield": "reactive", "shield_kwargs": [1, 2]}, r"^shield_kwargs: must be a dict"),
        (
            {"shield": "fastslam", "shield_kwargs": {"num_particles": 10**6}},
            r"^num_particles: 1000000 particles",
        ),
        ({"shield": "oracle", "shield_kwargs": {"resolution": 1e-300}}, r"^resolution: 1e-300 m cells over"),
        ({"shield": "oracle", "shield_kwargs": {"resolution": 0.01}}, r"use cells of at least 0.0\d+ m$"),
        ({"record_overwrite": "yes"}, r"^record_overwrite: must be True or False"),
    ],
)
def test_an_argument_out_of_range_is_one_config_error(kwargs, message):
    with pytest.raises(ConfigError, match=message):
        env = gym.make("SafeTeleop/Quadrotor-v0", **{**MAKE, **kwargs})
        try:
            env.reset(seed=0)
            env.step(np.zeros(4, np.float32))
        finally:
            env.close()


def test_a_grid_is_estimated_before_it_is_allocated():
    room = load_world("room")
    assert room.occupancy_grid(0.05).data.size < 1e7  # a fine grid still fits
    with pytest.raises(ConfigError, match="^resolution: .* use cells of at least"):
        room.occupancy_grid(0.005)
    with pytest.raises(ConfigError, match="^resolution: "):
        room.occupancy_grid(0.1, shape=(100_000, 100_000, 100_000))


def test_the_memory_budget_is_a_share_of_this_machine():
    assert memory_budget.budget_bytes() == int(
        memory_budget.MEMORY_FRACTION * memory_budget.physical_memory()
    )
    with pytest.raises(
        ConfigError, match=r"^n: a thing needs 1.02e\+03 TiB, more than the .* here \(25% of "
    ):
        memory_budget.check("n", 2**50, "a thing", "ask for less")
