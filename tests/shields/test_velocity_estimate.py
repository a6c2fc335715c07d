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
