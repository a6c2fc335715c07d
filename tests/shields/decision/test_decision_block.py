"""The decision block (paper Fig. 2) on hand-built maps."""

from __future__ import annotations

import math

import numpy as np
import pytest

from safeteleop_gym.errors import ActionError
from safeteleop_gym.occupancy_grid import OccupancyGrid
from safeteleop_gym.sensors.presets import load_sensors
from safeteleop_gym.shield_info import CONTRACT_KEYS
from shields.decision import DecisionBlock, DecisionConfig
from shields.fastslam import FREE, OCCUPIED, UNKNOWN

LAYOUT = load_sensors("paper-sim")[0]
BLOCK = DecisionBlock(LAYOUT, DecisionConfig(), name="test")
CFG = BLOCK.config
CLS = CFG.classifier
ORIGIN = np.array([-10.0, -10.0, -1.0])  # cell faces on integers


def room(wall_x: float | None = 15.0, fill=FREE) -> OccupancyGrid:
    """Cells x in [-10, 30), y in [-10, 10), z in [-1, 4); a wall slab from ``wall_x`` on; floor below 0."""
    data = np.full((40, 20, 5), fill, dtype=np.int8)
    data[:, :, 0] = OCCUPIED
    if wall_x is not None:
        data[int(wall_x - ORIGIN[0]) :, :, :] = OCCUPIED
    return OccupancyGrid(data, ORIGIN, 1.0)


def decide(grid, x=0.0, v=(0.0, 0.0, 0.0), yaw=0.0, action=(1.0, 0.0, 0.0, 0.0), y=0.2, **kw):
    return BLOCK.decide(grid, (x, y, 1.5), v, yaw, action, **kw)


def test_free_space_passes_the_command_exactly():
    d = decide(room(None), action=(0.7, -0.3, 0.2, 0.5), v=(2.0, 0.0, 0.0))
    assert d.level == "none" and not d.overridden and not d.active_perception
    assert np.array_equal(d.applied_action, np.float32([0.7, -0.3, 0.2, 0.5]))
    assert d.cell == "F" and d.distance == math.inf and d.ttc == math.inf and d.fault is None
    assert d.applied_action.dtype == np.float32 and d.shield == "test"


def test_full_speed_toward_a_wall_runs_through_the_levels():
    g = room(15.0)
    seen = {}
    for x in np.arange(0.0, 14.5, 0.25):
        d = decide(g, x=x, v=(5.0, 0.0, 0.0))
        seen.setdefault(d.level, []).append(x)
        assert d.cell == "O" or d.distance > CFG.visibility - 0.5
    assert {"none", "slow", "evasive"} <= set(seen)  # at 5 m/s the Stop band is only 0.5 m wide
    order = ["none", "slow", "stop", "evasive"]
    present = [lv for lv in order if lv in seen]
    for a, b in zip(present, present[1:], strict=False):
        assert max(seen[a]) < min(seen[b])  # closer never means a milder level
    # Slow: the command along the motion is k(TTC) v_current.
    x = 15.0 - CLS.stop_distance(5.0) - 0.5 * 5.0 * CFG.slow_horizon
    d = decide(g, x=x, v=(5.0, 0.0, 0.0))
    assert d.level == "slow" and d.applied_action[0] * CFG.max_speed == pytest.approx(0.5 * 5.0, abs=0.05)


def test_stop_band_at_walking_speed_hovers():
    g = room(15.0)
    x = 15.0 - 0.5 * (CLS.stop_distance(1.0) + CLS.evasive_distance(1.0))
    d = decide(g, x=x, v=(1.0, 0.0, 0.0))
    assert d.level == "stop" and np.all(d.applied_action[:3] == 0)


