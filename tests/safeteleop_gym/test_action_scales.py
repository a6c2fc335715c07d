import math

import gymnasium as gym
import numpy as np
import pytest

import safeteleop_gym
from safeteleop_gym.action_scales import DEFAULT_SCALES, ActionScales, float32_rounded
from safeteleop_gym.errors import ActionError, ConfigError


def test_the_env_owns_the_scales_and_sends_exactly_their_command():
    env = gym.make(safeteleop_gym.ENV_ID, world="room", max_speed=3.0)
    try:
        base = env.unwrapped
        scales = base.action_scales
        _, vertical, yaw_rate = base.backend.command_limits
        assert (scales.max_speed, scales.max_vertical_speed, scales.max_yaw_rate) == (3.0, vertical, yaw_rate)
        env.reset(seed=0)
        sent = []
        send = base.backend.send_command
        base.backend.send_command = lambda c: (sent.append(np.array(c)), send(c))
        env.step([2.0, -0.5, 0.5, -1.0])  # clipped into the box first
        np.testing.assert_array_equal(sent[0], np.array([1.0, -0.5, 0.5, -1.0]) * scales.vector)
    finally:
        env.close()


def test_flown_clips_the_horizontal_norm_as_the_vehicle_does():
    s = ActionScales(5.0, 2.0, 1.0)
    v = s.flown([1.0, 1.0, -3.0, 0.5])
    assert math.hypot(v[0], v[1]) == pytest.approx(5.0) and v[0] == pytest.approx(v[1])
    np.testing.assert_allclose(v[2:], [-2.0, 0.5])
    assert s.action(*v) == pytest.approx([math.sqrt(0.5), math.sqrt(0.5), -1.0, 0.5], abs=1e-7)


def test_a_pilot_command_reads_faults_and_shapes():
    cmd = DEFAULT_SCALES.pilot([math.nan, 0.0, 0.0, math.inf])
    assert cmd.clipped == [0.0] * 4 and "vx, yaw_rate" in cmd.fault
    with pytest.raises(ActionError, match="shape"):
        DEFAULT_SCALES.pilot([1.0, 2.0])


def test_velocity_action_keeps_the_direction():
    a = ActionScales(5.0, 2.0, 1.0).velocity_action([10.0, 0.0, 2.0])
    np.testing.assert_allclose(a, [1.0, 0.0, 0.5, 0.0])


@pytest.mark.parametrize("field", ["max_speed", "max_vertical_speed", "max_yaw_rate"])
def test_bad_scales_are_config_errors(field):
    with pytest.raises(ConfigError, match=f"^{field}: must be a positive number"):
        ActionScales(**{field: 0.0})


def test_float32_rounded_is_numpys_float32_bit_for_bit():
    rng = np.random.default_rng(3)
    values = np.concatenate(
        [rng.uniform(-1.0, 1.0, 20_000), rng.uniform(-1.0, 1.0, 2_000) * 1e-41, [0.0, -0.0, 1.0, -1.0, 1 / 3]]
    ).tolist()
    got = np.array(float32_rounded(values))
    want = np.array(values, dtype=np.float32).astype(np.float64)
    assert got.tobytes() == want.tobytes()  # signs of zero and subnormals included
    assert not np.array_equal(got, values)  # the rounding happened
