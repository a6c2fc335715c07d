"""Behaviour of the simulated quadrotor: hover, speed and tilt, limits, braking, determinism, contact."""

from __future__ import annotations

import math

import numpy as np
import pytest

from safeteleop_gym.errors import ActionError
from safeteleop_gym.vehicle import Quadrotor, QuadrotorParams

DT = 0.05  # the environment's control period
PARAMS = QuadrotorParams()
START = (0.0, 0.0, 1.5)


def fly(quad: Quadrotor, command, seconds: float, dt: float = DT) -> list[dict]:
    """Hold ``command`` for ``seconds``; return the state after every step."""
    log = []
    for i in range(round(seconds / dt)):
        quad.step(command, dt)
        log.append(
            {
                "t": (i + 1) * dt,
                "position": quad.position,
                "velocity": quad.velocity,
                "attitude": quad.attitude,
                "tilt": quad.tilt,
                "rotors": quad.rotor_speeds,
            }
        )
    return log


def cruise(speed: float, direction=(1.0, 0.0)) -> Quadrotor:
    """A vehicle in steady level flight at ``speed`` along ``direction`` (unit, horizontal)."""
    quad = Quadrotor()
    quad.reset(START)
    fly(quad, (speed * direction[0], speed * direction[1], 0.0, 0.0), 8.0)
    return quad


# --- hover and speed ----------------------------------------------------------------------


@pytest.mark.parametrize("yaw", [0.0, 2.0])
def test_zero_command_holds_position_for_10_s(yaw):
    quad = Quadrotor()
    quad.reset(START, yaw=yaw)
    log = fly(quad, (0.0, 0.0, 0.0, 0.0), 10.0)
    drift = max(np.linalg.norm(s["position"] - START) for s in log)
    assert drift < 0.1
    assert abs(log[-1]["attitude"][2] - yaw) < 1e-6


def test_full_forward_command_reaches_speed_pitching_nose_down():
    quad = Quadrotor()
    quad.reset(START)
    log = fly(quad, (5.0, 0.0, 0.0, 0.0), 8.0)
    vx = np.array([s["velocity"][0] for s in log])
    t = np.array([s["t"] for s in log])
    assert t[np.argmax(vx >= 4.5)] <= 3.0 and vx.max() >= 4.5
    assert vx.max() <= 5.05
    assert abs(vx[-1] - 5.0) < 0.01
    # FLU / Z-Y-X convention: accelerating forward shows a positive pitch (nose down), no roll.
    accelerating = t <= 1.0
    pitch = np.array([s["attitude"][1] for s in log])
    assert np.all(pitch[accelerating] > 0.0)
    assert pitch[accelerating].max() > math.radians(25.0)
    assert max(abs(s["attitude"][0]) for s in log) < 1e-6
    # The nose goes down: body x points below the horizon.
    assert quad.rotation[2, 0] < 0.0
    # Altitude is held while accelerating.
    assert max(abs(s["position"][2] - START[2]) for s in log) < 0.1


def test_diagonal_command_is_clipped_by_its_norm():
    quad = Quadrotor()
    quad.reset(START)
    log = fly(quad, (5.0, 5.0, 0.0, 0.0), 8.0)
    speed = np.array([np.hypot(*s["velocity"][:2]) for s in log])
    t = np.array([s["t"] for s in log])
    assert t[np.argmax(speed >= 4.5)] <= 3.0
    assert speed.max() <= 5.05
    assert abs(speed[-1] - 5.0) < 0.01
    vx, vy = log[-1]["velocity"][:2]
    assert abs(vx - vy) < 1e-6  # still along the diagonal
    # Forward acceleration pitches nose down; leftward (+y) acceleration rolls left side down.
    roll, pitch, _ = log[10]["attitude"]
    assert pitch > 0.1 and roll < -0.1
    # The heading is held: a small transient while the attitude swings, none in steady flight.
    assert max(abs(s["attitude"][2]) for s in log) < math.radians(3.0)
    assert abs(log[-1]["attitude"][2]) < 1e-6


