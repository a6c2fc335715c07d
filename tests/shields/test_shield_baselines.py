"""The baselines on hand-made sensor frames: reactive, PX4 Collision Prevention, floor echoes."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import frame_on

import shields
from safeteleop_gym.sensor_frame import SonarStatus
from safeteleop_gym.sensors.presets import load_sensors
from shields.fastslam.floor_echo import FloorEchoFilter
from shields.px4 import RANGE_STREAM_TIMEOUT, max_speed_from_distance

LAYOUT = load_sensors("paper-sim")[0]  # front, left, back, right, up, down
V, N, INV = SonarStatus.VALID, SonarStatus.NO_ECHO, SonarStatus.INVALID


def frame(t=0.0, ranges=None, status=None, **kw):
    """A paper-sim frame: sideways and up NO_ECHO at 5 m, down an echo 1.44 m off the floor."""
    status = [N, N, N, N, N, V] if status is None else status
    ranges = [5.0, 5.0, 5.0, 5.0, 5.0, 1.44] if ranges is None else ranges
    return frame_on(LAYOUT, ranges, status, t=t, **kw)


# --------------------------------------------------------------------------- reactive


def test_reactive_caps_the_speed_toward_the_echo_of_the_facing_sonar():
    s = shields.make_shield("reactive", LAYOUT)
    f = frame(ranges=[2.0, 5, 5, 5, 5, 1.44], status=[V, N, N, N, N, V])
    s.reset(f)
    d = s.step(f, [1.0, 0.0, 0.0, 0.0])
    distance = 2.0 + 0.2  # the echo plus the sonar's mounting offset along the motion
    assert d.cell == "O" and d.distance == pytest.approx(distance)
    cap = s.config.classifier.allowed_speed(distance)
    assert d.level == "slow" and d.applied_action[0] * 5.0 == pytest.approx(cap, abs=1e-5)


@pytest.mark.parametrize(
    ("status", "direction", "cell"),
    [([N, N, N, N, N, V], 0.0, "F"), ([V, V, V, V, V, V], 45.0, "U")],
)
def test_reactive_does_not_act_without_an_echo_ahead(status, direction, cell):
    s = shields.make_shield("reactive", LAYOUT)
    f = frame(ranges=[1.0, 1.0, 1.0, 1.0, 1.0, 1.44], status=status)
    s.reset(f)
    a = [math.cos(math.radians(direction)), math.sin(math.radians(direction)), 0.0, 0.0]
    d = s.step(f, a)
    assert d.level == "none" and not d.overridden and d.cell == cell and d.distance == math.inf


def test_reactive_stops_before_moving_into_a_silent_sonar():
    """INVALID (a dropout, a sensor gone silent) is no evidence of free space: no motion into it."""
    s = shields.make_shield("reactive", LAYOUT)
    f = frame(ranges=[1.0, 1.0, 1.0, 1.0, 1.0, 1.44], status=[INV, N, N, N, N, V])
    s.reset(f)
    d = s.step(f, [1.0, 0.0, 0.0, 0.0])
    assert d.level == "stop" and d.overridden and d.cell == "U" and d.distance == 0.0
    assert abs(float(d.applied_action[0])) < 1e-6
    sideways = s.step(f, [0.0, 1.0, 0.0, 0.0])  # the left sonar sees free space: that way is open
    assert sideways.level == "none" and sideways.cell == "F"


def test_reactive_uses_the_true_tilt_of_its_cones():
    s = shields.make_shield("reactive", LAYOUT)
    f = frame(ranges=[1.0, 5, 5, 5, 5, 1.44], status=[V, N, N, N, N, V], attitude=(0.0, 0.4, 0.0))
    s.reset(f)
    assert s.step(f, [1.0, 0.0, 0.0, 0.0]).cell == "U"  # nose 23 deg down: the front cone misses +x


def test_reactive_velocity_model_follows_the_applied_commands_without_an_estimate():
    s = shields.make_shield("reactive", LAYOUT)
    f0 = frame(velocity=(math.nan,) * 3)
    s.reset(f0)
    for k in range(40):
        d = s.step(frame(t=0.05 * (k + 1), velocity=(math.nan,) * 3), [1.0, 0.0, 0.0, 0.0])
    assert d.velocity[0] == pytest.approx(5.0, abs=0.1)  # 2 s at tau = 0.46 s
    assert s.step(frame(t=3.0, velocity=(1.0, 2.0, 0.0)), [0, 0, 0, 0]).velocity[1] == 2.0


# --------------------------------------------------------------------------- PX4


def test_max_speed_from_distance_solves_the_jerk_limited_stop():
    for s in (0.5, 2.0, 6.0):
        v = max_speed_from_distance(8.0, 3.0, s)
        assert v * v + 4 * 9.0 / 8.0 * v - 2 * 3.0 * s == pytest.approx(0.0, abs=1e-9)
    assert max_speed_from_distance(8.0, 3.0, 0.0) == 0.0


def test_px4_bins_hold_each_sonar_across_its_cone():
    s = shields.make_shield("px4", LAYOUT)
    f = frame(ranges=[3.0, 5, 5, 5, 5, 1.44], status=[V, N, N, N, N, V])
    s.reset(f)
    s.step(f, [0, 0, 0, 0])
    angles, dist = s.view_bins()
    deg = np.round(np.degrees(angles)).astype(int)
    front = {int(a) for a, d in zip(deg, dist, strict=True) if d == 3.0}
    assert front == {350, 355, 0, 5, 10, 15}  # PX4's bin bounds for a 30 deg cone at 0 deg
    assert dist[deg == 90][0] == 5.0 and dist[deg == 45][0] == math.inf  # no echo: max range; gap: no data


def test_px4_limits_the_speed_so_it_stops_before_cp_dist():
    s = shields.make_shield("px4", LAYOUT)
    f = frame(ranges=[3.0, 5, 5, 5, 5, 1.44], status=[V, N, N, N, N, V])
    s.reset(f)
    d = s.step(f, [1.0, 0.0, 0.0, 0.0])
    room = 3.0 - s.cp_dist  # at rest: no delay distance
    expected = min(s.xy_p * room, max_speed_from_distance(s.jerk_max, s.acc_hor, room))
    assert d.level == "slow" and d.applied_action[0] * 5.0 == pytest.approx(expected, abs=1e-5)
    assert d.cell == "O" and d.distance == 3.0
    # Moving already: the delay distance eats into the room.
    f = frame(t=0.05, ranges=[3.0, 5, 5, 5, 5, 1.44], status=[V, N, N, N, N, V], velocity=(2.0, 0.0, 0.0))
    moving = s.step(f, [1.0, 0.0, 0.0, 0.0])
    assert moving.applied_action[0] < d.applied_action[0]


@pytest.mark.parametrize("margin", [0.5, 0.3])
def test_every_shield_keeps_the_same_hull_clearance_by_default(margin):
    """Baselines at equal margins: every shield that keeps one keeps the block's ``margin`` of hull
    clearance, px4 included, whose ``CP_DIST`` is measured from its sensors (0.2 m out)."""
    from safeteleop_gym.worlds import load_world

    clearances = {}
    assert shields.make_shield("none", LAYOUT).hull_clearance is None  # it keeps no margin
    for name in shields.shield_names():
        if name == "none":
            continue
        params = {"world": load_world("room")} if name == "oracle" else {}
        clearances[name] = shields.make_shield(name, LAYOUT, margin=margin, **params).hull_clearance
    assert clearances and all(c == pytest.approx(margin) for c in clearances.values()), clearances
    px4 = shields.make_shield("px4", LAYOUT, margin=margin)
    assert px4.sensor_offset == pytest.approx(0.2)
    assert px4.cp_dist == pytest.approx(margin + px4.config.hull_radius - 0.2)


def test_px4_bare_cp_dist_keeps_less_hull_clearance():
    s = shields.make_shield("px4", LAYOUT, cp_dist=0.5)
    assert s.cp_dist == 0.5 and s.hull_clearance == pytest.approx(0.5 + 0.2 - s.config.hull_radius)
    assert s.hull_clearance < shields.make_shield("fastslam", LAYOUT).hull_clearance


def test_px4_no_echo_is_an_obstacle_at_max_range():
    s = shields.make_shield("px4", LAYOUT)
    s.reset(frame())
    d = s.step(frame(), [1.0, 0.0, 0.0, 0.0])
    assert d.cell == "F" and 0 < d.applied_action[0] < 1.0  # capped near 2.4 m/s by the 5 m range


def test_px4_blocks_a_direction_without_data_and_passes_vertical_and_yaw():
    s = shields.make_shield("px4", LAYOUT, cp_guide_ang_deg=0.0)  # no guidance toward the cones
    s.reset(frame())
    a = [math.cos(math.radians(45)), math.sin(math.radians(45)), 0.5, -0.3]
    d = s.step(frame(), a)
    assert d.level == "stop" and d.cell == "U"
    assert (
        np.all(d.applied_action[:2] == 0)
        and d.applied_action[2] == 0.5
        and d.applied_action[3] == np.float32(-0.3)
    )
    with_data = shields.make_shield("px4", LAYOUT, cp_guide_ang_deg=0.0, cp_go_no_data=True)
    with_data.reset(frame())
    assert with_data.step(frame(), a).applied_action[0] > 0


def test_px4_guides_a_set_point_toward_a_bin_with_data():
    s = shields.make_shield("px4", LAYOUT)
    s.reset(frame())
    d = s.step(frame(), [math.cos(math.radians(22)), math.sin(math.radians(22)), 0.0, 0.0])
    v = d.applied_action[:2]
    assert np.linalg.norm(v) > 0.1
    assert math.degrees(math.atan2(v[1], v[0])) <= 15.0 + 1e-6  # moved into the front cone's bins


def test_px4_stale_data_blocks_everything():
    s = shields.make_shield("px4", LAYOUT)
    s.reset(frame())
    s.step(frame(), [0, 0, 0, 0])
    dead = [INV] * 6
    t = 0.0
    while t <= RANGE_STREAM_TIMEOUT + 0.05:
        t += 0.05
        d = s.step(frame(t=t, status=dead), [1.0, 0.0, 0.0, 0.0])
    assert d.level == "stop" and np.all(d.applied_action[:2] == 0)


def test_px4_discards_readings_at_min_range():
    s = shields.make_shield("px4", LAYOUT)
    f = frame(ranges=[0.2, 5, 5, 5, 5, 1.44], status=[V, N, N, N, N, V])
    s.reset(f)
    s.step(f, [0, 0, 0, 0])
    angles, dist = s.view_bins()
    assert dist[0] == math.inf


# --------------------------------------------------------------------------- floor echoes


def test_floor_range_of_a_tilted_cone():
    flt = FloorEchoFilter(LAYOUT)
    level = flt.floor_ranges(frame())
    assert level[0] == pytest.approx((1.5 + 0.05) / math.sin(math.radians(15)), rel=1e-6)
    pitched = flt.floor_ranges(frame(attitude=(0.0, math.radians(20), 0.0)))
    height = 1.5 + 0.05 * math.cos(math.radians(20)) - 0.2 * math.sin(math.radians(20))
    assert pitched[0] == pytest.approx(height / math.sin(math.radians(35)), rel=1e-6)
    assert pitched[2] == math.inf  # the back cone looks up


def test_floor_echoes_are_rejected_and_nearer_echoes_kept():
    flt = FloorEchoFilter(LAYOUT)
    nose_down = (0.0, math.radians(20), 0.0)
    floor = flt.floor_ranges(frame(attitude=nose_down))[0]
    f = frame(ranges=[floor - 0.1, 5, 5, 5, 5, 1.44], status=[V, N, N, N, N, V], attitude=nose_down)
    out = flt(f)
    assert out.sonar_status[0] == INV and math.isnan(out.sonar_range[0]) and out.sonar_status[5] == V
    near = frame(ranges=[floor - 1.0, 5, 5, 5, 5, 1.44], status=[V, N, N, N, N, V], attitude=nose_down)
    assert flt(near) is near
    blind = frame(
        ranges=[floor - 0.1, 5, 5, 5, 5, 1.44],
        status=[V, N, N, N, N, V],
        attitude=nose_down,
        altitude=math.nan,
    )
    assert flt(blind) is blind  # without an altitude nothing is known about the floor
