"""``safeteleop sitl`` against clients nobody here wrote: MAVSDK, and pymavlink as MAVProxy uses it;
and the MAVLink backend's PX4 and ArduPilot branches against the same personalities.

The MAVSDK flights run in real time: take-off, 30 s of offboard velocity, hold, land (~45 s each).
"""

from __future__ import annotations

import asyncio
import math
import socket
import time
import warnings

import numpy as np
import pytest

from safeteleop_gym.backends import mavlink_modes as modes
from safeteleop_gym.backends.mavlink import MavlinkBackend
from safeteleop_gym.backends.mavlink_link import import_mavutil
from safeteleop_gym.backends.sim import SimBackend
from safeteleop_gym.backends.sitl import SitlVehicle

PERSONALITIES = ["px4", "ardupilot"]
OFFBOARD = {"px4": "OFFBOARD", "ardupilot": "GUIDED"}


def free_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def serve(port: int, personality: str, **kw) -> SitlVehicle:
    sim = SimBackend("paper-wall", "paper-sim", 0.05)
    return SitlVehicle(sim, f"udpout:127.0.0.1:{port}", personality=personality, seed=0, **kw).start()


# ---- mode encoding against pymavlink's own tables ------------------------------------------------


@pytest.mark.parametrize("name", list(modes.PX4_MODES))
def test_px4_modes_read_as_pymavlink_reads_them(name):
    mavutil = import_mavutil()
    c = modes.custom_mode(modes.Autopilot.PX4, name)
    if name in mavutil.px4_map:
        base, main, sub = mavutil.px4_map[name]
        assert c == modes.px4_custom_mode(main, sub)
        assert mavutil.interpret_px4_mode(base, c) == name
    assert modes.mode_name(modes.Autopilot.PX4, c) == name
    p1, p2, p3 = modes.set_mode_params(modes.Autopilot.PX4, name)
    assert modes.decode_set_mode(modes.Autopilot.PX4, p1, p2, p3) == c


def test_arducopter_modes_are_pymavlinks():
    mavutil = import_mavutil()
    assert {v: k for k, v in modes.ARDUCOPTER_MODES.items()} == {
        k: v for k, v in mavutil.mode_mapping_acm.items() if k in modes.ARDUCOPTER_MODES.values()
    }
    assert modes.decode_set_mode(modes.Autopilot.ARDUPILOT, 1, 4, 0) == 4
    assert modes.decode_set_mode(modes.Autopilot.ARDUPILOT, 0, 4, 0) is None  # no custom-mode flag
    assert modes.decode_set_mode(modes.Autopilot.PX4, 1, math.nan, 0) is None
    with pytest.raises(ValueError, match="PX4 has no mode 'GUIDED'"):
        modes.custom_mode(modes.Autopilot.PX4, "GUIDED")


# ---- MAVSDK ---------------------------------------------------------------------------------------


async def _first(stream):
    async for x in stream:
        return x


async def _mavsdk_flight(port: int, vehicle: SitlVehicle) -> dict:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        from mavsdk import System
        from mavsdk.offboard import VelocityNedYaw
    drone = System(port=free_port())  # its own mavsdk_server, on a free gRPC port
    await drone.connect(system_address=f"udpin://127.0.0.1:{port}")
    async for state in drone.core.connection_state():
        if state.is_connected:
            break
    out: dict = {}
    t0 = time.monotonic()
    async for health in drone.telemetry.health():  # the first report is MAVSDK's default
        out["health"] = health
        if health.is_global_position_ok and health.is_home_position_ok or time.monotonic() - t0 > 10:
            break
    out["boot_mode"] = str(await _first(drone.telemetry.flight_mode()))
    out["version"] = await drone.info.get_version()
    out["params"] = {p.name: p.value for p in (await drone.param.get_all_params()).float_params}
    await drone.action.set_takeoff_altitude(2.0)
    await drone.action.arm()
    await drone.action.takeoff()
    await asyncio.sleep(5.0)
    out["takeoff_alt"] = float(vehicle.truth.position[2])
    out["in_air"] = await _first(drone.telemetry.in_air())
    await drone.offboard.set_velocity_ned(VelocityNedYaw(0.5, 0.0, 0.0, 0.0))
    await drone.offboard.start()
    t0 = time.monotonic()
    x0, steps0 = float(vehicle.truth.position[0]), vehicle.steps
    samples = []
    while time.monotonic() - t0 < 30.0:
        await asyncio.sleep(1.0)
        samples.append((time.monotonic() - t0, float(vehicle.truth.velocity[0]), vehicle.firmware.mode))
    out["samples"] = samples
    out["offboard_distance"] = float(vehicle.truth.position[0]) - x0
    # Simulated seconds: a loaded machine runs the vehicle slower than the wall clock.
    out["offboard_sim_s"] = (vehicle.steps - steps0) * vehicle.dt
    out["offboard_mode"] = str(await _first(drone.telemetry.flight_mode()))
    await drone.action.hold()
    await asyncio.sleep(2.5)
    out["hold_mode"] = str(await _first(drone.telemetry.flight_mode()))
    out["hold_speed"] = float(np.linalg.norm(vehicle.truth.velocity))
    await drone.action.land()
    t_land = time.monotonic()
    while await _first(drone.telemetry.armed()) and time.monotonic() - t_land < 15.0:
        await asyncio.sleep(0.5)
    out["land_s"] = time.monotonic() - t_land
    out["armed_after"] = await _first(drone.telemetry.armed())
    out["in_air_after"] = await _first(drone.telemetry.in_air())
    return out


