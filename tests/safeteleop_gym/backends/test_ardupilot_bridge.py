"""The JSON physics that ArduPilot flies, without the autopilot: protocol, parameters, physics, bridge.

The ``ardupilot_sitl`` tests fly the real autopilot; these pin down each piece it relies on, fast.
"""

from __future__ import annotations

import json
import math
import socket

import numpy as np
import pytest

from safeteleop_gym.backends.ardupilot import _kernels, _reference, protocol
from safeteleop_gym.backends.ardupilot.braking import GuidedBraking
from safeteleop_gym.backends.ardupilot.bridge import JsonBridge
from safeteleop_gym.backends.ardupilot.launcher import serial_device
from safeteleop_gym.backends.ardupilot.parameters import (
    SPIN_MAX,
    SPIN_MIN,
    copter_parameters,
    hover_thrust,
    thrust_expo,
    write_parameter_file,
)
from safeteleop_gym.backends.ardupilot.physics import GEAR_HEIGHT, NO_ECHO_MARGIN, MotorPhysics
from safeteleop_gym.errors import ConfigError
from safeteleop_gym.sensors.presets import load_sensors
from safeteleop_gym.vehicle import Quadrotor, QuadrotorParams

PARAMS = QuadrotorParams()
WALL_AHEAD = {  # a wall whose face is 3 m ahead of the start
    "bounds": {"min": [-5, -5, 0], "max": [10, 5, 4]},
    "boxes": [{"center": [3.1, 0, 2], "half_extents": [0.1, 4, 2]}],
    "start": {"position": [0, 0, 1.5], "yaw": 0.0},
}


def _pwm(u: float) -> np.ndarray:
    """Servo outputs with the four motors at ESC input ``u``."""
    pwm = np.full(16, 1500, dtype=np.uint16)
    pwm[:4] = round(1000 + 1000 * u)
    return pwm


def _parse(line: bytes) -> dict:
    text = line.decode("ascii")
    assert text.startswith("\n") and text.endswith("\n") and text.count("\n") == 2
    assert ": " not in text and ", " not in text  # ArduPilot's parser needs the compact form
    return json.loads(text)


# --- protocol ------------------------------------------------------------------------------------


def test_servo_packets_decode_and_other_datagrams_do_not():
    pkt = protocol.decode_servo_packet(protocol.encode_servo_packet(800, 41, [1100, 1200, 1300, 1400]))
    assert (pkt.frame_rate, pkt.frame_count) == (800, 41)
    assert pkt.pwm[:5].tolist() == [1100, 1200, 1300, 1400, 0] and len(pkt.pwm) == 16
    good = protocol.encode_servo_packet(800, 1, [1000] * 16)
    assert protocol.decode_servo_packet(good[:-2]) is None  # wrong size
    assert protocol.decode_servo_packet(b"\x00\x00" + good[2:]) is None  # wrong magic


def test_state_line_is_compact_json_with_no_data_as_negative():
    readings = np.arange(16, dtype=float) * 0.5
    line = protocol.encode_state(1.25, readings.tolist(), protocol.encode_ranges([1.5, math.nan, 6.0]))
    d = _parse(line)
    assert d["timestamp"] == 1.25
    assert d["imu"]["gyro"] == [0.0, 0.5, 1.0] and d["imu"]["accel_body"] == [1.5, 2.0, 2.5]
    assert d["position"] == [3.0, 3.5, 4.0] and d["velocity"] == [4.5, 5.0, 5.5]
    assert d["quaternion"] == [6.0, 6.5, 7.0, 7.5]
    assert (d["rng_1"], d["rng_2"], d["rng_3"]) == (1.5, protocol.NO_DATA, 6.0)
    with pytest.raises(ValueError, match="at most 6"):
        protocol.encode_ranges([1.0] * 7)


def test_serial_device_maps_the_ground_station_address():
    assert serial_device("udpout:127.0.0.1:14551") == "udpclient:127.0.0.1:14551"
    assert serial_device("tcp:5760") == "tcp:5760"
    with pytest.raises(ConfigError, match="mavlink"):
        serial_device("udpin:127.0.0.1:14550")


# --- parameters ----------------------------------------------------------------------------------


