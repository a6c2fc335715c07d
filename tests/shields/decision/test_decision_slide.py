"""The guard's decision block passes what is in the way instead of hovering before it.

``DecisionBlock.slide``: a command an occupied cell caps is turned, up to 75 deg either way, to the
nearest velocity the speed cap allows; ``look_at_blocking_cell``: active perception faces the
unknown cell that blocks the command. Hand-built 0.5 m maps; the paper's block (neither set) is
the reference each test compares against.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from safeteleop_gym.occupancy_grid import FREE, OCCUPIED, UNKNOWN, OccupancyGrid
from safeteleop_gym.sensors.presets import load_sensors
from shields.decision import DecisionBlock, DecisionConfig
from shields.decision.block import SLIDE_ANGLES_DEG

LAYOUT = load_sensors("paper-sim")[0]
ORIGIN = np.array([-5.0, -5.0, 0.0])
RES = 0.5
P = np.array([0.25, 0.25, 1.5])


def block(slide: bool = True, look: bool = False) -> DecisionBlock:
    b = DecisionBlock(LAYOUT, DecisionConfig(volume="hull"), name="guard")
    b.slide_angles = tuple(math.radians(a) for a in SLIDE_ANGLES_DEG) if slide else ()
    b.look_at_blocking_cell = look
    return b


def grid_with(cells=(), fill=FREE, cls=OCCUPIED) -> OccupancyGrid:
    """Cells x, y in [-5, 15) x [-5, 5), z in [0, 4); ``cells`` (world x, y of any point in the
    cell) get ``cls`` in every layer."""
    data = np.full((40, 20, 8), fill, dtype=np.int8)
    for x, y in cells:
        data[int((x - ORIGIN[0]) / RES), int((y - ORIGIN[1]) / RES), :] = cls
    return OccupancyGrid(data, ORIGIN, RES)


def applied_velocity(d, cfg: DecisionConfig) -> np.ndarray:
    return np.asarray(cfg.action_scales.flown(d.applied_action)[:3], dtype=np.float64)


def bound_along(b: DecisionBlock, grid, v) -> float:
    """v_allow of the obstacle distance along ``v``'s own direction (the block's invariant)."""
    n = float(np.linalg.norm(v))
    hit = b.sweep(grid, int(FREE), P, v / n)
    return b.config.classifier.allowed_speed(hit.obstacle(b.config.unknown_threshold))


# A pillar's cell 2 m ahead, its centre 0.5 m left of the path (the hull reaches 0.43 m off it).
PILLAR_AHEAD = [(2.4, 0.6)]


def test_a_pillar_ahead_is_passed_beside_not_hovered_before():
    grid = grid_with(PILLAR_AHEAD)
    paper, guard = block(slide=False), block()
    straight = applied_velocity(
        paper.decide(grid, P, (0, 0, 0), 0.0, (1, 0, 0, 0), vertical=None), paper.config
    )
    d = guard.decide(grid, P, (0, 0, 0), 0.0, (1, 0, 0, 0))
    v = applied_velocity(d, guard.config)
    assert straight[1] == pytest.approx(0.0, abs=1e-6) and straight[0] < 2.0  # capped, straight on
    assert v[1] < -0.1  # turned away from the pillar (right)
    assert v[0] > straight[0] + 0.5  # more of the pilot's command kept
    assert np.linalg.norm(v) <= bound_along(guard, grid, v) + 1e-6  # still stoppable along its way
    assert d.level != "none" and d.overridden


def test_the_slide_never_exceeds_the_pilot_along_its_own_direction():
    grid = grid_with(PILLAR_AHEAD)
    b = block()
    d = b.decide(grid, P, (0, 0, 0), 0.0, (0.6, 0.0, 0.0, 0.0))  # 3 m/s
    v = applied_velocity(d, b.config)
    pilot = np.array([3.0, 0.0, 0.0])
    assert v @ pilot / np.linalg.norm(pilot) <= 3.0 + 1e-6
    assert np.linalg.norm(pilot - v) < np.linalg.norm(
        pilot - applied_velocity(block(False).decide(grid, P, (0, 0, 0), 0.0, (0.6, 0, 0, 0)), b.config)
    )


def test_within_the_clearance_of_an_obstacle_the_slide_steps_sideways_never_toward_it():
    # Stopped 0.5 m before a pillar cell dead ahead (its face 0.55 m from the centre): every turn
    # up to 75 deg still approaches it. The paper's block hovers there for good; the guard's steps
    # sideways (nothing toward the face), at the widest turn's speed, to where a turn passes.
    grid = grid_with([(0.9, 0.25)])
    paper = applied_velocity(block(slide=False).decide(grid, P, (0, 0, 0), 0.0, (1, 0, 0, 0)), block().config)
    d = block().decide(grid, P, (0, 0, 0), 0.0, (1, 0, 0, 0))
    v = applied_velocity(d, block().config)
    assert np.linalg.norm(paper) <= 1e-6  # hover
    assert v[0] <= 1e-6  # nothing toward the face
    assert abs(v[1]) == pytest.approx(5.0 * math.cos(math.radians(max(SLIDE_ANGLES_DEG))), rel=1e-6)
    assert d.level == "slow" and d.overridden
    # With the way sideways blocked too (cells beside the vehicle within the clearance), it hovers.
    boxed = grid_with([(0.9, 0.25), (0.25, 0.9), (0.25, -0.4)])
    v = applied_velocity(block().decide(boxed, P, (0, 0, 0), 0.0, (1, 0, 0, 0)), block().config)
    assert np.linalg.norm(v) <= 1e-6


def test_a_wall_straight_ahead_is_approached_no_faster_than_the_cap():
    # A wall across the command, its face 2.25 m ahead: a turn only trades speed toward the wall for
    # speed along it; never more toward the wall than the straight command's cap.
    grid = grid_with([(2.7, y) for y in np.arange(-4.75, 5.0, 0.5)])
    paper, guard = block(slide=False), block()
    straight = applied_velocity(paper.decide(grid, P, (0, 0, 0), 0.0, (1, 0, 0, 0)), paper.config)
    v = applied_velocity(guard.decide(grid, P, (0, 0, 0), 0.0, (1, 0, 0, 0)), guard.config)
    assert v[0] <= straight[0] + 1e-6
    assert np.linalg.norm(v) <= bound_along(guard, grid, v) + 1e-6


def test_an_oblique_wall_is_slid_along():
    # A wall at 45 deg across the command (x + y = 3.5, 2.1 m off): turned along it, the command keeps more.
    cells = [(3.5 + t, -t) for t in np.arange(-4.0, 4.0, 0.25)]
    grid = grid_with(cells)
    paper, guard = block(slide=False), block()
    straight = applied_velocity(paper.decide(grid, P, (0, 0, 0), 0.0, (1, 0, 0, 0)), paper.config)
    v = applied_velocity(guard.decide(grid, P, (0, 0, 0), 0.0, (1, 0, 0, 0)), guard.config)
    assert v[0] > straight[0] and v[1] < 0.0  # along the wall, the way the command leans on it


def test_the_unknown_cell_beside_the_cone_is_looked_at():
    # At take-off the cells beside the hull near the vehicle are unknown; the front cone faces the
    # command (+x) but not the cell 0.6 m ahead and 0.5 m to the left that stops it.
    grid = grid_with([(0.9, 0.75)], cls=UNKNOWN)
    d_paper = block(slide=False).decide(grid, P, (0, 0, 0), 0.0, (1, 0, 0, 0))
    d_guard = block(look=True).decide(grid, P, (0, 0, 0), 0.0, (1, 0, 0, 0))
    assert d_paper.cell == "U" and not d_paper.active_perception  # covered: the paper's block waits
    assert d_guard.active_perception and d_guard.applied_action[3] > 0  # turns left, toward the cell