@pytest.mark.timeout(150)
@pytest.mark.parametrize("personality", PERSONALITIES)
def test_mavsdk_takes_off_holds_offboard_velocity_for_30_s_holds_and_lands(personality):
    pytest.importorskip("mavsdk")
    port = free_port()
    vehicle = serve(port, personality, gcs_system=245)  # MAVSDK's own system id
    try:
        out = asyncio.run(_mavsdk_flight(port, vehicle))
    finally:
        vehicle.close()
    h = out["health"]
    assert h.is_global_position_ok and h.is_local_position_ok and h.is_home_position_ok and h.is_armable
    assert out["boot_mode"] == ("HOLD" if personality == "px4" else "STABILIZED")
    assert (out["version"].flight_sw_major, out["version"].flight_sw_minor) == (0, 1)
    assert ("MIS_TAKEOFF_ALT" if personality == "px4" else "GUID_TIMEOUT") in out["params"]
    assert out["in_air"] and out["takeoff_alt"] == pytest.approx(0.38 + 2.0, abs=0.1)
    # Offboard velocity held for the whole 30 s: every sample in OFFBOARD/GUIDED at 0.5 m/s north.
    assert len(out["samples"]) >= 20 and out["samples"][-1][0] >= 29.5
    assert all(mode == OFFBOARD[personality] for _, _, mode in out["samples"])
    assert all(abs(vx - 0.5) < 0.05 for _, vx, _ in out["samples"])
    assert out["offboard_sim_s"] > 15.0
    assert out["offboard_distance"] == pytest.approx(0.5 * out["offboard_sim_s"], abs=1.0)
    assert out["offboard_mode"] == "OFFBOARD"  # MAVSDK's name for PX4 OFFBOARD and ArduPilot GUIDED
    assert out["hold_mode"] == "HOLD" and out["hold_speed"] < 0.1
    assert not out["armed_after"] and not out["in_air_after"] and out["land_s"] < 12.0
    summary = vehicle.summary()
    assert summary["collisions"] == 0 and summary["refused"]["foreign"] == 0


# ---- pymavlink as MAVProxy uses it ----------------------------------------------------------------


class GroundStation:
    """What MAVProxy does on a link: heartbeats, ``mode_string_v10``, ``set_mode``, parameters."""

    def __init__(self):
        self.conn = import_mavutil().mavlink_connection("udpin:127.0.0.1:0", source_system=255)
        self.port = self.conn.port.getsockname()[1]

    def heartbeat(self, timeout=5.0):
        self.conn.mav.heartbeat_send(6, 8, 0, 0, 0)
        msg = self.conn.recv_match(type="HEARTBEAT", blocking=True, timeout=timeout)
        assert msg is not None, "no HEARTBEAT"
        return msg

    def mode(self) -> str:
        self.heartbeat()
        return import_mavutil().mode_string_v10(self.heartbeat())

    def ack(self, command: int, timeout=3.0) -> int:
        t0 = time.monotonic()
        while time.monotonic() - t0 < timeout:
            m = self.conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.5)
            if m is not None and m.command == command:
                return int(m.result)
        raise AssertionError(f"no COMMAND_ACK for {command}")