def test_commands_beyond_the_limits_are_clipped():
    a, b = Quadrotor(), Quadrotor()
    for q in (a, b):
        q.reset(START)
    for _ in range(40):
        a.step((30.0, 0.0, 9.0, 10.0), DT)
        b.step((PARAMS.max_speed, 0.0, PARAMS.max_vertical_speed, PARAMS.max_yaw_rate), DT)
    assert np.array_equal(a.position, b.position)
    assert np.array_equal(a.quaternion, b.quaternion)


@pytest.mark.parametrize("vz", [2.0, -2.0])
def test_vertical_speed_is_tracked(vz):
    quad = Quadrotor()
    quad.reset((0.0, 0.0, 5.0))
    log = fly(quad, (0.0, 0.0, vz, 0.0), 3.0)
    v = np.array([s["velocity"][2] for s in log])
    assert abs(v[round(1.5 / DT) - 1] - vz) < 0.1  # within 5 % after 1.5 s
    assert np.all(np.abs(v) <= abs(vz) * 1.02)
    assert abs(v[-1] - vz) < 0.01
    assert np.linalg.norm(log[-1]["position"][:2]) < 1e-6
    # The climb lags the command by less than 0.4 s of travel (velocity loop 1/K_z = 0.25 s).
    lag = (vz * 3.0 - (log[-1]["position"][2] - 5.0)) / vz
    assert 0.0 < lag < 0.4


def test_vertical_command_is_clipped():
    quad = Quadrotor()
    quad.reset((0.0, 0.0, 5.0))
    log = fly(quad, (0.0, 0.0, 8.0, 0.0), 3.0)
    assert abs(log[-1]["velocity"][2] - PARAMS.max_vertical_speed) < 0.01


@pytest.mark.parametrize(("command", "expected"), [(1.0, 1.0), (-0.5, -0.5), (6.0, PARAMS.max_yaw_rate)])
def test_yaw_rate_is_tracked_and_clipped(command, expected):
    quad = Quadrotor()
    quad.reset(START)
    log = fly(quad, (0.0, 0.0, 0.0, command), 4.0)
    yaw = np.unwrap([s["attitude"][2] for s in log])
    rate = np.diff(yaw[round(1.0 / DT) :]) / DT  # after a 1 s transient
    assert np.allclose(rate, expected, rtol=0.02)
    assert max(np.linalg.norm(s["position"] - START) for s in log) < 0.05


def test_tilt_and_rotor_speeds_stay_within_limits_under_aggressive_commands():
    quad = Quadrotor()
    quad.reset(START)
    rng = np.random.default_rng(7)
    limits = np.array([PARAMS.max_speed, PARAMS.max_speed, PARAMS.max_vertical_speed, PARAMS.max_yaw_rate])
    tilts, rotors = [], []
    for _ in range(40):
        # Full-stick commands with frequent reversals: the hardest case for the tilt limit.
        command = np.sign(rng.uniform(-1, 1, 4)) * limits * 1.5
        for _ in range(rng.integers(2, 20)):
            for _ in range(5):
                quad.step(command, 0.01)
                tilts.append(quad.tilt)
                rotors.append(quad.rotor_speeds)
            if rng.random() < 0.3:
                command = -command
    rotors = np.array(rotors)
    assert max(tilts) <= PARAMS.max_tilt
    assert max(tilts) > 0.95 * PARAMS.max_tilt  # the sequence did reach the limit
    assert rotors.min() >= PARAMS.min_rotor_speed - 1e-9
    assert rotors.max() <= PARAMS.max_rotor_speed + 1e-9
    assert np.all(np.isfinite(quad.position))
    assert abs(np.linalg.norm(quad.quaternion) - 1.0) < 1e-12


def test_reversal_at_full_speed_stays_within_the_tilt_limit():
    quad = cruise(5.0)
    log = fly(quad, (-5.0, 0.0, 0.0, 0.0), 5.0, dt=0.005)
    assert max(s["tilt"] for s in log) <= PARAMS.max_tilt
    assert abs(log[-1]["velocity"][0] + 5.0) < 0.01


# --- attitude conventions -------------------------------------------------------------------


def test_attitude_angles_rebuild_the_rotation():
    quad = Quadrotor()
    quad.reset(START, yaw=0.7)
    fly(quad, (3.0, -4.0, 1.0, 0.5), 0.6)
    roll, pitch, yaw = quad.attitude
    cr, sr, cp, sp, cy, sy = (f(a) for a in (roll, pitch, yaw) for f in (math.cos, math.sin))
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    assert np.allclose(Rz @ Ry @ Rx, quad.rotation, atol=1e-12)
    assert abs(math.cos(quad.tilt) - quad.rotation[2, 2]) < 1e-12


