"""Active perception (paper Fig. 3): which sonar faces a direction, and the turn toward it."""

from __future__ import annotations

import math

import pytest

from safeteleop_gym.sensors.presets import load_sensors
from shields.decision.active_perception import SonarRing, active_perception, wrap_angle

LAYOUT = load_sensors("paper-sim")[0]  # front, left, back, right, up, down
RING = SonarRing.from_layout(LAYOUT)
HALF = math.radians(15.0)
ARGS = dict(cover_fraction=0.5, time_constant=0.3, max_yaw_rate=1.75)


def unit(deg: float, elevation_deg: float = 0.0):
    a, e = math.radians(deg), math.radians(elevation_deg)
    return (math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), math.sin(e))


def test_ring_holds_the_sideways_sonars_only():
    assert RING.index == (0, 1, 2, 3)
    assert [round(math.degrees(a)) for a in RING.azimuth] == [0, 90, 180, -90]
    assert all(h == pytest.approx(HALF) for h in RING.half_fov)


@pytest.mark.parametrize(
    ("yaw_deg", "dir_deg", "sonar", "err_deg"),
    [(0, 35, 0, 35), (0, 60, 1, -30), (90, 35, 3, 35), (10, -170, 2, 0), (-30, -100, 3, 20)],
)
def test_nearest_sonar_and_yaw_error(yaw_deg, dir_deg, sonar, err_deg):
    j, err = RING.nearest(math.radians(yaw_deg), math.radians(dir_deg))
    assert RING.index[j] == sonar
    assert math.degrees(err) == pytest.approx(err_deg, abs=1e-9)


def test_blind_direction_toward_unknown_turns_the_nearest_sonar():
    p = active_perception(RING, 0.0, unit(35), first_unknown=True, **ARGS)
    assert p.active and not p.covered and p.sonar == 0
    assert p.yaw_error == pytest.approx(math.radians(35))
    assert p.yaw_rate == pytest.approx(1.75)  # 0.61 rad / 0.3 s, clipped
    p = active_perception(RING, 0.0, unit(80), first_unknown=True, **ARGS)
    assert p.active and p.sonar == 1 and p.yaw_rate == pytest.approx(math.radians(-10) / 0.3)


def test_no_turn_when_a_sonar_faces_the_direction_or_the_cell_is_known():
    covered = active_perception(RING, math.radians(5), unit(10), first_unknown=True, **ARGS)
    assert covered.covered and not covered.active and covered.yaw_rate == 0.0
    # Outside the cover fraction (7.5 deg) but inside the cone: still turns to centre the sonar.
    edge = active_perception(RING, 0.0, unit(12), first_unknown=True, **ARGS)
    assert edge.active and edge.yaw_rate > 0
    occupied_first = active_perception(RING, 0.0, unit(45), first_unknown=False, **ARGS)
    assert not occupied_first.active and occupied_first.yaw_rate == 0.0


def test_vertical_motion_is_left_to_the_up_and_down_sonars():
    assert not active_perception(RING, 0.0, unit(45, elevation_deg=80), first_unknown=True, **ARGS).active


def test_a_layout_without_sideways_sonars_never_turns():
    down_only = load_sensors({"sonars": [{"name": "down", "direction": [0, 0, -1], "position": [0, 0, 0]}]})[
        0
    ]
    ring = SonarRing.from_layout(down_only)
    assert ring.index == ()
    assert not active_perception(ring, 0.0, unit(45), first_unknown=True, **ARGS).active


def test_wrap_angle():
    assert wrap_angle(math.pi) == pytest.approx(-math.pi)
    assert wrap_angle(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    assert wrap_angle(-0.1) == pytest.approx(-0.1)