def test_arducopter_thrust_curve_is_the_simulated_esc_exactly():
    # ArduPilot: actuator a = s_min + (s_max - s_min) x with thrust T = (1 - e) x + e x^2.
    # The simulated ESC: thrust fraction a^2. Above the idle thrust s_min^2 they must agree.
    e = thrust_expo()
    for T in np.linspace(0.0, 1.0, 11):
        x = ((e - 1) + math.sqrt((1 - e) ** 2 + 4 * e * T)) / (2 * e)
        a = SPIN_MIN + (SPIN_MAX - SPIN_MIN) * x
        assert (a * a - SPIN_MIN**2) / (SPIN_MAX**2 - SPIN_MIN**2) == pytest.approx(T, abs=1e-12)
    # At MOT_THST_HOVER the simulated rotors carry exactly the weight.
    T = hover_thrust(PARAMS)
    x = ((e - 1) + math.sqrt((1 - e) ** 2 + 4 * e * T)) / (2 * e)
    a = SPIN_MIN + (SPIN_MAX - SPIN_MIN) * x
    assert 4 * PARAMS.motor_constant * (a * PARAMS.max_rotor_speed) ** 2 == pytest.approx(
        PARAMS.mass * PARAMS.gravity
    )


def test_parameters_describe_frame_rangefinders_and_avoidance(tmp_path):
    layout = load_sensors("paper-sim")[0]
    p = copter_parameters(PARAMS, layout)
    assert (p["FRAME_CLASS"], p["FRAME_TYPE"]) == (1, 1)
    # front, left, back, right, up, down as ArduPilot rotations (2 is right, 6 left).
    assert [p[f"RNGFND{n}_ORIENT"] for n in range(1, 7)] == [0, 6, 4, 2, 24, 25]
    assert all(p[f"RNGFND{n}_TYPE"] == 100 for n in range(1, 7))
    assert p["RNGFND2_POS_Y"] == -0.2  # the left sonar: FRD y is right
    assert p["PRX1_TYPE"] == 0 and "AVOID_MARGIN" not in p
    assert p["WPNAV_ACCEL"] == 500 and p["ANGLE_MAX"] == 3000
    avoid = copter_parameters(PARAMS, layout, avoidance=True, avoid_margin=1.5)
    assert (avoid["PRX1_TYPE"], avoid["AVOID_ENABLE"], avoid["AVOID_MARGIN"]) == (4, 2, 1.5)
    text = write_parameter_file(tmp_path / "x.parm", avoid).read_text()
    assert "PRX1_TYPE 4\n" in text and "AVOID_MARGIN 1.5\n" in text


@pytest.mark.parametrize(
    ("sensors", "kwargs", "field"),
    [
        ({"sonars": [{"direction": [1, 1, 0.3], "position": [0, 0, 0]}]}, {}, "orientation"),
        ({"sonars": [{"direction": [0, 0, 1], "position": [0, 0, 0]}]}, {"avoidance": True}, "horizontal"),
        ("paper-sim", {"braking": GuidedBraking(accel=9.0)}, "braking.accel"),
        ("paper-sim", {"avoid_margin": -1.0}, "avoid_margin"),
    ],
)
def test_parameters_refuse_what_arducopter_cannot_do(sensors, kwargs, field):
    with pytest.raises(ConfigError, match=field):
        copter_parameters(PARAMS, load_sensors(sensors)[0], **kwargs)


def test_guided_braking_model():
    b = GuidedBraking(accel=5.0, jerk=20.0, delay=0.3)
    assert b.braking_distance(0.0) == 0.0
    assert b.braking_distance(5.0) == pytest.approx(5 * 0.3 + 25 / 10 + 5 * 5 / 40)
    assert b.braking_distance(-1.0) == pytest.approx(0.3 + 1.0 * math.sqrt(1.0 / 20.0))  # below A^2/J
    d = [b.braking_distance(v) for v in np.linspace(0, 6, 61)]
    assert np.all(np.diff(d) > 0)  # the shields rely on it growing with speed
    with pytest.raises(ConfigError, match="jerk"):
        GuidedBraking(jerk=0.0)


# --- the physics ---------------------------------------------------------------------------------


def test_tick_kernels_match_their_numpy_reference():
    quad = Quadrotor()
    quad.reset((0.3, -0.2, 1.2), yaw=2.0, velocity=(1.0, -0.5, 0.2))
    fast, slow = quad.state.copy(), quad.state.copy()
    rng = np.random.default_rng(7)
    home = np.array([0.1, 0.2, 0.0])
    buf = [np.zeros(4), np.zeros(3), np.zeros(_kernels.OUT_SIZE)]
    ref = [np.zeros(4), np.zeros(3), np.zeros(_kernels.OUT_SIZE)]
    for i in range(60):
        pwm = (1000 + 1000 * (PARAMS.hover_motor_input + rng.uniform(-0.2, 0.2, 16))).astype(np.uint16)
        dt = 1.0 / 800 if i % 5 else 1.0 / 400
        height = 1.19 if i == 30 else 0.1  # once on the "floor" just below it
        t1 = _kernels.fly(fast, pwm, 1000.0, 1000.0, dt, 1, PARAMS.packed, height, buf[0], buf[1])
        t2 = _reference.fly(slow, pwm, 1000.0, 1000.0, dt, 1, PARAMS.packed, height, ref[0], ref[1])
        assert t1 == t2
        _kernels.measure(fast, buf[1], dt, home, PARAMS.gravity, buf[2])
        _reference.measure(slow, ref[1], dt, home, PARAMS.gravity, ref[2])
        np.testing.assert_allclose(fast, slow, rtol=1e-9, atol=1e-9, err_msg=f"state after tick {i}")
        np.testing.assert_allclose(buf[2], ref[2], rtol=1e-9, atol=1e-9, err_msg=f"readings after tick {i}")