def test_reset_is_level_at_hover():
    quad = Quadrotor()
    quad.reset((1.0, 2.0, 3.0), yaw=-1.0, velocity=(0.5, 0.0, 0.0))
    assert np.array_equal(quad.position, [1.0, 2.0, 3.0])
    assert np.array_equal(quad.velocity, [0.5, 0.0, 0.0])
    assert np.allclose(quad.attitude, [0.0, 0.0, -1.0])
    assert np.array_equal(quad.body_rates, np.zeros(3))
    assert np.allclose(quad.rotor_speeds, PARAMS.hover_rotor_speed)
    # A copy, not a view into the state.
    quad.position[0] = 99.0
    assert quad.position[0] == 1.0


# --- braking -------------------------------------------------------------------------------


@pytest.mark.parametrize("speed", [1.0, 3.0, 5.0])
@pytest.mark.parametrize("direction", [(1.0, 0.0), (math.sqrt(0.5), math.sqrt(0.5))])
def test_braking_stays_within_the_documented_model(speed, direction):
    quad = cruise(speed, direction)
    start = quad.position[:2]
    d = np.array(direction)
    log = fly(quad, (0.0, 0.0, 0.0, 0.0), 5.0, dt=0.005)
    travelled = max((s["position"][:2] - start) @ d for s in log)
    t_stop = next(s["t"] for s in log if np.hypot(*s["velocity"][:2]) < 0.1)
    model = PARAMS.braking_distance(speed)
    assert travelled <= model
    assert travelled >= 0.6 * model  # the model is conservative, not vacuous
    assert t_stop <= PARAMS.braking_time(speed, stop_speed=0.1)
    assert np.hypot(*log[-1]["velocity"][:2]) < 0.01  # and it does come to rest
    assert max(s["tilt"] for s in log) <= PARAMS.max_tilt


def test_braking_model_shape():
    assert PARAMS.braking_distance(0.0) == 0.0
    assert PARAMS.braking_time(0.05) == 0.0
    speeds = np.linspace(0.0, 8.0, 81)
    d = [PARAMS.braking_distance(v) for v in speeds]
    t = [PARAMS.braking_time(v) for v in speeds[1:]]
    assert np.all(np.diff(d) > 0) and np.all(np.diff(t) >= 0)
    assert PARAMS.braking_distance(-3.0) == PARAMS.braking_distance(3.0)
    # Without drag, the saturated phase is the constant-deceleration v^2 / (2 a).
    nodrag = QuadrotorParams(drag_linear=(0.0, 0.0, 0.0))
    a, k = nodrag.max_horizontal_accel, nodrag.velocity_gain_xy
    v_s = a / k
    expected = 5.0 * nodrag.response_delay + (25.0 - v_s**2) / (2 * a) + v_s / k
    assert nodrag.braking_distance(5.0) == pytest.approx(expected, rel=1e-12)
    with pytest.raises(ValueError, match="stop_speed"):
        PARAMS.braking_time(1.0, stop_speed=0.0)


def test_derived_constants():
    assert PARAMS.max_horizontal_accel == pytest.approx(9.81 * math.tan(math.radians(30.0)))
    assert PARAMS.velocity_time_constant == pytest.approx(1.0 / (1.8 + 0.556 / 1.5))
    assert PARAMS.hover_rotor_speed == pytest.approx(math.sqrt(1.5 * 9.81 / (4 * 5.84e-6)))
    assert 1.5 < PARAMS.thrust_to_weight < 2.5
    assert PARAMS.max_speed == 5.0 and PARAMS.max_vertical_speed == 2.0
    assert 0.25 <= PARAMS.hull_radius <= 0.4


# --- determinism ---------------------------------------------------------------------------


