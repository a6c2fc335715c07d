"""No echo left unexplained (shields/echo_arcs.py): an echo whose explaining cell is cleared hands
the cells of its remaining points to the memory, once; an echo the map never explained, or whose
points a later reading has seen past, hands nothing."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import safeteleop_gym  # noqa: F401  (registers the env ids)
from safeteleop_gym.occupancy_grid import OccupancyGrid
from safeteleop_gym.sensor_frame import SensorFrame, SonarStatus
from safeteleop_gym.sensors.presets import load_sensors
from shields import _echo_arcs_kernels
from shields.echo_arcs import (
    _CORNERS,
    TOLERANCE,
    EchoArcs,
    lost_echoes_reference,
    rule_out_reference,
)
from shields.fastslam import FREE, OCCUPIED, UNKNOWN
from shields.obstacle_memory import ObstacleMemory

LAYOUT = load_sensors("paper-sim")[0]
RES = 0.5
ORIGIN = np.array([-2.0, -4.0, 0.0])  # window corner, map frame; 16 x 16 x 8 cells
POSITION = np.array([0.0, 0.0, 1.5])
FRONT = 0


def frame(t, front_range=None):
    ranges = np.full(LAYOUT.n, 5.0)
    status = np.full(LAYOUT.n, SonarStatus.NO_ECHO, dtype=np.int8)
    if front_range is not None:
        ranges[FRONT], status[FRONT] = front_range, SonarStatus.VALID
    return SensorFrame(t, ranges, status, 1.5, np.zeros(3), np.full(3, np.nan), LAYOUT)


def cell_of(point):
    return tuple(np.floor((np.asarray(point) - ORIGIN) / RES).astype(int))


def look(memory: ObstacleMemory, f: SensorFrame):
    return memory._look(f, POSITION)


def echo_at_two_metres():
    """An echo of the front sonar at 2 m, its boresight's cell occupied (the map's attribution)."""
    arcs, memory = EchoArcs(LAYOUT), ObstacleMemory(LAYOUT, (16, 16, 8))
    data = np.full((16, 16, 8), FREE, dtype=np.int8)
    f = frame(0.0, 2.0)
    arcs.record(f, POSITION)
    bore = cell_of(arcs.points[FRONT, 0, 0])
    data[bore] = OCCUPIED
    assert len(arcs.unexplained(data, ORIGIN, RES)) == 0  # explained by the boresight's cell
    return arcs, memory, data, bore


def test_an_echo_whose_cell_is_cleared_hands_its_remaining_points_over_once():
    arcs, memory, data, bore = echo_at_two_metres()
    data[bore] = FREE  # the cell that explained it is cleared; every other arc cell is free
    cells = arcs.unexplained(data, ORIGIN, RES)
    assert len(cells) > 0
    handed = {tuple(c) for c in cells}
    assert bore in handed  # nothing has seen past the arc: every point remains
    assert len(arcs.unexplained(data, ORIGIN, RES)) == 0  # once per echo


def test_points_a_later_reading_sees_past_are_ruled_out():
    arcs, memory, data, bore = echo_at_two_metres()
    arcs.rule_out(look(memory, frame(0.05, 4.0)), POSITION, 0.38)  # the same cone sees 4 m
    assert not arcs.alive[FRONT, 0].any()
    data[bore] = FREE
    assert len(arcs.unexplained(data, ORIGIN, RES)) == 0


def test_an_echo_the_map_never_explained_hands_nothing():
    arcs = EchoArcs(LAYOUT)
    data = np.full((16, 16, 8), FREE, dtype=np.int8)  # the arc's own rays freed its cells
    arcs.record(frame(0.0, 2.0), POSITION)
    assert len(arcs.unexplained(data, ORIGIN, RES)) == 0


def test_the_up_and_down_sonars_are_left_to_the_vertical_governor():
    arcs = EchoArcs(LAYOUT)
    assert len(arcs.sonars) == 4 and all(abs(LAYOUT.directions[i][2]) < 0.5 for i in arcs.sonars)


def test_remembered_cells_are_kept_and_written_occupied():
    arcs, memory, data, bore = echo_at_two_metres()
    grid = OccupancyGrid(data.copy(), ORIGIN, RES)
    memory.remember(grid, ORIGIN, np.array([bore]), 0.1)
    assert grid.data[bore] == OCCUPIED and memory.kept[bore]
    # The memory keeps it while no cone holding its centre sees past it (the front reads 1 m, nearer).
    data[bore] = FREE
    out = memory.apply(OccupancyGrid(data.copy(), ORIGIN, RES), ORIGIN, frame(0.15, 1.0), POSITION)
    assert out.data[bore] == OCCUPIED


def random_arcs(rng, s=4, h=6, k=19):
    """Arcs whose points sit near cell faces (where rounding decides) in a 16 x 16 x 8 window."""
    cells = rng.integers(1, 15, (s, h, k, 3)).astype(np.float64)
    cells[..., 2] = rng.integers(1, 7, (s, h, k))
    cells[rng.random((s, h, k)) < 0.02] = -1.0  # a few outside the window
    points = ORIGIN + RES * (cells + rng.choice([0.0, 0.3, 0.5, 0.7, 1.0], (s, h, k, 3)))
    points += rng.normal(0.0, 0.02, points.shape)
    alive = rng.random((s, h, k)) < 0.3
    explained = rng.random((s, h)) < 0.5
    handed = explained & (rng.random((s, h)) < 0.3)  # handed implies explained
    return points, alive, explained, handed


@pytest.mark.parametrize("seed", range(8))
def test_lost_echoes_kernel_equals_reference(seed):
    rng = np.random.default_rng(seed)
    points, alive, explained, handed = random_arcs(rng)
    e1, h1, e2, h2 = explained.copy(), handed.copy(), explained.copy(), handed.copy()
    for p_free in (0.5, 0.9, 0.99, 0.999):  # steps: explained and handed carry over, cells clear
        data = rng.choice(np.int8([FREE, UNKNOWN, OCCUPIED]), size=(16, 16, 8), p=[p_free, 0, 1 - p_free])
        data[rng.random(data.shape) < 0.01 * (1 - p_free)] = UNKNOWN
        corners = _CORNERS * TOLERANCE
        got = _echo_arcs_kernels.lost_echoes(points, alive, e1, h1, data, ORIGIN, RES, corners)
        want = lost_echoes_reference(points, alive, e2, h2, data, ORIGIN, RES, TOLERANCE)
        np.testing.assert_array_equal(got, want)
        np.testing.assert_array_equal(e1, e2)
        np.testing.assert_array_equal(h1, h2)
    assert h1.sum() > handed.sum()  # some echo was lost: the comparison saw the hand-over


@pytest.mark.parametrize("seed", range(8))
def test_rule_out_kernel_equals_reference(seed):
    rng = np.random.default_rng(seed)
    points, alive, _, _ = random_arcs(rng)
    r = int(rng.integers(0, 5))
    axes = rng.normal(size=(r, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    look = (rng.uniform(-2, 2, (r, 3)), axes, rng.uniform(0.5, 5.0, r), np.cos(rng.uniform(0.1, 0.6, r)))
    position = rng.uniform(-1, 1, 3) + POSITION
    a1, a2 = alive.copy(), alive.copy()
    arcs = EchoArcs(LAYOUT)
    arcs.points, arcs.alive = points, a1
    arcs.rule_out(look if r else None, position, 0.9)
    rule_out_reference(points, a2, position, 0.9, look if r else None)
    np.testing.assert_array_equal(a1, a2)
    assert 0 < a1.sum() < alive.sum()  # some points ruled out, some kept


def test_the_guard_in_flight_hands_over_what_the_reference_would(monkeypatch):
    """Every call of a guard's flight through a forest, kernel against twin on the same state."""
    calls = {"lost": 0, "handed": 0}
    kernel = _echo_arcs_kernels.lost_echoes

    def both(points, alive, explained, handed, data, lo, res, corners):
        e2, h2 = explained.copy(), handed.copy()
        want = lost_echoes_reference(points, alive, e2, h2, data, lo, res, TOLERANCE)
        got = kernel(points, alive, explained, handed, data, lo, res, corners)
        np.testing.assert_array_equal(got, want)
        np.testing.assert_array_equal(explained, e2)
        np.testing.assert_array_equal(handed, h2)
        calls["lost"] += 1
        calls["handed"] += int(got.sum())
        return got

    env = gym.make("SafeTeleop/Quadrotor-v0", world="forest", split="train", shield="fastslam-guard")
    env.reset(seed=3)
    rng = np.random.default_rng(3)
    monkeypatch.setattr(_echo_arcs_kernels, "lost_echoes", both)
    for step in range(300):
        if step % 20 == 0:
            action = rng.uniform(-1.0, 1.0, 4).astype(np.float32)
        if any(env.step(action)[2:4]):
            env.reset()
    env.close()
    assert calls["lost"] >= 300
    assert calls["handed"] > 0  # the flight handed echoes over: the comparison saw it
