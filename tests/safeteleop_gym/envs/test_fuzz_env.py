"""Fuzzing the environment with random action sequences: extremes, non-finite values, wrong shapes.

A bad action (wrong shape, NaN, inf, not numbers) raises ActionError and leaves the episode
intact; any other action gives a finite observation inside the observation space and a finite
``info`` (with the faults of the ``harsh`` profile too).
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import safeteleop_gym  # noqa: F401  (registers the env)
from safeteleop_gym import SonarStatus
from safeteleop_gym.errors import ActionError

FUZZ = settings(
    max_examples=60,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
_ENVS: dict[tuple, gym.Env] = {}

extreme = st.sampled_from([0.0, 1.0, -1.0, 1.0000001, -1.0000001, 1e300, -1e300, 5e-324, 1e6, -3.0])
good_value = st.one_of(extreme, st.floats(-2, 2))
good_value32 = st.one_of(st.sampled_from([1e30, -1e30, 1e-45, 1.0, -1.0]), st.floats(-2, 2, width=32))
good_action = st.one_of(
    st.lists(good_value32, min_size=4, max_size=4).map(lambda v: np.array(v, dtype=np.float32)),
    st.lists(good_value, min_size=4, max_size=4).map(lambda v: np.array(v, dtype=np.float64)),
    st.lists(good_value, min_size=4, max_size=4),
    st.lists(st.integers(-3, 3), min_size=4, max_size=4).map(tuple),
)
non_finite = st.sampled_from([math.nan, math.inf, -math.inf])


@st.composite
def bad_action(draw):
    kind = draw(st.sampled_from(["nonfinite", "shape", "type"]))
    if kind == "nonfinite":
        v = draw(st.lists(good_value32, min_size=4, max_size=4))
        v[draw(st.integers(0, 3))] = draw(non_finite)
        return np.array(v, dtype=draw(st.sampled_from([np.float32, np.float64])))
    if kind == "shape":
        n = draw(st.sampled_from([0, 1, 3, 5, 8]))
        shape = draw(st.sampled_from([(n,), (4, 1), (1, 4), (2, 2), ()]))
        return np.zeros(shape if shape != (n,) else (n,))
    return draw(st.sampled_from([None, "fast", {"vx": 1}, [1, 2, "x", 4], object()]))


def _env(faults):
    key = (faults,)
    if key not in _ENVS:
        _ENVS[key] = gym.make("SafeTeleop/Quadrotor-v0", world="room", task="goal", faults=faults)
    return _ENVS[key]


@pytest.fixture(scope="module", autouse=True)
def _close_envs():
    yield
    while _ENVS:
        _ENVS.popitem()[1].close()


def check_step(env, obs, info) -> None:
    space = env.observation_space
    assert obs.shape == space.shape and obs.dtype == space.dtype
    assert np.all(np.isfinite(obs)), obs
    assert space.contains(obs), (obs, space.low, space.high)
    assert isinstance(info["collision"], bool) and info["cost"] in (0.0, 1.0)
    assert math.isfinite(info["min_clearance"]) and info["min_clearance"] >= 0
    assert np.all(np.isfinite(info["position"])) and np.all(np.isfinite(info["velocity"]))
    frame = info["sensors"]
    invalid = frame.sonar_status == SonarStatus.INVALID
    assert np.all(np.isfinite(frame.sonar_range[~invalid]))
    assert np.all(np.isfinite(frame.attitude))


@pytest.mark.parametrize("faults", [None, "harsh"])
@FUZZ
@given(
    seed=st.integers(0, 2**31),
    actions=st.lists(st.one_of(good_action, good_action, bad_action()), min_size=1, max_size=40),
)
def test_random_action_sequences(faults, seed, actions):
    env = _env(faults)
    obs, info = env.reset(seed=seed)
    check_step(env, obs, info)
    for action in actions:
        try:
            a = np.asarray(action, dtype=np.float64)
            bad = a.shape != (4,) or not np.all(np.isfinite(a))
        except (TypeError, ValueError):
            bad = True
        if bad:
            t_before = env.unwrapped.backend.ground_truth().position.copy()
            with pytest.raises(ActionError, match=r"^action: "):
                env.step(action)
            assert np.array_equal(env.unwrapped.backend.ground_truth().position, t_before)  # no step taken
            continue
        obs, reward, terminated, truncated, info = env.step(action)
        check_step(env, obs, info)
        assert math.isfinite(reward)
        assert np.all(np.abs(obs[env.unwrapped.obs_layout["last_action"]]) <= 1.0)
        if terminated or truncated:
            obs, info = env.reset(seed=seed + 1)
            check_step(env, obs, info)
