"""The decision block's one-kernel step (``_kernels.decide_square``) against its Python twin.

``DecisionBlock.decide`` runs a step without options (square volume, no vertical governor, slide,
blocking-cell look or evasive filter) in the kernel; ``use_kernel = False`` runs the Python. Every
field of the two decisions must be equal, bit for bit, on random maps, poses, velocities and
commands that reach every level and branch.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from safeteleop_gym.occupancy_grid import FREE, OCCUPIED, UNKNOWN, OccupancyGrid
from safeteleop_gym.sensors.presets import load_sensors
from shields.decision import DecisionBlock, DecisionConfig, _kernels

LAYOUT = load_sensors("paper-sim")[0]


def _blocks(**config):
    fast = DecisionBlock(LAYOUT, DecisionConfig(**config), name="k")
    slow = DecisionBlock(LAYOUT, DecisionConfig(**config), name="k")
    slow.use_kernel = False
    return fast, slow


def _grid(rng, resolution):
    n = 17
    data = rng.choice(np.array([FREE, UNKNOWN, OCCUPIED], dtype=np.int8), size=(n, n, n), p=[0.8, 0.12, 0.08])
    data[:, :, 0] = OCCUPIED
    origin = rng.uniform(-1.0, 1.0, 3) - 0.5 * n * resolution
    return OccupancyGrid(np.ascontiguousarray(data), origin, resolution)


@pytest.mark.parametrize("resolution", [1.0, 0.5])
def test_kernel_step_equals_the_python_step(resolution, same_decision, kernel_calls):
    rng = np.random.default_rng(int(resolution * 100))
    fast, slow = _blocks()
    assert fast._square is not None
    ran = kernel_calls(fast, "_decide_square")
    levels = set()
    active = 0
    for _ in range(1500):
        grid = _grid(rng, resolution)
        pos = rng.uniform(-2.0, 2.0, 3) + np.array([0.0, 0.0, 1.0])
        kind = rng.integers(4)
        if kind == 0:
            vel = np.zeros(3)
        elif kind == 1:
            vel = rng.uniform(-6.0, 6.0, 3) * np.array([1.0, 1.0, 0.3])
        else:
            vel = rng.normal(0.0, 2.0, 3)
        action = rng.uniform(-1.2, 1.2, 4)
        if rng.random() < 0.15:
            action[:3] = 0.0
        if rng.random() < 0.1:
            action[0] = action[2]  # 45 deg climbs: active perception's horizontal bound
        outside = int(rng.choice([int(UNKNOWN), int(FREE)]))
        yaw = float(rng.uniform(-4.0, 4.0))
        a = fast.decide(grid, pos, vel, yaw, action, outside=outside)
        b = slow.decide(grid, pos, vel, yaw, action, outside=outside)
        same_decision(a, b)
        assert fast.last_command_hit == slow.last_command_hit or (
            (fast.last_command_hit.occupied, fast.last_command_hit.unknown)
            == (slow.last_command_hit.occupied, slow.last_command_hit.unknown)
        )
        levels.add(a.level)
        active += a.active_perception
    assert levels == {"none", "slow", "stop", "evasive"}
    assert active > 0 and len(ran) == 1500 and sum(ran) > 1400


def test_a_speed_beyond_the_braking_table_runs_the_python(same_decision):
    fast, slow = _blocks()
    grid = _grid(np.random.default_rng(1), 1.0)
    vel = (30.0, 0.0, 0.0)  # beyond the table's top speed (2 max_speed)
    same_decision(
        fast.decide(grid, (0.0, 0.0, 1.0), vel, 0.0, (1, 0, 0, 0)),
        slow.decide(grid, (0.0, 0.0, 1.0), vel, 0.0, (1, 0, 0, 0)),
    )


def test_options_and_the_hull_volume_run_the_python(same_decision):
    assert DecisionBlock(LAYOUT, DecisionConfig(volume="hull"))._square is None
    fast, slow = _blocks()
    fast.rest_speed = slow.rest_speed = 0.3
    rng = np.random.default_rng(3)
    for _ in range(200):
        grid = _grid(rng, 1.0)
        pos, vel, action = rng.uniform(-2, 2, 3), rng.normal(0, 1.0, 3), rng.uniform(-1, 1, 4)
        same_decision(fast.decide(grid, pos, vel, 0.3, action), slow.decide(grid, pos, vel, 0.3, action))


def test_helpers_equal_the_classifier():
    cfg = DecisionConfig()
    fp, speeds, distances, _, _ = DecisionBlock(LAYOUT, cfg)._square
    cls = cfg.classifier
    rng = np.random.default_rng(5)
    for d in [*rng.uniform(-1.0, 12.0, 3000), 0.0, cls.hull_radius + cls.margin, math.inf, 1e9]:
        assert _kernels._allowed(speeds, distances, fp, float(d)) == cls.allowed_speed(float(d))
    for v in rng.uniform(0.0, 9.99, 3000):
        assert _kernels._braking(distances, fp[_kernels.DP_DV], float(v)) == cls.stopping.distance(float(v))


def test_hypot_is_cpythons():
    rng = np.random.default_rng(11)
    pairs = rng.standard_normal((200_000, 2)) * 10.0 ** rng.uniform(-8.0, 8.0, (200_000, 1))
    got = [_kernels.hypot(a, b) for a, b in pairs.tolist()]
    assert got == [math.hypot(a, b) for a, b in pairs.tolist()]
    edge = [(0.0, 0.0), (-0.0, 3.0), (3.0, 4.0), (1e-310, 3e-310), (5e-324, 0.0), (1e308, 1e308), (-2.0, 0.0)]
    for a, b in edge:
        assert _kernels.hypot(a, b) == math.hypot(a, b)
    assert _kernels.hypot(math.inf, math.nan) == math.inf and math.isnan(_kernels.hypot(1.0, math.nan))
    assert _kernels.hypot_is_python()


def test_a_faulty_action_or_estimate_runs_the_python(same_decision):
    fast, slow = _blocks()
    grid = _grid(np.random.default_rng(2), 1.0)
    for pos, vel, action in [
        ((0.0, 0.0, 1.0), (1.0, 0.0, 0.0), (math.nan, 0.0, 0.0, 0.0)),
        ((0.0, 0.0, 1.0), (math.inf, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0)),
        ((0.0, math.nan, 1.0), (1.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0)),
    ]:
        same_decision(fast.decide(grid, pos, vel, 0.0, action), slow.decide(grid, pos, vel, 0.0, action))
