"""MAVLink conventions: DISTANCE_SENSOR orientations and units, NED <-> world, set-point masks."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from safeteleop_gym.backends import mavlink_frames as mf
from safeteleop_gym.sensor_frame import SonarStatus

FORWARD, LEFT, UP = np.eye(3)


def test_rotation_table_matches_the_mavlink_enum_names():
    common = pytest.importorskip("pymavlink.dialects.v20.common")
    enum = common.enums["MAV_SENSOR_ORIENTATION"]
    seen = 0
    for value, entry in enum.items():
        if value >= mf.ORIENTATION_CUSTOM:
            continue
        angles = {"ROLL": 0, "PITCH": 0, "YAW": 0}
        for axis, deg in re.findall(r"(ROLL|PITCH|YAW)_(\d+)", entry.name):
            angles[axis] = int(deg)
        assert mf.SENSOR_ROTATIONS_DEG[value] == (angles["ROLL"], angles["PITCH"], angles["YAW"]), entry.name
        seen += 1
    assert seen == len(mf.SENSOR_ROTATIONS_DEG) == 41


@pytest.mark.parametrize(
    ("orientation", "expected"),
    [
        (0, FORWARD),
        (4, -FORWARD),
        (24, UP),  # PITCH_90: up
        (25, -UP),  # PITCH_270: down
        (2, -LEFT),  # YAW_90: right (FRD yaw is clockwise seen from above)
        (6, LEFT),  # YAW_270: left
        (1, (FORWARD - LEFT) / math.sqrt(2)),  # YAW_45: forward-right
        (7, (FORWARD + LEFT) / math.sqrt(2)),  # YAW_315: forward-left
        (3, (-FORWARD - LEFT) / math.sqrt(2)),  # YAW_135: back-right
        (8, FORWARD),  # ROLL_180 spins about the boresight only
        (16, FORWARD),
        (12, -FORWARD),  # PITCH_180
    ],
)
def test_orientation_directions_in_the_body_frame(orientation, expected):
    np.testing.assert_allclose(mf.orientation_direction(orientation), expected, atol=1e-12)


# PX4's uORB DistanceSensor constants and ArduPilot's RNGFND1_ORIENT / PRX sector labels.
PX4_FACING = {"FORWARD": 0, "RIGHT": 2, "BACKWARD": 4, "LEFT": 6, "UPWARD": 24, "DOWNWARD": 25}
ARDUPILOT_ORIENT = {
    0: "Forward",
    1: "Forward-Right",
    2: "Right",
    3: "Back-Right",
    4: "Back",
    5: "Back-Left",
    6: "Left",
    7: "Forward-Left",
    24: "Up",
    25: "Down",
}
WORDS = {
    "FORWARD": FORWARD,
    "BACKWARD": -FORWARD,
    "BACK": -FORWARD,
    "RIGHT": -LEFT,
    "LEFT": LEFT,
    "UPWARD": UP,
    "UP": UP,
    "DOWNWARD": -UP,
    "DOWN": -UP,
}


@pytest.mark.parametrize(("name", "value"), PX4_FACING.items())
def test_px4_facing_constants(name, value):
    np.testing.assert_allclose(mf.orientation_direction(value), WORDS[name], atol=1e-12)


@pytest.mark.parametrize(("value", "label"), ARDUPILOT_ORIENT.items())
def test_ardupilot_orientation_labels(value, label):
    expected = sum(WORDS[w.upper()] for w in label.split("-"))
    expected = expected / np.linalg.norm(expected)
    np.testing.assert_allclose(mf.orientation_direction(value), expected, atol=1e-12)


def test_custom_orientation_uses_the_quaternion():
    np.testing.assert_allclose(mf.orientation_direction(100, (1, 0, 0, 0)), FORWARD, atol=1e-12)
    # +90 deg about FRD z (down) turns forward to the right, as YAW_90 does.
    c = math.cos(math.pi / 4)
    np.testing.assert_allclose(
        mf.orientation_direction(100, (c, 0, 0, c)), mf.orientation_direction(2), atol=1e-12
    )
    with pytest.raises(ValueError, match="quaternion"):
        mf.orientation_direction(100, (0, 0, 0, 0))
    with pytest.raises(ValueError, match="orientation"):
        mf.orientation_direction(100)
    with pytest.raises(ValueError, match="orientation"):
        mf.orientation_direction(77)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-1, 1), min_size=3, max_size=3).filter(lambda v: np.linalg.norm(v) > 0.1))
def test_direction_quaternion_round_trip(v):
    d = np.asarray(v) / np.linalg.norm(v)
    q = mf.direction_to_quaternion(d)
    # Where 1 + cos < 1e-12 (straight back) the half turn about z stands in for the shortest arc,
    # rounding away a sideways component of up to sqrt(2e-12) = 1.4e-6 (hypothesis found
    # [-0.5, 0, 1e-9]).
    np.testing.assert_allclose(mf.orientation_direction(100, q), d, atol=2e-6)


def test_direction_to_orientation_inverts_the_canonical_ones():
    for o in mf.CANONICAL_ORIENTATIONS:
        assert mf.direction_to_orientation(mf.orientation_direction(o)) == o
    assert mf.direction_to_orientation((1, 0, 0.3)) == mf.ORIENTATION_CUSTOM


def test_match_sonar_picks_the_nearest_within_the_sector():
    dirs = np.array([FORWARD, LEFT, -FORWARD, -LEFT, UP, -UP])
    assert mf.match_sonar(mf.orientation_direction(0), dirs) == 0
    assert mf.match_sonar(mf.orientation_direction(2), dirs) == 3  # YAW_90 -> the right sonar
    assert mf.match_sonar(mf.orientation_direction(6), dirs) == 1
    assert mf.match_sonar(mf.orientation_direction(25), dirs) == 5
    assert mf.match_sonar(mf.orientation_direction(1), dirs) == -1  # 45 deg off every sonar


@pytest.mark.parametrize(
    ("args", "expected_range", "expected_status"),
    [
        ((123, 20, 500, 0), 1.23, SonarStatus.VALID),  # centimetres to metres; quality 0 = unknown
        ((123, 20, 500, 100), 1.23, SonarStatus.VALID),
        ((500, 20, 500, 0), 5.0, SonarStatus.NO_ECHO),  # a max-range reading
        ((501, 20, 500, 0), 5.0, SonarStatus.NO_ECHO),  # ArduPilot's "out of range high"
        ((65535, 20, 500, 0), math.nan, SonarStatus.INVALID),  # unknown
        ((123, 20, 500, 1), math.nan, SonarStatus.INVALID),  # signal_quality 1: invalid signal
        ((10, 20, 500, 0), math.nan, SonarStatus.INVALID),  # below min range
    ],
)
def test_distance_reading(args, expected_range, expected_status):
    r, s = mf.distance_reading(*args)
    assert s == expected_status
    if math.isnan(expected_range):
        assert math.isnan(r)
    else:
        assert r == pytest.approx(expected_range)


def test_distance_reading_minimum_quality():
    assert mf.distance_reading(123, 20, 500, 30, min_signal_quality=50)[1] == SonarStatus.INVALID
    assert mf.distance_reading(123, 20, 500, 60, min_signal_quality=50)[1] == SonarStatus.VALID
    assert mf.distance_reading(123, 20, 500, 0, min_signal_quality=50)[1] == SonarStatus.VALID


@settings(max_examples=100, deadline=None)
@given(st.floats(0.2, 5.0), st.sampled_from(list(SonarStatus)))
def test_distance_message_round_trip(r, status):
    fields = mf.distance_message_fields(r, status, 0.2, 5.0)
    back_r, back_s = mf.distance_reading(*fields)
    assert back_s == status
    if status == SonarStatus.VALID:
        assert abs(back_r - r) <= 0.005 + 1e-9 or (r > 4.99 and back_r == 4.99)
    elif status == SonarStatus.NO_ECHO:
        assert back_r == 5.0


def test_ned_world_axes():
    np.testing.assert_array_equal(mf.ned_to_world([1, 0, 0]), [1, 0, 0])  # north = world x
    np.testing.assert_array_equal(mf.ned_to_world([0, 1, 0]), [0, -1, 0])  # east = world -y
    np.testing.assert_array_equal(mf.ned_to_world([0, 0, 1]), [0, 0, -1])  # down = world -z
    np.testing.assert_array_equal(mf.world_to_ned(mf.ned_to_world([3, -2, 7])), [3, -2, 7])
    # Facing east (NED yaw +90 deg) is facing world -y: yaw -90 deg.
    np.testing.assert_allclose(mf.attitude_ned_to_world(0, 0, math.pi / 2), [0, 0, -math.pi / 2])


@settings(max_examples=80, deadline=None)
@given(
    st.floats(-1.2, 1.2),
    st.floats(-1.2, 1.2),
    st.floats(-3.1, 3.1),
    st.lists(st.floats(-1, 1), min_size=3, max_size=3).filter(lambda v: np.linalg.norm(v) > 0.1),
)
def test_attitude_conversion_rotates_sensor_boresights_consistently(roll, pitch, yaw, d_flu):
    """A sonar's world-frame direction is the same whether computed in NED or in the world frame."""
    d_flu = np.asarray(d_flu)
    in_ned = mf.euler_matrix(roll, pitch, yaw) @ (mf.FLIP @ d_flu)
    att = mf.attitude_ned_to_world(roll, pitch, yaw)
    in_world = mf.euler_matrix(*att) @ d_flu
    np.testing.assert_allclose(mf.ned_to_world(in_ned), in_world, atol=1e-9)
    np.testing.assert_allclose(mf.attitude_world_to_ned(*att), [roll, pitch, mf.wrap_angle(yaw)], atol=1e-12)


def test_commands_and_type_mask():
    assert mf.command_world_to_ned([1, 2, 0.5, 0.3]) == (1.0, -2.0, -0.5, -0.3)
    back = mf.command_ned_to_world(*mf.command_world_to_ned([1, 2, 3, 4]))
    np.testing.assert_array_equal(back, [1, 2, 3, 4])
    with pytest.raises(ValueError, match="command"):
        mf.command_world_to_ned([1, np.nan, 0, 0])
    common = pytest.importorskip("pymavlink.dialects.v20.common")
    ignored = {
        e.name
        for v, e in common.enums["POSITION_TARGET_TYPEMASK"].items()
        if v < 2049 and mf.VELOCITY_YAW_RATE_TYPE_MASK & v
    }
    axes = ("X", "Y", "Z", "AX", "AY", "AZ", "YAW")
    assert ignored == {f"POSITION_TARGET_TYPEMASK_{a}_IGNORE" for a in axes}
    assert mf.MAV_FRAME_LOCAL_NED == common.MAV_FRAME_LOCAL_NED