def test_standing_vehicle_reads_gravity_and_its_home():
    ph = MotorPhysics(WALL_AHEAD)
    d = _parse(ph.step(_pwm(0.0), 1 / 800))
    assert d["imu"]["accel_body"] == pytest.approx([0.0, 0.0, -PARAMS.gravity])
    assert d["position"] == pytest.approx([0.0, 0.0, -GEAR_HEIGHT])
    assert d["quaternion"] == pytest.approx([1.0, 0.0, 0.0, 0.0])
    assert ph.vehicle.stand(ph.stand_height)


def test_thrust_above_hover_lifts_off_and_climbs_in_ned():
    ph = MotorPhysics(WALL_AHEAD)
    u = PARAMS.hover_motor_input + 0.03
    for _ in range(800):  # 1 s
        d = _parse(ph.step(_pwm(u), 1 / 800))
    assert d["position"][2] < -GEAR_HEIGHT - 0.1 and d["velocity"][2] < -0.2  # up is -D
    assert d["imu"]["accel_body"][2] < -PARAMS.gravity  # more than 1 g of specific force, upward


def test_yaw_turns_into_ned_heading_and_rangefinders_see_the_wall():
    ph = MotorPhysics(WALL_AHEAD, seed=0)
    ph.place((1.0, 0.0, 1.5), yaw=math.pi / 2)  # facing +y world: west
    d = _parse(ph.step(_pwm(PARAMS.hover_motor_input), 1 / 800))
    w, x, y, z = d["quaternion"]
    assert math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)) == pytest.approx(-math.pi / 2, abs=1e-6)
    # Facing west (+y), the wall at +x is on the vehicle's right: rng_4.
    assert d["rng_4"] == pytest.approx(3.0 - 1.0 - 0.2, abs=0.1)  # the right sonar sits 0.2 m out
    assert d["rng_2"] == pytest.approx(5.0 + NO_ECHO_MARGIN)  # left: nothing within 5 m


def test_flying_into_the_wall_is_one_contact_and_stops_the_vehicle():
    ph = MotorPhysics(WALL_AHEAD)
    ph.place((2.0, 0.0, 1.5), velocity=(3.0, 0.0, 0.0))
    for _ in range(400):  # 0.5 s at hover thrust: it coasts into the wall 0.62 m ahead
        ph.step(_pwm(PARAMS.hover_motor_input), 1 / 800)
    assert ph.collisions == 1 and ph.min_clearance == 0.0
    assert ph.vehicle.position[0] <= 3.0 - PARAMS.hull_radius + 1e-3
    truth = ph.take_ground_truth()
    assert truth.collision and truth.min_clearance == 0.0


# --- the bridge ----------------------------------------------------------------------------------


def test_bridge_answers_each_tick_resends_and_restarts():
    bridge = JsonBridge(MotorPhysics(WALL_AHEAD), port=0).start()
    client = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    client.settimeout(15.0)  # the bridge thread may wait for a core on a loaded machine
    try:

        def send(count: int, data: bytes | None = None) -> bytes:
            client.sendto(
                data or protocol.encode_servo_packet(800, count, [1000] * 4), ("127.0.0.1", bridge.port)
            )
            return client.recvfrom(4096)[0]

        first = send(0)
        assert _parse(first)["timestamp"] == pytest.approx(1 / 800)
        assert send(0) == first  # a resend: the same state, no new tick
        assert _parse(send(1))["timestamp"] == pytest.approx(2 / 800)
        assert bridge.physics.ticks == 2
        client.sendto(b"garbage", ("127.0.0.1", bridge.port))  # ignored, no reply
        assert _parse(send(0))["timestamp"] < 2 / 800  # frame_count went back: the autopilot restarted
        assert bridge.resets == 1
    finally:
        client.close()
        bridge.stop()
        bridge.physics.close()