def test_evasive_reverses_within_what_lies_behind():
    g = room(15.0)
    d = decide(g, x=12.0, v=(5.0, 0.0, 0.0))
    assert d.level == "evasive" and d.overridden
    assert d.applied_action[0] * CFG.max_speed == pytest.approx(-CFG.evasive_speed, abs=1e-5)
    # With a wall close behind too, the reverse is capped by it.
    data = room(15.0).data.copy()
    data[: int(11.0 - ORIGIN[0]), :, :] = OCCUPIED  # x < 11
    for x in (11.8, 11.95):
        d = decide(OccupancyGrid(data, ORIGIN, 1.0), x=x, v=(5.0, 0.0, 0.0))
        reverse = -d.applied_action[0] * CFG.max_speed
        assert d.level == "evasive" and 0.0 <= reverse <= CLS.allowed_speed(x - 11.0) + 1e-6
    assert reverse > 0.0  # 0.95 m behind leaves a little room, 0.8 m none


def test_at_rest_by_a_wall_forward_is_held_and_back_is_full_speed():
    g = room(15.0)
    x = 15.0 - CFG.hull_radius - CFG.margin + 0.05  # just inside the hull-plus-margin bound
    toward = decide(g, x=x, action=(1.0, 0.0, 0.0, 0.2))
    assert toward.level == "stop" and toward.level_command == "stop" and toward.speed_limit == 0.0
    assert np.all(toward.applied_action[:3] == 0) and toward.applied_action[3] == pytest.approx(0.2)
    away = decide(g, x=x, action=(-1.0, 0.0, 0.0, 0.0))
    assert away.level == "none" and not away.overridden and away.applied_action[0] == -1.0
    along = decide(g, x=x, action=(0.0, 1.0, 0.0, 0.0))
    assert along.level == "none" and along.applied_action[1] == 1.0


def test_command_speed_is_capped_by_the_stopping_bound():
    g = room(15.0)
    for x in (9.0, 11.0, 13.0):
        d = decide(g, x=x)
        limit = CLS.allowed_speed(15.0 - x)
        # The volume check reports distances a few mm short (bisection), never long.
        assert limit * 0.99 <= d.speed_limit <= limit
        assert d.applied_action[0] * CFG.max_speed == pytest.approx(min(5.0, d.speed_limit), abs=1e-5)
        assert d.level == ("none" if limit >= 5.0 else "slow")


def test_unknown_counts_as_an_obstacle_within_the_threshold_only():
    g = room(None, fill=UNKNOWN)
    g.data[:, :, 0] = OCCUPIED
    cols = slice(0, int(3.0 - ORIGIN[0]))  # free up to x = 3, unknown beyond
    g.data[cols, :, 1:] = FREE
    near = decide(g, x=0.0)  # unknown 3 m ahead: within TH (4.78 m)
    assert near.cell == "U" and near.level == "slow"
    assert near.applied_action[0] * CFG.max_speed == pytest.approx(CLS.allowed_speed(3.0), rel=0.01)
    g.data[: int(6.0 - ORIGIN[0]), :, 1:] = FREE  # unknown 6 m ahead: beyond TH, within sight
    far = decide(g, x=0.0)
    assert far.cell == "U" and far.level == "none" and far.applied_action[0] == 1.0


def test_active_perception_turns_a_sonar_toward_unknown_space():
    g = room(None, fill=UNKNOWN)
    g.data[:, :, 0] = OCCUPIED
    g.data[9:12, 9:12, 1:3] = FREE  # only the cells around the vehicle are known
    a = (math.cos(0.6), math.sin(0.6), 0.0, 0.0)  # 34 deg: between the front and left cones
    d = decide(g, x=0.5, y=0.5, action=a)
    assert d.active_perception and d.cell == "U" and d.overridden
    assert d.yaw_error == pytest.approx(0.6, abs=1e-6)
    assert d.applied_action[3] == pytest.approx(1.0)  # turning left at the clipped rate
    # Facing it already: no turn.
    d = decide(g, x=0.5, y=0.5, yaw=0.6, action=a)
    assert not d.active_perception
    # Known occupied first: no turn, only the cap.
    g.data[12, :, 1:] = OCCUPIED
    d = decide(g, x=0.5, y=0.5, action=(1.0, 0.0, 0.0, 0.0))
    assert not d.active_perception and d.cell == "O"


