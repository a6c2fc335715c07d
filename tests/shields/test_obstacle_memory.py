"""The obstacle memory: kernel and numpy twin equal; a cell is kept until a cone holding its centre
sees past it; cells out of view past the horizon are dropped."""

from __future__ import annotations

import math

import numpy as np
import pytest

from safeteleop_gym.occupancy_grid import OccupancyGrid
from safeteleop_gym.sensor_frame import SensorFrame, SonarStatus
from safeteleop_gym.sensors.presets import load_sensors
from shields import _memory_kernels
from shields.fastslam import FREE, OCCUPIED, UNKNOWN
from shields.obstacle_memory import ObstacleMemory, apply_reference, carve_reference

LAYOUT = load_sensors("paper-sim")[0]
RES = 0.5


def frame(t, ranges, status, yaw=0.0):
    ranges, status = np.asarray(ranges, dtype=np.float64), np.asarray(status, dtype=np.int8)
    attitude, velocity = np.array([0.0, 0.0, yaw]), np.full(3, np.nan)
    return SensorFrame(t, ranges, status, 1.5, attitude, velocity, LAYOUT)


def window(data):
    return OccupancyGrid(np.ascontiguousarray(data, dtype=np.int8), np.array([-2.0, -2.0, 0.0]), RES)


NO_ECHO = [SonarStatus.NO_ECHO] * LAYOUT.n


def test_a_cell_is_kept_until_a_cone_holding_its_centre_sees_past_it():
    memory = ObstacleMemory(LAYOUT, (8, 8, 8))
    data = np.full((8, 8, 8), FREE, dtype=np.int8)
    pillar = (5, 5, 3)  # centre (0.75, 0.75, 1.75): 45 deg left of the front sonar, between cones
    data[pillar] = OCCUPIED
    position = np.array([0.0, 0.0, 1.7])  # the front sonar (5 cm up) at the height of the centre
    memory.apply(window(data), np.array([-2.0, -2.0, 0.0]), frame(0.0, [5.0] * LAYOUT.n, NO_ECHO), position)
    data[pillar] = FREE  # the map forgets it (rays through the cell's empty part)
    out = memory.apply(
        window(data), np.array([-2.0, -2.0, 0.0]), frame(0.05, [5.0] * LAYOUT.n, NO_ECHO), position
    )
    assert out.data[pillar] == OCCUPIED  # no cone holds its centre: kept
    # Yawed 45 deg left, the front cone's core looks straight at it and sees nothing within 5 m.
    out = memory.apply(
        window(data),
        np.array([-2.0, -2.0, 0.0]),
        frame(0.1, [5.0] * LAYOUT.n, NO_ECHO, yaw=math.pi / 4),
        position,
    )
    assert out.data[pillar] == FREE and memory.cleared == 1


def test_an_echo_nearer_than_the_cell_does_not_clear_it():
    memory = ObstacleMemory(LAYOUT, (8, 8, 8))
    data = np.full((8, 8, 8), UNKNOWN, dtype=np.int8)
    data[6, 4, 3] = OCCUPIED  # centre (1.25, 0.25, 1.75), ahead
    position = np.array([0.0, 0.0, 1.5])
    ranges = [0.6] + [5.0] * (LAYOUT.n - 1)  # the front sonar echoes at 0.6 m
    status = [SonarStatus.VALID] + NO_ECHO[1:]
    memory.apply(window(data), np.array([-2.0, -2.0, 0.0]), frame(0.0, ranges, status), position)
    data[6, 4, 3] = UNKNOWN
    out = memory.apply(window(data), np.array([-2.0, -2.0, 0.0]), frame(0.05, ranges, status), position)
    assert out.data[6, 4, 3] == OCCUPIED


def test_out_of_view_past_the_horizon_is_forgotten():
    memory = ObstacleMemory(LAYOUT, (16, 16, 8), horizon=5.0)
    data = np.full((8, 8, 8), FREE, dtype=np.int8)
    data[1, 1, 1] = OCCUPIED
    silent = frame(0.0, [math.nan] * LAYOUT.n, [SonarStatus.INVALID] * LAYOUT.n)
    memory.apply(window(data), np.zeros(3) - [2.0, 2.0, 0.0], silent, np.zeros(3))
    assert memory.kept.sum() == 1
    far = OccupancyGrid(np.full((8, 8, 8), FREE, dtype=np.int8), np.array([2.0, 2.0, 0.0]), RES)  # elsewhere
    memory.apply(far, np.array([-2.0, -2.0, 0.0]), silent, np.zeros(3))
    data[1, 1, 1] = FREE
    late = frame(6.0, [math.nan] * LAYOUT.n, [SonarStatus.INVALID] * LAYOUT.n)
    out = memory.apply(window(data), np.array([-2.0, -2.0, 0.0]), late, np.zeros(3))
    assert out.data[1, 1, 1] == FREE


