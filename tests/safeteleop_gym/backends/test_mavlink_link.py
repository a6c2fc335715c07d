"""The MAVLink backend against a real protocol peer over UDP loopback (the sitl, or a hand-made vehicle).

Each test binds its own ephemeral UDP port (``udpin:127.0.0.1:0``), so tests may run in parallel.
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from safeteleop_gym.backends import mavlink_frames as mf
from safeteleop_gym.backends.mavlink import MavlinkBackend, import_mavutil
from safeteleop_gym.errors import BackendError, ConfigError
from safeteleop_gym.sensor_frame import SonarStatus

ROOT = Path(__file__).resolve().parents[3]


def client(**kw) -> tuple[MavlinkBackend, int]:
    kw.setdefault("sensors", "paper-sim")
    cli = MavlinkBackend("udpin:127.0.0.1:0", **kw)
    return cli, cli.conn.port.getsockname()[1]


def wait_for(pred, timeout: float, step: float = 0.01) -> float:
    """Seconds until ``pred()`` holds; fails after ``timeout``."""
    t0 = time.monotonic()
    while not pred():
        if time.monotonic() - t0 > timeout:
            raise AssertionError(f"condition not met within {timeout} s")
        time.sleep(step)
    return time.monotonic() - t0


@pytest.fixture
def sitl_pair():
    """A client and an in-process sitl serving paper-wall in real time."""
    from safeteleop_gym.backends.sim import SimBackend
    from safeteleop_gym.backends.sitl import SitlVehicle

    cli, port = client()
    sim = SimBackend("paper-wall", "paper-sim", 0.05)
    vehicle = SitlVehicle(sim, f"udpout:127.0.0.1:{port}", seed=0).start()
    yield cli, vehicle
    cli.close()
    vehicle.close()


def fly(cli: MavlinkBackend, command, steps: int):
    frame = None
    for _ in range(steps):
        cli.send_command(np.asarray(command, dtype=float))
        frame = cli.read_frame()
    return frame


def test_frames_over_the_link_match_the_simulator(sitl_pair):
    cli, vehicle = sitl_pair
    first = cli.reset()
    assert first.layout is cli.layout and first.t < 0.1
    frame = fly(cli, [0, 0, 0, 0], 10)
    # Compare once the vehicle holds still: a frame over the link is some milliseconds older than
    # the simulator's, which on a loaded machine is centimetres while it still settles.
    for _ in range(400):
        if abs(float(vehicle.truth.velocity[2])) < 0.01 and np.abs(vehicle.truth.velocity).max() < 0.02:
            break
        frame = fly(cli, [0, 0, 0, 0], 1)
    frame = fly(cli, [0, 0, 0, 0], 2)
    sim = vehicle.frame
    np.testing.assert_array_equal(frame.sonar_status, sim.sonar_status)
    valid = sim.sonar_status == SonarStatus.VALID
    assert valid.any()  # the down sonar sees the floor
    # centimetres, and hover jitter between the two instants
    np.testing.assert_allclose(frame.sonar_range[valid], sim.sonar_range[valid], atol=0.02)
    no_echo = sim.sonar_status == SonarStatus.NO_ECHO
    np.testing.assert_array_equal(frame.sonar_range[no_echo], cli.layout.max_range[no_echo])
    np.testing.assert_allclose(frame.attitude, sim.attitude, atol=0.01)
    assert frame.altitude == pytest.approx(sim.altitude, abs=0.02)
    np.testing.assert_allclose(frame.velocity, vehicle.truth.velocity, atol=0.05)
    status = cli.link_status()
    assert not status.link_lost and status.setpoints_accepted is True and status.reason == ""
    assert vehicle.gcs_heard  # the client's own heartbeat reaches the vehicle


def test_world_frame_set_points_move_the_vehicle_the_right_way(sitl_pair):
    cli, vehicle = sitl_pair
    cli.reset()
    p0 = vehicle.truth.position.copy()
    yaw0 = float(vehicle.truth.attitude[2])
    fly(cli, [0.0, 1.0, 0.4, 0.5], 20)  # world +y (west, left of a north-facing vehicle), up, CCW
    p1, yaw1 = vehicle.truth.position, float(vehicle.truth.attitude[2])
    assert p1[1] - p0[1] > 0.4
    assert p1[2] - p0[2] > 0.1
    assert abs(p1[0] - p0[0]) < 0.1
    assert mf.wrap_angle(yaw1 - yaw0) > 0.2
    # The client's own estimate agrees with the simulator's truth (NWU about the local origin).
    np.testing.assert_allclose(cli.local_position(), p1, atol=0.15)


def test_stopping_the_vehicle_is_link_loss_and_a_hold(sitl_pair):
    cli, vehicle = sitl_pair
    cli.reset()
    fly(cli, [1.0, 0, 0, 0], 5)
    vehicle.stop()
    elapsed = wait_for(lambda: cli.link_lost, 1.5)
    assert elapsed < 1.0
    status = cli.link_status()
    assert status.link_lost and "no message" in status.reason
    cli.send_command(np.array([2.0, 0, 0, 0]))  # the pilot pushes on; the keep-alive holds anyway
    time.sleep(0.15)
    assert cli._sent[-1][1] == (0.0, 0.0, 0.0, 0.0)
    frame = cli.read_frame()
    assert np.all(frame.sonar_status == SonarStatus.INVALID)  # all stale


def test_a_silent_sensor_reads_invalid_after_half_a_second(sitl_pair):
    cli, vehicle = sitl_pair
    cli.reset()
    fly(cli, [0, 0, 0, 0], 4)
    down = cli.layout.names.index("down")
    assert cli.read_frame().sonar_status[down] == SonarStatus.VALID
    vehicle._next_sonar[down] = math.inf  # that sonar goes quiet; the rest keep streaming
    t0 = time.monotonic()
    while cli.read_frame().sonar_status[down] != SonarStatus.INVALID:
        assert time.monotonic() - t0 < 1.0
    assert 0.4 < time.monotonic() - t0 < 0.7
    frame = cli.read_frame()
    assert not cli.link_lost
    assert frame.sonar_status[cli.layout.names.index("front")] == SonarStatus.NO_ECHO


def test_a_vehicle_that_stops_accepting_set_points_is_reported(sitl_pair):
    cli, vehicle = sitl_pair
    cli.reset()
    fly(cli, [1.5, 0, 0, 0], 30)
    assert cli.setpoints_accepted is True
    assert vehicle.truth.velocity[0] > 1.0
    vehicle.accept_setpoints = False
    t0 = time.monotonic()
    while cli.setpoints_accepted is not False:
        fly(cli, [1.5, 0, 0, 0], 1)
        assert time.monotonic() - t0 < 2.0
    status = cli.link_status()
    assert "POSITION_TARGET_LOCAL_NED" in status.reason and not status.link_lost
    vehicle.accept_setpoints = True
    wait_for(lambda: (fly(cli, [1.5, 0, 0, 0], 1), cli.setpoints_accepted)[1] is True, 2.0)


def test_a_stale_command_becomes_a_hold(sitl_pair):
    cli, vehicle = sitl_pair
    cli.reset()
    cli.send_command(np.array([1.0, 0, 0, 0]))
    time.sleep(0.2)
    assert cli._sent[-1][1][0] == 1.0
    time.sleep(0.5)  # the environment stopped stepping
    assert cli._sent[-1][1] == (0.0, 0.0, 0.0, 0.0)
    assert not cli.link_lost


def test_land_and_arm_commands_are_acknowledged(sitl_pair):
    cli, vehicle = sitl_pair
    cli.reset()
    assert cli.armed
    z0 = float(vehicle.truth.position[2])
    cli.land()
    time.sleep(1.0)
    assert float(vehicle.truth.position[2]) < z0 - 0.3
    cli.arm()
    cli.takeoff(z0 - 0.1, timeout=10.0)  # the generic vehicle climbs on velocity set-points
    assert cli.local_position()[2] >= z0 - 0.25


def test_no_vehicle_is_a_backend_error():
    cli, _ = client(connect_timeout=0.3)
    try:
        with pytest.raises(BackendError, match="no vehicle"):
            cli.reset()
    finally:
        cli.close()
    cli.close()  # twice is harmless
    with pytest.raises(BackendError, match="closed"):
        cli.read_frame()


def test_bad_arguments_name_the_field():
    with pytest.raises(ConfigError, match="link_timeout"):
        MavlinkBackend("udpin:127.0.0.1:0", link_timeout=0)
    with pytest.raises(ConfigError, match="altitude_source"):
        MavlinkBackend("udpin:127.0.0.1:0", altitude_source="baro")
    with pytest.raises(ConfigError, match=r"sensor_ids\[3\]"):
        MavlinkBackend("udpin:127.0.0.1:0", sensor_ids={3: 17})
    cli, _ = client()
    try:
        with pytest.raises(ValueError, match="command"):
            cli.send_command(np.array([np.nan, 0, 0, 0]))
    finally:
        cli.close()


class HandVehicle:
    """A bare pymavlink peer sending exactly the messages a test asks for."""

    def __init__(self, port: int, autopilot: int = 12):
        mavutil = import_mavutil()
        url = f"udpout:127.0.0.1:{port}"
        self.conn = mavutil.mavlink_connection(url, source_system=1, source_component=1)
        self.autopilot = autopilot

    def alive(self):
        self.conn.mav.heartbeat_send(2, self.autopilot, 128 | 1, 0, 4)
        self.conn.mav.attitude_send(0, 0.1, 0.2, math.pi / 2, 0, 0, 0)
        self.conn.mav.local_position_ned_send(0, 1.0, 2.0, -3.0, 0.5, -0.25, 0.1)

    def distance(self, sid, orientation, cur, lo=20, hi=500, quality=0, q=(0, 0, 0, 0)):
        self.conn.mav.distance_sensor_send(0, lo, hi, cur, 1, sid, orientation, 255, 0.5, 0.5, q, quality)


@pytest.fixture
def hand_pair():
    cli, port = client(offboard=False)
    vehicle = HandVehicle(port)
    vehicle.alive()
    yield cli, vehicle
    cli.close()


def settle(cli, vehicle, send, n=5):
    for _ in range(n):
        vehicle.alive()
        send()
        time.sleep(0.02)
    return cli.read_frame()


def test_distance_sensors_map_to_the_layout_by_orientation(hand_pair):
    cli, vehicle = hand_pair
    vehicle.alive()
    cli.reset()
    names = cli.layout.names

    def send():
        vehicle.distance(7, 0, 123)  # forward, 1.23 m
        vehicle.distance(8, 2, 500)  # YAW_90: the right sonar; max range: no echo
        vehicle.distance(9, 6, 65535)  # YAW_270: the left sonar; unknown
        vehicle.distance(10, 25, 140, quality=90)  # down
        vehicle.distance(11, 24, 300, quality=1)  # up, invalid signal
        c = math.cos(math.pi / 2)  # CUSTOM: a half turn about FRD z, i.e. facing back
        vehicle.distance(12, 100, 250, q=(c, 0, 0, 1.0))

    frame = settle(cli, vehicle, send)
    got = {
        n: (float(r), SonarStatus(int(s)))
        for n, r, s in zip(names, frame.sonar_range, frame.sonar_status, strict=True)
    }
    assert got["front"] == (1.23, SonarStatus.VALID)
    assert got["right"] == (5.0, SonarStatus.NO_ECHO)
    assert got["left"][1] == SonarStatus.INVALID and math.isnan(got["left"][0])
    assert got["down"] == (1.40, SonarStatus.VALID)
    assert got["up"][1] == SonarStatus.INVALID
    assert got["back"] == (2.5, SonarStatus.VALID)
    assert cli.signal_quality[names.index("down")] == 90
    # ATTITUDE and LOCAL_POSITION_NED in the world frame (NWU): facing east is yaw -90 deg.
    np.testing.assert_allclose(frame.attitude, [0.1, -0.2, -math.pi / 2], atol=1e-6)
    np.testing.assert_allclose(frame.velocity, [0.5, 0.25, -0.1], atol=1e-6)
    np.testing.assert_allclose(cli.local_position(), [1.0, -2.0, 3.0], atol=1e-6)
    assert frame.altitude == pytest.approx(3.0)  # no ALTITUDE stream: height above the local origin


def test_explicit_sensor_ids_and_layout_range_limits():
    cli, port = client(offboard=False, sensor_ids={42: 2}, sensors="paper-real")  # 3 m sonars, no altimeter
    vehicle = HandVehicle(port)
    try:
        vehicle.alive()
        cli.reset()

        def send():
            vehicle.distance(42, 0, 150)  # says forward, but id 42 is declared the back sonar
            vehicle.distance(1, 0, 420, hi=600)  # a 6 m sensor reading 4.2 m: beyond this layout's 3 m

        frame = settle(cli, vehicle, send)
        names = cli.layout.names
        assert frame.sonar_range[names.index("back")] == 1.5
        assert frame.sonar_status[names.index("front")] == SonarStatus.NO_ECHO
        assert frame.sonar_range[names.index("front")] == 3.0
        assert math.isnan(frame.altitude)  # paper-real has no altimeter
    finally:
        cli.close()


def test_px4_mode_loss_means_set_points_refused():
    cli, port = client(offboard=False)
    vehicle = HandVehicle(port, autopilot=12)
    try:
        vehicle.alive()
        cli.reset()
        with cli._lock:
            cli._mode_wanted = "OFFBOARD"  # as after set_mode_offboard()
        vehicle.conn.mav.heartbeat_send(2, 12, 129, 6 << 16, 4)  # in OFFBOARD
        time.sleep(0.1)
        assert cli.setpoints_accepted is not False
        vehicle.conn.mav.heartbeat_send(2, 12, 129, 3 << 16, 4)  # the pilot switched to POSCTL
        time.sleep(0.1)
        assert cli.setpoints_accepted is False
        assert "OFFBOARD" in cli.link_status().reason
    finally:
        cli.close()


def test_killing_the_sitl_process_is_reported_as_link_loss_within_1_5_s():
    cli, port = client()
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "safeteleop_gym.cli",
            "sitl",
            "--world",
            "paper-wall",
            "--mavlink",
            f"udpout:127.0.0.1:{port}",
        ],
        cwd=ROOT,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    try:
        cli.connect_timeout = 60.0  # the first run may compile numba kernels
        cli.reset()
        frame = fly(cli, [1.0, 0, 0, 0], 10)
        assert not cli.link_lost and SonarStatus.INVALID not in frame.sonar_status
        proc.send_signal(signal.SIGKILL)
        t_kill = time.monotonic()
        while not cli.link_lost:
            cli.read_frame()
            assert time.monotonic() - t_kill < 1.5
        assert time.monotonic() - t_kill < 1.5
    finally:
        proc.kill()
        proc.wait(timeout=10)
        cli.close()


def test_sitl_command_prints_a_summary_on_sigterm():
    cli, port = client()
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "safeteleop_gym.cli",
            "sitl",
            "--world",
            "paper-wall",
            "--mavlink",
            f"udpout:127.0.0.1:{port}",
        ],
        cwd=ROOT,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        cli.connect_timeout = 60.0
        cli.reset()
        fly(cli, [1.0, 0, 0, 0], 20)
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=10)
    finally:
        proc.kill()
        cli.close()
    assert proc.returncode == 0, err
    import json

    summary = json.loads(out.strip().splitlines()[-1])
    assert summary["steps"] >= 10 and summary["collisions"] == 0 and summary["gcs_heard"]
    assert summary["final_position"][0] > 0.1  # flew north = world +x


def test_a_live_connection_goes_in_as_the_backend_not_in_gym_makes_arguments():
    import gymnasium as gym

    import safeteleop_gym  # noqa: F401 - registers the environment

    conn = import_mavutil().mavlink_connection("udpin:127.0.0.1:0")
    kw = dict(world="paper-wall", task="free", shield="fastslam")
    try:
        with pytest.raises(ConfigError, match=r"^backend_kwargs\.connection: .*backend=MavlinkBackend\("):
            gym.make("SafeTeleop/Quadrotor-v0", backend="mavlink", backend_kwargs={"connection": conn}, **kw)
        env = gym.make("SafeTeleop/Quadrotor-v0", backend=MavlinkBackend(connection=conn), **kw)
        assert env.spec is not None and env.unwrapped.backend.conn is conn
        env.close()
    finally:
        conn.close()
