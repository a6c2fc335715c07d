"""The fused velocity estimate (IMU tilt, optical flow, commands through filterpy's KalmanFilter)."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import safeteleop_gym
from agents import make_pilot
from safeteleop_gym.vehicle.params import QuadrotorParams
from shields.velocity_estimate import VelocityEstimator, thrust_axis


def _flight(sensors="paper-sim", seconds=40.0, seed=3):
    """A random-pilot flight in ``room`` under the oracle shield (so that the vehicle is rarely
    pressed against a wall, where thrust tilt is no acceleration): frames, applied commands (m/s)
    and true velocities."""
    env = gym.make(safeteleop_gym.ENV_ID, world="room", task="free", sensors=sensors, shield="oracle")
    pilot = make_pilot("random")
    obs, info = env.reset(seed=seed)
    pilot.reset(seed=seed)
    scales = env.unwrapped.action_scales
    out = []
    try:
        for _ in range(int(seconds / env.unwrapped.dt)):
            a = np.asarray(pilot.act(obs, info), dtype=np.float32)
            obs, _, terminated, truncated, info = env.step(a)
            applied = np.asarray(info["shield"]["applied_action"], dtype=np.float64)
            out.append((info["sensors"], scales.command(applied)[:3], info["velocity"].copy()))
            if terminated or truncated:
                break
    finally:
        env.close()
    return out


def _errors(flight, **kw):
    est = VelocityEstimator(QuadrotorParams(), 0.05, **kw)
    fused, commanded, pos_err, cmd_pos_err = [], [], np.zeros(3), np.zeros(3)
    for frame, command, truth in flight:
        v_mean = est.update(frame, command)
        fused.append(np.linalg.norm((est.velocity - truth)[:2]))
        commanded.append(np.linalg.norm((est.command_velocity - truth)[:2]))
        pos_err += (v_mean - truth) * 0.05
        cmd_pos_err += (est.command_velocity - truth) * 0.05
    rms = lambda e: float(np.sqrt(np.mean(np.square(e))))  # noqa: E731
    return (
        rms(fused),
        rms(commanded),
        float(np.linalg.norm(pos_err[:2])),
        float(np.linalg.norm(cmd_pos_err[:2])),
    )


@pytest.fixture(scope="module")
def paper_sim_flight():
    return _flight()


def test_tilt_and_commands_beat_the_command_model(paper_sim_flight):
    fused, commanded, drift, cmd_drift = _errors(paper_sim_flight)
    assert fused < 0.5 * commanded  # the tilt says what the vehicle does, the lag model only guesses
    assert drift < cmd_drift


def test_optical_flow_pins_the_velocity():
    fused, commanded, *_ = _errors(_flight(sensors="multiranger", seconds=20.0))
    assert fused < 0.1 < commanded


def test_thrust_axis_is_the_third_column_of_r():
    from safeteleop_gym.geometry import rotation

    att = (0.1, -0.2, 2.0)
    np.testing.assert_allclose(thrust_axis(att), rotation(*att)[:, 2], atol=1e-12)
    assert thrust_axis((0.0, 0.0, 1.0)) == pytest.approx((0.0, 0.0, 1.0))


def test_bad_parameters_name_the_field():
    with pytest.raises(ValueError, match="sigma_accel"):
        VelocityEstimator(QuadrotorParams(), 0.05, sigma_accel=-1.0)
    with pytest.raises(ValueError, match="dt"):
        VelocityEstimator(QuadrotorParams(), math.nan)
    with pytest.raises(ValueError, match="contact_margin"):
        VelocityEstimator(QuadrotorParams(), 0.05, contact_margin=-0.01)


# A wall across the line of flight 3 m ahead (its face at x = 2.9), the vehicle flying at 1.5 m.
WALL = {
    "bounds": {"min": [-3.0, -6.0, 0.0], "max": [6.0, 6.0, 4.0]},
    "start": {"position": [0.0, 0.0, 1.5], "yaw": 0.0},
    "boxes": [{"center": [3.0, 0.0, 2.0], "half_extents": [0.1, 6.0, 2.0]}],
}


def _pressed(seconds=12.0, speed=2.0):
    """Command ``speed`` m/s straight at WALL for ``seconds`` with no shield: frames, the
    commands (m/s), true velocities and contact flags."""
    env = gym.make(safeteleop_gym.ENV_ID, world=WALL, task="free", sensors="paper-sim", shield="none")
    scales = env.unwrapped.action_scales
    action = np.array([speed / scales.max_speed, 0.0, 0.0, 0.0], dtype=np.float32)
    out = []
    try:
        env.reset(seed=0)
        for _ in range(int(seconds / env.unwrapped.dt)):
            _, _, terminated, truncated, info = env.step(action)
            applied = np.asarray(info["shield"]["applied_action"], dtype=np.float64)
            command = scales.command(applied)[:3]
            out.append((info["sensors"], command, info["velocity"].copy(), bool(info["collision"])))
            assert not (terminated or truncated)
    finally:
        env.close()
    return out


def test_pressed_against_a_wall_integrates_no_phantom_motion():
    """2 m/s commanded into a wall: the vehicle stands pressed at full tilt, the tilt reads as an
    acceleration the wall cancels. The front sonar reads its minimum range; the estimate's
    velocity into that surface is pinned to <= 0 (the contact rule), so no phantom motion."""
    flight = _pressed()
    est = VelocityEstimator(QuadrotorParams(), 0.05)
    pressed, phantom = [], 0.0
    for frame, command, truth, contact in flight:
        v_mean = est.update(frame, command)
        if contact:
            assert abs(truth[0]) < 0.3  # the wall holds the vehicle
            pressed.append(est.velocity[0])
            phantom += v_mean[0] * 0.05
    assert len(pressed) > 150  # about 10 s in contact
    assert np.max(np.abs(pressed)) < 0.05  # m/s
    assert abs(phantom) < 0.1  # m integrated while pressed
    # Without the rule the tilt's g tan(tilt) integrates against drag: metres per second.
    free = VelocityEstimator(QuadrotorParams(), 0.05, contact_margin=None)
    for frame, command, _, _ in flight:
        free.update(frame, command)
    assert free.velocity[0] > 3.0


def test_contact_projection_keeps_the_covariance_consistent():
    """The projection onto d.v = 0 leaves no variance along d and the rest of P symmetric, PSD."""
    flight = _pressed(seconds=8.0)
    est = VelocityEstimator(QuadrotorParams(), 0.05)
    for frame, command, _, _ in flight:
        est.update(frame, command)
    assert flight[-1][3] and est.contacts == 1
    yaw = frame.attitude[2]
    d = np.array([math.cos(yaw), math.sin(yaw), 0.0])  # the front sonar's boresight, heading frame
    P = est.kf.P
    np.testing.assert_allclose(P, P.T, atol=1e-15)
    assert np.all(np.linalg.eigvalsh(P) > -1e-12)
    assert d @ P @ d < 1e-12  # m^2/s^2: nothing left along the surface's normal
    side = np.array([-d[1], d[0], 0.0])
    assert side @ P @ side > 1e-6  # along the wall the filter knows only what it knew
    assert est.velocity @ d <= 1e-12


def test_opposite_sonars_both_touching_keep_the_estimate_finite():
    """Every sideways sonar at its minimum range (a fault, or a gap under twice the minimum range):
    the front's projection leaves no variance along the axis, the back's finds ``d'Pd`` at rounding
    level, and dividing by it blew the estimate up to 1e140 m/s (a fuzz case of the guard, its state
    here to the digit). Nothing is left to project along an axis already pinned."""
    from safeteleop_gym.sensor_frame import SensorFrame
    from safeteleop_gym.sensors.presets import load_sensors

    layout = load_sensors("multiranger")[0]
    est = VelocityEstimator(QuadrotorParams(), 0.05)
    est.kf.x = np.array([1.5405367850904417, -1.7995208456813707, 0.17637626234590514])
    est.kf.P = np.array(
        [
            [0.0007481213800210422, -0.0001463669556537404, 0.0],
            [-0.00014636695565374043, 0.000796468026489115, 0.0],
            [0.0, 0.0, 0.0005349628100587787],
        ]
    )
    n = layout.n
    frame = SensorFrame(
        0.25,
        np.full(n, 0.04),
        np.zeros(n, dtype=np.int8),
        math.nan,
        np.array([0.0, 0.0, 1.69078151492345e-157]),
        np.array([0.82421875, 0.0, 0.0]),
        layout,
    )
    assert est._contact(frame) >= 1
    assert np.all(np.abs(est.kf.x) <= np.abs([1.6, 1.8, 0.18])), est.kf.x  # only components removed
    assert np.all(np.isfinite(est.kf.P))