def test_same_inputs_give_bit_identical_states():
    rng = np.random.default_rng(3)
    commands = rng.uniform(-6.0, 6.0, size=(100, 4))
    a, b = Quadrotor(), Quadrotor()
    for q in (a, b):
        q.reset(START, yaw=0.4, velocity=(1.0, -1.0, 0.0))
    for command in commands:
        a.step(command, DT)
        b.step(command.tolist(), DT)
    for name in ("position", "velocity", "quaternion", "body_rates", "rotor_speeds", "acceleration"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    # Resetting replays exactly.
    a.reset(START, yaw=0.4, velocity=(1.0, -1.0, 0.0))
    for command in commands:
        a.step(command, DT)
    assert np.array_equal(a.position, b.position)


def test_control_periods_that_are_not_a_multiple_of_the_physics_step():
    quad = Quadrotor()
    quad.reset(START)
    fly(quad, (2.0, 0.0, 0.0, 0.0), 6.0, dt=1.0 / 30.0)
    assert abs(quad.velocity[0] - 2.0) < 0.01


# --- contact -------------------------------------------------------------------------------


def test_resolve_contact_pushes_out_and_removes_inward_velocity():
    quad = Quadrotor()
    quad.reset((1.0, 0.0, 1.0), velocity=(3.0, 2.0, 0.0))
    quad.resolve_contact((-2.0, 0.0, 0.0), 0.05)  # wall ahead at +x: normal points back (-x)
    assert np.allclose(quad.position, [0.95, 0.0, 1.0])
    assert np.allclose(quad.velocity, [0.0, 2.0, 0.0])  # sliding along the wall is kept
    quad.resolve_contact((1.0, 0.0, 0.0), 0.0)  # moving away from a surface: untouched
    assert np.allclose(quad.velocity, [0.0, 2.0, 0.0])


def test_floor_contact_stops_a_descent():
    quad = Quadrotor()
    quad.reset((0.0, 0.0, 0.5))
    for _ in range(40):
        quad.step((0.0, 0.0, -2.0, 0.0), DT)
        z = quad.position[2] - PARAMS.hull_radius
        if z < 0.0:
            quad.resolve_contact((0.0, 0.0, 1.0), -z)
    assert quad.position[2] == pytest.approx(PARAMS.hull_radius)
    assert quad.velocity[2] >= 0.0


@pytest.mark.parametrize(
    ("normal", "penetration", "field"),
    [
        ((0.0, 0.0, 0.0), 0.1, "normal"),
        ((1.0, 0.0), 0.1, "normal"),
        ((0.0, 0.0, 1.0), -0.1, "penetration"),
        ((0.0, 0.0, 1.0), float("nan"), "penetration"),
        ((np.inf, 0.0, 1.0), 0.1, "normal"),
    ],
)
def test_resolve_contact_validates(normal, penetration, field):
    with pytest.raises(ValueError, match=field):
        Quadrotor().resolve_contact(normal, penetration)


# --- validation ----------------------------------------------------------------------------


@pytest.mark.parametrize(
    "command",
    [
        (1.0, 0.0, 0.0),
        np.zeros((4, 1)),
        np.zeros(5),
        (0.0, np.nan, 0.0, 0.0),
        (np.inf, 0.0, 0.0, 0.0),
        "abcd",
        (0.0, 0.0, "x", 0.0),
        None,
    ],
)
def test_bad_commands_raise_action_error(command):
    quad = Quadrotor()
    quad.reset(START)
    before = quad.position
    with pytest.raises(ActionError, match="command"):
        quad.step(command, DT)
    assert np.array_equal(quad.position, before)


def test_huge_finite_commands_are_clipped_not_rejected():
    quad = Quadrotor()
    quad.reset(START)
    quad.step((1e200, 0.0, -1e300, 1e250), DT)
    assert np.all(np.isfinite(quad.position))


@pytest.mark.parametrize("dt", [0.0, -0.05, float("nan"), float("inf"), "soon", None])
def test_bad_dt_raises(dt):
    with pytest.raises(ValueError, match="dt"):
        Quadrotor().step((0.0, 0.0, 0.0, 0.0), dt)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"position": (0.0, 0.0)}, "position"),
        ({"position": (0.0, np.nan, 1.0)}, "position"),
        ({"position": START, "yaw": np.inf}, "yaw"),
        ({"position": START, "velocity": (1.0,)}, "velocity"),
    ],
)
def test_bad_reset_raises(kwargs, field):
    with pytest.raises(ValueError, match=field):
        Quadrotor().reset(**kwargs)