def test_stop_on_the_current_motion_keeps_the_part_of_the_command_that_turns_away():
    g = room(15.0)
    x = 15.0 - 0.5 * (CLS.stop_distance(1.0) + CLS.evasive_distance(1.0))
    d = decide(g, x=x, v=(1.0, 0.0, 0.0), action=(0.6, 0.8, 0.0, 0.0))
    assert d.level_current == "stop"
    vx, vy = d.applied_action[0] * CFG.max_speed, d.applied_action[1] * CFG.max_speed
    assert vx == pytest.approx(0.0, abs=1e-5) and vy == pytest.approx(4.0, abs=1e-5)


def test_non_finite_pilot_action_becomes_hover_with_a_fault():
    for bad in ([math.nan, 0, 0, 0], [0, 0, math.inf, 0], [0, 0, 0, -math.inf]):
        d = decide(room(None), action=bad)
        assert d.fault is not None and "pilot_action" in d.fault and d.overridden and d.level == "stop"
        assert np.all(d.applied_action == 0) and np.all(np.isfinite(d.applied_action))
    # A fault does not switch off the protection: still evasive when needed.
    d = decide(room(15.0), x=12.0, v=(5.0, 0.0, 0.0), action=[math.nan] * 4)
    assert d.fault is not None and d.level == "evasive" and d.applied_action[0] < 0


def test_non_finite_estimate_becomes_hover_with_a_fault():
    d = BLOCK.decide(room(None), (0.0, math.nan, 1.5), (0, 0, 0), 0.0, (1, 0, 0, 0))
    assert d.fault is not None and "estimate" in d.fault and np.all(d.applied_action == 0)
    d = BLOCK.decide(room(None), (0.0, 0.0, 1.5), (0, 0, 0), math.inf, (1, 0, 0, 0))
    assert d.fault is not None


def test_out_of_box_actions_are_clipped_and_wrong_shapes_rejected():
    d = decide(room(None), action=(3.0, -2.0, 0.0, 9.0))
    assert np.array_equal(d.applied_action, np.float32([1.0, -1.0, 0.0, 1.0]))
    assert not d.overridden  # clipping into the box is not an override
    with pytest.raises(ActionError, match="pilot_action"):
        decide(room(None), action=(1.0, 0.0))


def test_outside_class_of_the_grid():
    small = OccupancyGrid(np.full((4, 4, 4), FREE, dtype=np.int8), (-2.0, -2.0, 0.0), 1.0)
    unknown = BLOCK.decide(small, (0.0, 0.0, 1.5), (0, 0, 0), 0.0, (1, 0, 0, 0), outside=int(UNKNOWN))
    free = BLOCK.decide(small, (0.0, 0.0, 1.5), (0, 0, 0), 0.0, (1, 0, 0, 0), outside=int(FREE))
    assert unknown.cell == "U" and unknown.distance == pytest.approx(2.0, abs=0.01)
    assert free.cell == "F" and free.level == "none"


def test_info_dict_has_the_contract_fields():
    info = decide(room(15.0), x=10.0, v=(3.0, 0, 0)).as_info()
    for key in (*CONTRACT_KEYS, "fault"):
        assert key in info
    assert isinstance(info["level"], str) and isinstance(info["overridden"], bool)
    assert isinstance(info["ttc"], float) and info["cell"] in ("F", "U", "O")
    assert info["applied_action"].shape == (4,) and info["applied_action"].dtype == np.float32


def test_a_push_into_an_obstacle_under_the_square_is_stopped():
    # At rest 0.3 m from the face of an occupied cell beside it (x in [0, 1), y in [2, 3)): the
    # 0.86 m square overlaps it. A command along it drifting toward it is held; along it or
    # away from it passes at full speed.
    g = room(None)
    g.data[10, 12, 2] = OCCUPIED
    d = decide(g, x=0.5, y=1.7, action=(1.0, 0.2, 0.0, 0.0))
    assert d.level == "stop" and d.overridden and d.distance == 0.0 and d.cell == "O"
    assert np.allclose(d.applied_action[:3], 0.0)
    along = decide(g, x=0.5, y=1.7, action=(1.0, 0.0, 0.0, 0.0))
    away = decide(g, x=0.5, y=1.7, action=(1.0, -0.2, 0.0, 0.0))
    assert along.level == "none" and away.level == "none"
    assert along.applied_action[0] == pytest.approx(1.0) and away.applied_action[1] == pytest.approx(-0.2)