@pytest.mark.timeout(90)
@pytest.mark.parametrize("personality", PERSONALITIES)
def test_mavproxy_style_modes_parameters_and_refusals(personality):
    gcs = GroundStation()
    vehicle = serve(gcs.port, personality, start="air")
    conn = gcs.conn
    try:
        gcs.heartbeat()
        conn.target_system, conn.target_component = 1, 1
        if personality == "px4":  # no set-points from this station: PX4's offboard-loss failsafe holds
            assert gcs.mode() == "LOITER"
        else:  # ArduPilot stays in GUIDED and stops
            assert gcs.mode() == "GUIDED"
        hold = "LOITER"
        conn.set_mode(hold)  # pymavlink's own mode table, as MAVProxy's "mode LOITER"
        assert gcs.ack(176) == 0
        assert gcs.mode() == hold
        conn.set_mode("ACRO")  # a real mode this simulator does not fly
        assert gcs.ack(176) == (1 if personality == "px4" else 4)  # TEMPORARILY_REJECTED / FAILED
        assert gcs.mode() == hold
        z0 = float(vehicle.truth.position[2])
        conn.set_mode("LAND")
        assert gcs.ack(176) == 0
        assert gcs.mode() == "LAND"
        time.sleep(1.5)
        assert float(vehicle.truth.position[2]) < z0 - 0.4
        # Parameters, as MAVProxy's "param fetch" / "param set".
        # A slow reader's UDP buffer overflows with telemetry and drops datagrams, so MAVProxy asks
        # again for what has not come; so does this station, every 2 s.
        names = set()
        t0 = asked = time.monotonic()
        conn.param_fetch_all()
        while time.monotonic() - t0 < 20.0:
            if time.monotonic() - asked > 2.0:
                conn.param_fetch_all()
                asked = time.monotonic()
            m = conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.5)
            if m is not None:
                names.add(m.param_id)
                if len(names) == m.param_count:
                    break
        assert len(names) == 5
        timeout_param = "COM_OF_LOSS_T" if personality == "px4" else "GUID_TIMEOUT"
        conn.param_set_send(timeout_param, 2.0)
        t0 = time.monotonic()
        while time.monotonic() - t0 < 10.0:  # skip the answers to the list's repeats
            m = conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=2.0)
            if m is None:
                conn.param_set_send(timeout_param, 2.0)
            elif m.param_id == timeout_param and m.param_value == 2.0:
                break
        assert m is not None and m.param_id == timeout_param and m.param_value == 2.0
        # Message intervals.
        conn.mav.command_long_send(1, 1, 511, 0, 33, 1e6, 0, 0, 0, 0, 0)  # GLOBAL_POSITION_INT at 1 Hz
        assert gcs.ack(511) == 0
        conn.mav.command_long_send(1, 1, 512, 0, 242, 0, 0, 0, 0, 0, 0)  # HOME_POSITION now
        assert gcs.ack(512) == 0
        assert conn.recv_match(type="HOME_POSITION", blocking=True, timeout=2.0) is not None
    finally:
        vehicle.close()
        conn.close()


# ---- the backend's PX4 and ArduPilot branches -----------------------------------------------------


@pytest.mark.timeout(90)
@pytest.mark.parametrize("personality", PERSONALITIES)
def test_the_backend_takes_off_flies_and_lands_each_personality(personality):
    cli = MavlinkBackend("udpin:127.0.0.1:0", takeoff_altitude=1.5, connect_timeout=30.0)
    vehicle = serve(cli.conn.port.getsockname()[1], personality)  # disarmed on the floor
    try:
        cli.reset()
        assert cli.armed and cli.flight_mode == OFFBOARD[personality]
        assert vehicle.truth.position[2] >= 1.4
        for _ in range(40):  # 2 s north at 1 m/s
            cli.send_command(np.array([1.0, 0.0, 0.0, 0.0]))
            cli.read_frame()
        assert vehicle.truth.velocity[0] == pytest.approx(1.0, abs=0.1)
        assert cli.setpoints_accepted is True
        cli.hold(autopilot_mode=True)
        assert cli.flight_mode == modes.HOLD_MODE[modes.Autopilot[personality.upper()]]
        cli.land()
        t0 = time.monotonic()
        while cli.armed:
            assert time.monotonic() - t0 < 10.0
            time.sleep(0.1)
        assert not cli.disarmed_in_flight and not cli.link_info()["disarmed_in_flight"]
        assert vehicle.summary()["collisions"] == 0
    finally:
        cli.close()
        vehicle.close()
