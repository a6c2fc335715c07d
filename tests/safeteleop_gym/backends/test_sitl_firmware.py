"""The sitl's flight logic, without a link or a clock: what each firmware accepts and refuses."""

from __future__ import annotations

import math

import numpy as np
import pytest

from safeteleop_gym.backends import sitl_firmware as fw
from safeteleop_gym.backends.mavlink_modes import Autopilot, set_mode_params
from safeteleop_gym.backends.sitl_firmware import Firmware, Setpoint, State

ARM, TAKEOFF, LAND, SET_MODE = 400, 22, 21, 176
GROUND = State(np.array([0.0, 0.0, 0.38]), np.zeros(3), 0.0, 0.0)
AIR = State(np.array([0.0, 0.0, 2.0]), np.zeros(3), 0.0, 1.6)
NAN7 = (math.nan,) * 7


def cmd(f: Firmware, command: int, *params: float, state: State = GROUND, now: float = 0.0) -> int:
    p = tuple(params) + (0.0,) * (7 - len(params))
    return f.command(command, p, state, now)


def mode(f: Firmware, name: str, state: State = GROUND, now: float = 0.0) -> int:
    return cmd(f, SET_MODE, *set_mode_params(f.autopilot, name), state=state, now=now)


def north(speed: float = 1.0) -> Setpoint:
    return Setpoint(None, np.array([speed, 0.0, 0.0]), False, None, 0.0, 0x05C7)


def test_px4_enters_offboard_only_while_set_points_stream_and_falls_back_to_loiter():
    f = Firmware(Autopilot.PX4, airborne=False)
    assert f.mode == "LOITER" and not f.armed
    assert mode(f, "OFFBOARD") == fw.MAV_RESULT_TEMPORARILY_REJECTED
    f.offer_setpoint(north(), 0.0)
    assert mode(f, "OFFBOARD", now=0.1) == fw.MAV_RESULT_ACCEPTED
    assert cmd(f, ARM, 1, now=0.1) == fw.MAV_RESULT_ACCEPTED
    assert f.control(AIR, 0.2)[0] == pytest.approx(1.0)
    f.control(AIR, 0.2 + f.params["COM_OF_LOSS_T"] + 0.1)  # set-points stopped
    assert f.mode == "LOITER" and any("offboard" in m for m in f.messages)


def test_ardupilot_boots_in_stabilize_and_takes_off_only_in_guided_by_nav_takeoff():
    f = Firmware(Autopilot.ARDUPILOT, airborne=False)
    assert f.mode == "STABILIZE"
    assert cmd(f, ARM, 1) == fw.MAV_RESULT_ACCEPTED
    assert cmd(f, TAKEOFF, *NAN7[:6], 2.0) == fw.MAV_RESULT_FAILED  # STABILIZE has no user take-off
    assert mode(f, "GUIDED") == fw.MAV_RESULT_ACCEPTED
    f.offer_setpoint(Setpoint(None, np.array([0.0, 0.0, -1.0]), False, None, 0.0, 0x05C7), 0.0)
    assert np.all(f.control(GROUND, 0.05) == 0.0)  # GUIDED does not climb on a set-point
    assert cmd(f, TAKEOFF, *NAN7[:6], 2.0) == fw.MAV_RESULT_ACCEPTED
    assert f.control(GROUND, 0.1)[2] == pytest.approx(fw.CLIMB_RATE) and f.mode == "GUIDED"
    assert f.landed_state(GROUND) == fw.MAV_LANDED_STATE_TAKEOFF


@pytest.mark.parametrize(("autopilot", "refused"), [(Autopilot.PX4, 2), (Autopilot.ARDUPILOT, 4)])
def test_no_disarm_in_the_air_without_the_force_code_and_none_on_a_nan(autopilot, refused):
    f = Firmware(autopilot, airborne=True)
    assert cmd(f, ARM, math.nan, state=AIR) == fw.MAV_RESULT_UNSUPPORTED
    # PX4 rounds 0.3 to a disarm (refused in the air); ArduPilot takes only exactly 0 or 1.
    px4 = autopilot == Autopilot.PX4
    assert cmd(f, ARM, 0.3, state=AIR) == (refused if px4 else fw.MAV_RESULT_UNSUPPORTED) and f.armed
    assert cmd(f, ARM, 0, state=AIR) == refused and f.armed
    assert cmd(f, ARM, 0, math.nan, state=AIR) == refused and f.armed
    assert cmd(f, ARM, 0, fw.FORCE_DISARM, state=AIR) == fw.MAV_RESULT_ACCEPTED and not f.armed
    assert f.control(AIR, 0.0)[2] < 0  # motors off: it falls


def test_modes_the_simulator_does_not_fly_are_refused_as_the_firmware_refuses():
    assert mode(Firmware(Autopilot.PX4), "POSCTL", AIR) == fw.MAV_RESULT_TEMPORARILY_REJECTED
    assert mode(Firmware(Autopilot.ARDUPILOT), "ACRO", AIR) == fw.MAV_RESULT_FAILED
    assert mode(Firmware(Autopilot.ARDUPILOT), "STABILIZE", AIR) == fw.MAV_RESULT_FAILED
    f = Firmware(Autopilot.ARDUPILOT)
    assert cmd(f, SET_MODE, 0, 4, 0, state=AIR) == fw.MAV_RESULT_DENIED  # no custom-mode flag


def test_land_descends_and_disarms_on_the_ground():
    f = Firmware(Autopilot.PX4, airborne=True)
    assert cmd(f, LAND, *NAN7, state=AIR) == fw.MAV_RESULT_ACCEPTED and f.mode == "LAND"
    assert f.control(AIR, 0.0)[2] == pytest.approx(-f.params["MPC_LAND_SPEED"])
    f.control(GROUND, 1.0)
    f.control(GROUND, 1.0 + fw.DISARM_AFTER_LANDING)
    assert not f.armed


class Msg:
    def __init__(self, **kw):
        base = dict(x=0.0, y=0.0, z=0.0, vx=0.0, vy=0.0, vz=0.0, yaw=0.0, yaw_rate=0.0, coordinate_frame=1)
        self.__dict__.update(base, **kw)


def test_set_points_parse_by_type_mask_and_refuse_non_finite_used_fields():
    sp = fw.parse_setpoint(Msg(type_mask=0x05C7, vx=1.0, yaw_rate=0.5))
    assert sp.position is None and sp.velocity.tolist() == [1.0, 0.0, 0.0] and sp.yaw_rate == 0.5
    assert fw.parse_setpoint(Msg(type_mask=0x0DC7, vx=1.0, yaw_rate=math.nan)).yaw_rate is None  # ignored
    with pytest.raises(ValueError, match="velocity: non-finite"):
        fw.parse_setpoint(Msg(type_mask=0x05C7, vx=math.nan))
    with pytest.raises(ValueError, match="coordinate_frame 6"):
        fw.parse_setpoint(Msg(type_mask=0x05C7, coordinate_frame=6))
    body = fw.parse_setpoint(Msg(type_mask=0x05C7, vx=1.0, coordinate_frame=fw.MAV_FRAME_BODY_NED))
    f = Firmware(Autopilot.GENERIC)
    f.offer_setpoint(body, 0.0)
    facing_west = State(AIR.position, np.zeros(3), math.pi / 2, 1.6)
    np.testing.assert_allclose(f.control(facing_west, 0.0)[:3], [0.0, 1.0, 0.0], atol=1e-9)  # forward = west