@pytest.mark.parametrize("seed", range(8))
def test_kernel_equals_reference(seed):
    rng = np.random.default_rng(seed)
    shape = (12, 10, 6)
    kept = rng.random(shape) < 0.2
    carved = rng.random(shape) < 0.3
    kept[rng.random(shape[:2]) < 0.4] = False  # whole columns: the kernel's short cut
    carved[rng.random(shape[:2]) < 0.4] = False
    last = rng.uniform(0.0, 10.0, shape).astype(np.float32)
    data = rng.choice(np.int8([FREE, FREE, UNKNOWN, OCCUPIED]), size=(7, 6, 5))
    lo = rng.integers(-3, 8, 3)
    s = 4
    origins = rng.uniform(-2, 2, (s, 3))
    axes = rng.normal(size=(s, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    free_to, cos_half = rng.uniform(0.5, 5.0, s), np.cos(rng.uniform(0.1, 0.6, s))
    origin = rng.uniform(-3, 0, 3)
    args = (10.0, 3.0, origins, axes, free_to, cos_half, origin, 0.5)
    k1, l1, d1 = kept.copy(), last.copy(), data.copy()
    k2, l2, d2 = kept.copy(), last.copy(), data.copy()
    # The kernel's column summaries, as ObstacleMemory keeps them; some columns neither kept nor carved.
    kept_column = kept.sum(axis=2, dtype=np.int32)
    carved_column = carved.any(axis=2)
    c1 = _memory_kernels.apply(d1, k1, l1, carved, kept_column, carved_column, lo, *args)
    c2 = apply_reference(d2, k2, l2, carved, lo, *args)
    assert c1 == c2
    np.testing.assert_array_equal(k1, k2)
    np.testing.assert_array_equal(l1, l2)
    np.testing.assert_array_equal(d1, d2)
    np.testing.assert_array_equal(kept_column, k2.sum(axis=2))


@pytest.mark.parametrize("seed", range(4))
def test_carve_kernel_equals_reference(seed):
    """Balls anywhere (partly or wholly off the map) and on cell faces and corners (the ties of
    ``< radius**2``): the kernel marks exactly the twin's cells."""
    rng = np.random.default_rng(seed)
    marked = 0
    for i in range(300):
        res = float(rng.choice([0.25, 0.5, 1.0]))
        origin = rng.uniform(-3.0, 0.0, 3)
        if i % 2:
            position = origin + rng.integers(-2, 14, 3) * res + rng.choice([0.0, 0.5 * res], 3)
            radius = float(rng.choice([0.38, 0.5 * res, res, math.sqrt(2) * 0.5 * res]))
        else:
            position, radius = rng.uniform(-4.0, 4.0, 3), float(rng.uniform(0.05, 1.5))
        got, want = np.zeros((12, 10, 6), dtype=bool), np.zeros((12, 10, 6), dtype=bool)
        column = np.zeros((12, 10), dtype=bool)
        _memory_kernels.carve(got, column, position, origin, res, radius)
        carve_reference(want, position, origin, res, radius)
        np.testing.assert_array_equal(got, want)
        np.testing.assert_array_equal(column, want.any(axis=2))
        marked += int(want.any())
    assert marked >= 50  # the balls do reach the map: the marks compared are not all empty


def test_the_hull_carves_free_space_an_echo_can_refill():
    memory = ObstacleMemory(LAYOUT, (8, 8, 8))
    origin = np.array([-2.0, -2.0, 0.0])
    memory.carve(origin, RES, np.array([0.0, 0.0, 1.5]), 0.38)
    assert memory.carved.sum() == 8  # the ball of 0.38 m about a cell corner overlaps 2 x 2 x 2 cells
    data = np.full((8, 8, 8), UNKNOWN, dtype=np.int8)
    data[4, 3, 3] = OCCUPIED  # one of the carved cells, marked by an echo since
    silent = frame(0.0, [math.nan] * LAYOUT.n, [SonarStatus.INVALID] * LAYOUT.n)
    out = memory.apply(window(data), origin, silent, np.zeros(3))
    assert out.data[4, 4, 3] == FREE and out.data[4, 3, 3] == OCCUPIED and out.data[0, 0, 0] == UNKNOWN


def test_only_the_core_of_a_cone_clears_when_asked():
    """With ``core=0.5`` a cell 13 deg off the front sonar's axis (inside the 15 deg cone, outside
    its 7.5 deg core) stays remembered under a no-echo reading."""
    memory = ObstacleMemory(LAYOUT, (8, 8, 8), core=0.5)
    origin = np.array([-2.0, -2.0, 0.0])
    data = np.full((8, 8, 8), FREE, dtype=np.int8)
    data[6, 4, 3] = OCCUPIED  # centre (1.25, 0.25, 1.75)
    bearing = math.atan2(0.25, 1.25 - 0.2)  # 13.4 deg from the front sonar at x = 0.2
    position = np.array([0.0, 0.0, 1.7])
    memory.apply(window(data), origin, frame(0.0, [5.0] * LAYOUT.n, NO_ECHO), position)
    data[6, 4, 3] = FREE
    out = memory.apply(window(data), origin, frame(0.05, [5.0] * LAYOUT.n, NO_ECHO), position)
    assert math.radians(7.5) < bearing < math.radians(15.0) and out.data[6, 4, 3] == OCCUPIED


def test_beyond_the_detection_range_a_reading_clears_nothing():
    # The first test's pillar, its centre 0.86 m from the front sonar once yawed toward it: a cone
    # that sees nothing within 5 m clears it, unless the sonar's detection range is shorter.
    data = np.full((8, 8, 8), FREE, dtype=np.int8)
    pillar = (5, 5, 3)
    data[pillar] = OCCUPIED
    position = np.array([0.0, 0.0, 1.7])
    looking = frame(0.05, [5.0] * LAYOUT.n, NO_ECHO, yaw=math.pi / 4)
    for detection_range, cleared in ((0.5, False), (1.0, True)):
        memory = ObstacleMemory(LAYOUT, (8, 8, 8), detection_range=detection_range)
        memory.apply(
            window(data), np.array([-2.0, -2.0, 0.0]), frame(0.0, [5.0] * LAYOUT.n, NO_ECHO), position
        )
        forgot = data.copy()
        forgot[pillar] = FREE
        out = memory.apply(window(forgot), np.array([-2.0, -2.0, 0.0]), looking, position)
        assert (out.data[pillar] == FREE) == cleared


def test_each_particle_remembers_its_own_map_and_resampling_copies_memories():
    # Two particles' maps put one echo in different cells: the memory of the estimate is its own
    # particle's, not the union of every particle that was ever best.
    memory = ObstacleMemory(LAYOUT, (8, 8, 8), particles=3)
    silent = frame(0.0, [np.nan] * LAYOUT.n, [SonarStatus.INVALID] * LAYOUT.n)
    origin, position = np.array([-2.0, -2.0, 0.0]), np.zeros(3)
    a, b = (6, 4, 3), (6, 5, 3)
    for particle, cell in ((0, a), (1, b)):
        data = np.full((8, 8, 8), FREE, dtype=np.int8)
        data[cell] = OCCUPIED
        memory.particle = particle
        memory.apply(window(data), origin, silent, position)
    empty = window(np.full((8, 8, 8), FREE, dtype=np.int8))
    memory.particle = 1
    out = memory.apply(empty, origin, silent, position)
    assert out.data[b] == OCCUPIED and out.data[a] == FREE
    memory.resample([0, 0, 2])  # slot 1 now holds particle 0 (its pose, its map, its memory)
    out = memory.apply(empty, origin, silent, position)
    assert out.data[a] == OCCUPIED and out.data[b] == FREE
    with pytest.raises(ValueError, match="source"):
        memory.resample([0, 1])


def test_column_summaries_follow_the_cells_through_a_flight_and_resampling():
    """The kernel's short cut is exact only while ``_kept_column`` counts each column's kept cells
    and ``_carved_column`` marks the columns with a carved one: both hold after a guarded flight
    among pillars and after memories are resampled."""
    import gymnasium as gym

    import safeteleop_gym
    from agents import make_pilot

    env = gym.make(safeteleop_gym.ENV_ID, world="forest", task="goal", shield="fastslam-guard")
    pilot = make_pilot("straight", seed=0)
    obs, info = env.reset(seed=0)
    pilot.reset(seed=0)
    memory = env.get_wrapper_attr("shield").memory
    for _ in range(80):
        obs, _, term, trunc, info = env.step(pilot.act(obs, info))
        if term or trunc:
            break
    env.close()
    assert memory.kept.any() and memory.carved.any()
    np.testing.assert_array_equal(memory._kept_column, memory.kept_by_particle.sum(axis=3))
    np.testing.assert_array_equal(memory._carved_column, memory.carved.any(axis=2))

    many = ObstacleMemory(LAYOUT, (8, 8, 8), particles=3)
    data = np.full((8, 8, 8), FREE, dtype=np.int8)
    data[5, 5, 3] = OCCUPIED
    many.particle = 1
    many.apply(window(data), np.array([-2.0, -2.0, 0.0]), frame(0.0, [5.0] * LAYOUT.n, NO_ECHO), np.zeros(3))
    many.resample([1, 1, 2])
    np.testing.assert_array_equal(many._kept_column, many.kept_by_particle.sum(axis=3))
    assert many._kept_column[0].sum() == 1
