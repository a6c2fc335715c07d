"""The numba step kernel and its numpy reference compute the same thing; parameters validate."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from safeteleop_gym.errors import ConfigError
from safeteleop_gym.vehicle import Quadrotor, QuadrotorParams, _kernels, _reference


def _start_state(params: QuadrotorParams) -> np.ndarray:
    quad = Quadrotor(params)
    quad.reset((0.5, -1.0, 2.0), yaw=3.0, velocity=(1.5, -0.5, 0.3))
    return quad._state.copy()


@pytest.mark.parametrize(
    "params",
    # min_rotor_speed stays > 0: at zero thrust w = sqrt(f / k_f) has an infinite slope, and
    # rounding-level thrust differences (1e-16 N) would show as 1e-7 rad/s.
    [QuadrotorParams(controller_hz=1000.0, max_tilt=0.6, min_rotor_speed=50.0), QuadrotorParams()],
    ids=["variant", "defaults"],
)
def test_kernel_matches_reference(params):
    rng = np.random.default_rng(11)
    p = params.packed
    fast = _start_state(params)
    slow = fast.copy()
    # Saturating and reversing commands reach every branch: norm clipping, tilt limit, mixer
    # saturation, yaw set-point clamping, asymmetric motor lag; 0.0333 s is not a whole number
    # of physics steps.
    for i in range(12):
        command = rng.uniform(-1.0, 1.0, 4) * np.array([8.0, 8.0, 3.0, 4.0])
        dt = 0.05 if i % 3 else 0.0333
        n_sub = int(np.ceil(dt * params.physics_hz - 1e-9))
        _kernels.step(fast, command, dt, n_sub, p)
        _reference.step(slow, command, dt, n_sub, p)
        np.testing.assert_allclose(fast, slow, rtol=1e-9, atol=1e-9, err_msg=f"after step {i}")
    assert np.abs(fast[_kernels.S_VEL : _kernels.S_VEL + 3]).max() > 1.0  # it did move


def test_motor_kernel_matches_reference():
    params = QuadrotorParams()
    p = params.packed
    rng = np.random.default_rng(3)
    fast = _start_state(params)
    slow = fast.copy()
    u_hover = params.hover_motor_input
    # Inputs around hover with a spread that rolls, pitches and yaws the body hard, some outside
    # [0, 1] (clipped), and a dt that is not a whole number of physics steps.
    for i in range(40):
        motors = u_hover + rng.uniform(-0.4, 0.4, 4)
        dt = 1.0 / 1200.0 if i % 4 else 0.0031
        n_sub = int(np.ceil(dt * params.physics_hz - 1e-9))
        _kernels.step_motors(fast, motors, dt, n_sub, p)
        _reference.step_motors(slow, motors, dt, n_sub, p)
        np.testing.assert_allclose(fast, slow, rtol=1e-9, atol=1e-9, err_msg=f"after step {i}")
    rates = fast[_kernels.S_RATE : _kernels.S_RATE + 3]
    assert np.abs(rates).max() > 0.1  # the spread did turn the body


def test_clip_command_matches_reference():
    p = QuadrotorParams().packed
    rng = np.random.default_rng(5)
    out = np.empty(4)
    for command in rng.uniform(-10.0, 10.0, size=(50, 4)):
        _kernels.clip_command(command, p, out)
        np.testing.assert_allclose(out, _reference.clip_command(command, p), rtol=1e-15, atol=0)
        assert np.hypot(out[0], out[1]) <= 5.0 + 1e-12


def test_mixer_respects_rotor_limits_and_keeps_roll_pitch():
    params = QuadrotorParams()
    p = params.packed
    w_min, w_max = params.min_rotor_speed, params.max_rotor_speed
    weight = params.mass * params.gravity
    # Feasible wrench: reproduced exactly.
    u = np.array([weight, 0.1, -0.2, 0.01])
    w = _reference.mixer(u, p)
    A = _reference._allocation(p)
    np.testing.assert_allclose(A @ (params.motor_constant * w**2), u, rtol=1e-12)
    # Huge yaw demand: yaw gives way, thrust and roll/pitch are kept.
    u = np.array([weight, 0.1, -0.2, 50.0])
    w = _reference.mixer(u, p)
    got = A @ (params.motor_constant * w**2)
    assert np.all((w >= w_min - 1e-9) & (w <= w_max + 1e-9))
    np.testing.assert_allclose(got[:3], u[:3], rtol=1e-9)
    assert 0.0 < got[3] < u[3]


def test_packed_layout_covers_every_index():
    p = QuadrotorParams(drag_linear=(0.5, 0.5, 0.1)).packed  # every constant then non-zero
    assert p.shape == (_kernels.P_SIZE,) and not p.flags.writeable
    assert np.all(p > 0)  # so every slot of the layout was written


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"mass": -1.0}, "mass"),
        ({"mass": float("nan")}, "mass"),
        ({"mass": "heavy"}, "mass"),
        ({"inertia": (0.1, 0.1)}, "inertia"),
        ({"inertia": (0.1, 0.1, -0.1)}, "inertia"),
        ({"drag_linear": (0.1, -0.1, 0.0)}, "drag_linear"),
        ({"controller_hz": 300.0}, "controller_hz"),
        ({"controller_hz": 2000.0}, "controller_hz"),
        ({"min_rotor_speed": 1200.0}, "min_rotor_speed"),
        ({"mass": 3.0}, "max_rotor_speed"),
        ({"max_tilt": 1.2}, "max_tilt"),
        ({"max_vertical_accel": 10.0}, "max_vertical_accel"),
        ({"max_speed": 0.0}, "max_speed"),
    ],
)
def test_params_validate_and_name_the_field(kwargs, field):
    with pytest.raises(ConfigError, match=field):
        QuadrotorParams(**kwargs)


def test_params_are_frozen_and_replaceable():
    params = QuadrotorParams()
    with pytest.raises(dataclasses.FrozenInstanceError):
        params.mass = 2.0  # type: ignore[misc]
    heavier = dataclasses.replace(params, mass=1.2)
    assert heavier.packed[_kernels.P_MASS] == 1.2
    assert params == QuadrotorParams() and hash(params) == hash(QuadrotorParams())


def test_stand_kernel_matches_reference():
    params = QuadrotorParams()
    p = params.packed
    for rotor_speed, height in ((300.0, 2.5), (1000.0, 2.5), (300.0, 1.0)):  # idle, lifting, above the floor
        fast = _start_state(params)
        fast[_kernels.S_QUAT : _kernels.S_QUAT + 4] = (0.9, 0.1, -0.2, 0.3) / np.linalg.norm(
            (0.9, 0.1, -0.2, 0.3)
        )
        fast[_kernels.S_ROTOR : _kernels.S_ROTOR + 4] = rotor_speed
        slow = fast.copy()
        assert _kernels.stand(fast, height, p) == _reference.stand(slow, height, p)
        np.testing.assert_allclose(fast, slow, rtol=1e-12, atol=1e-12)
