"""The observation kernel equals its numpy reference, and the layout stays inside its bounds."""

from __future__ import annotations

import numpy as np
import pytest

from safeteleop_gym.envs import _kernels, _reference
from safeteleop_gym.envs.observation import OBS_NAMES, ObservationLayout
from safeteleop_gym.sensor_frame import SensorFrame
from safeteleop_gym.sensors import load_sensors


def _inputs(rng, n):
    rng_ = np.where(rng.random(n) < 0.3, np.nan, rng.uniform(-1, 7, n))
    status = rng.integers(0, 3, n).astype(np.int8)
    alt = float(rng.choice([np.nan, rng.uniform(-1, 12)]))
    att = rng.uniform(-4, 4, 3)
    vel = np.where(rng.random(3) < 0.3, np.nan, rng.uniform(-30, 30, 3))
    goal = rng.uniform(-150, 150, 3)
    last = rng.uniform(-1, 1, 4)
    return rng_, status, alt, att, vel, goal, last


@pytest.mark.parametrize("seed", range(10))
def test_kernel_equals_reference(seed):
    rng = np.random.default_rng(seed)
    n = 6
    layout = ObservationLayout(load_sensors("paper-sim")[0], 10.0)
    args = _inputs(rng, n)
    max_range = np.full(n, 5.0)
    a = np.empty(layout.size, np.float32)
    b = np.empty(layout.size, np.float32)
    _kernels.build_observation(*args[:2], max_range, *args[2:], layout._low64, layout._high64, a)
    _reference.build_observation(*args[:2], max_range, *args[2:], layout._low64, layout._high64, b)
    np.testing.assert_array_equal(a, b)
    assert np.all(np.isfinite(a)) and layout.space.contains(a)


def test_layout_order_and_frame_encoding():
    sensor_layout = load_sensors("paper-real")[0]
    layout = ObservationLayout(sensor_layout, 1.0)
    assert tuple(layout.slices) == OBS_NAMES and layout.size == 2 * 4 + 14
    frame = SensorFrame(
        t=0.0,
        sonar_range=[1.0, 3.0, np.nan, 2.0],
        sonar_status=[0, 1, 2, 0],
        altitude=np.nan,
        attitude=[0.1, -0.2, 3.0],
        velocity=[np.nan] * 3,
        layout=sensor_layout,
    )
    obs = layout.build(frame, np.array([200.0, -3.0, 0.5]), np.array([0.5, 0, 0, -1]))
    s = layout.slices
    np.testing.assert_allclose(obs[s["sonar_range"]], [1.0, 3.0, 3.0, 2.0])
    np.testing.assert_array_equal(obs[s["sonar_status"]], [0, 1, 2, 0])
    assert obs[s["altitude"]][0] == 0.0 and np.all(obs[s["velocity"]] == 0.0)
    np.testing.assert_allclose(obs[s["goal"]], [100.0, -3.0, 0.5])  # clipped to +-100 m
    np.testing.assert_allclose(obs[s["attitude"]], [0.1, -0.2, 3.0], rtol=1e-6)
