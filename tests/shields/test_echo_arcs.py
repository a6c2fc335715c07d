"""No echo left unexplained (shields/echo_arcs.py): an echo whose explaining cell is cleared hands
the cells of its remaining points to the memory, once; an echo the map never explained, or whose
points a later reading has seen past, hands nothing."""

from __future__ import annotations

import numpy as np

from safeteleop_gym.occupancy_grid import OccupancyGrid
from safeteleop_gym.sensor_frame import SensorFrame, SonarStatus
from safeteleop_gym.sensors.presets import load_sensors
from shields.echo_arcs import EchoArcs
from shields.fastslam import FREE, OCCUPIED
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