def test_params_must_be_quadrotor_params():
    with pytest.raises(TypeError, match="params"):
        Quadrotor({"mass": 1.0})


def test_height_holds_while_pressed_against_a_wall_at_full_tilt():
    # A wall face at x = 1: every period the vehicle is pushed back out of it, as the simulator does.
    quad = Quadrotor()
    quad.reset(START)
    wall_x = 1.0 - PARAMS.hull_radius
    heights = []
    for _ in range(round(10.0 / DT)):
        quad.step((PARAMS.max_speed, 0.0, 0.0, 0.0), DT)
        depth = quad.position[0] - wall_x
        if depth > 0:
            quad.resolve_contact((-1.0, 0.0, 0.0), depth)
        heights.append(quad.position[2])
    assert np.degrees(quad.tilt) > 25.0  # still pushing at (almost) full tilt
    assert np.max(np.abs(np.array(heights) - START[2])) < 0.1


# --- the motor-level input path (an autopilot in the loop) ---------------------------------


def test_hover_motor_input_holds_the_vehicle_still():
    quad = Quadrotor()
    quad.reset(START)
    u = PARAMS.hover_motor_input
    for _ in range(2000):  # 2 s at 1 kHz
        quad.step_motors((u, u, u, u), 0.001)
    assert np.allclose(quad.position, START, atol=1e-6)
    assert np.allclose(quad.rotor_speeds, PARAMS.hover_rotor_speed)


def test_motor_inputs_roll_pitch_yaw_and_climb_the_documented_way():
    u = PARAMS.hover_motor_input
    du = 0.02
    # Rotors: 0 front-right CCW, 1 rear-left CCW, 2 front-left CW, 3 rear-right CW.
    cases = {
        "climb": ((u + du, u + du, u + du, u + du), lambda q: q.velocity[2] > 0.05),
        # Rear rotors faster: nose down (positive pitch), accelerating forward.
        "pitch": ((u - du, u + du, u - du, u + du), lambda q: q.body_rates[1] > 0.5),
        # Left rotors faster: right side down (positive roll).
        "roll": ((u - du, u + du, u + du, u - du), lambda q: q.body_rates[0] > 0.5),
        # CW rotors faster: their reaction torque turns the body counter-clockwise (positive yaw).
        "yaw": ((u - du, u - du, u + du, u + du), lambda q: q.body_rates[2] > 0.05),
    }
    for name, (motors, check) in cases.items():
        quad = Quadrotor()
        quad.reset(START)
        for _ in range(300):
            quad.step_motors(motors, 0.001)
        assert check(quad), name


def test_zero_motor_input_stops_the_rotors_and_the_vehicle_falls():
    quad = Quadrotor()
    quad.reset(START)
    for _ in range(20):
        quad.step_motors((0.0, -1.0, 0.0, 0.0), 0.01)  # below 0 is clipped to 0
    assert quad.rotor_speeds.max() < 1.0
    assert quad.velocity[2] < -1.0


@pytest.mark.parametrize("motors", [(0.5, 0.5, 0.5), (0.5, np.nan, 0.5, 0.5), "four", None])
def test_bad_motor_inputs_raise_action_error(motors):
    quad = Quadrotor()
    quad.reset(START)
    with pytest.raises(ActionError, match="motors"):
        quad.step_motors(motors, 0.001)


def test_stand_holds_the_vehicle_on_the_floor_until_the_rotors_lift_it():
    quad = Quadrotor()
    quad.reset((0.0, 0.0, 0.1), yaw=1.0)
    for _ in range(500):  # idle rotors: it stands, level, at rest, heading kept
        quad.step_motors((0.2, 0.2, 0.2, 0.2), 0.002)
        assert quad.stand(0.1)
    assert quad.position[2] == pytest.approx(0.1)
    assert np.allclose(quad.velocity, 0.0) and np.allclose(quad.attitude, [0.0, 0.0, 1.0])
    u = PARAMS.hover_motor_input + 0.05
    touching = []
    for _ in range(500):  # above hover thrust: it lifts off and climbs
        quad.step_motors((u, u, u, u), 0.002)
        touching.append(quad.stand(0.1))
    assert touching[0] and not touching[-1]
    assert quad.position[2] > 0.3
