"""One API whatever the shield: errors, ``info["shield"]``, ``render()`` and the live view alike for all."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import safeteleop_gym
import shields
from safeteleop_gym.errors import ActionError, ConfigError
from safeteleop_gym.shield_info import CONTRACT_KEYS

EVERY = (None, *shields.shield_names())
BAD = ([math.nan, 0.0, 0.0, 0.0], [0.0, math.inf, 0.0, 0.0], [0.0, 0.0, -math.inf, math.nan])


def make(shield, **kw):
    return gym.make(safeteleop_gym.ENV_ID, world="paper-wall", task="free", shield=shield, **kw)


@pytest.mark.parametrize("shield", EVERY)
def test_a_non_finite_action_raises_with_every_shield(shield):
    env = make(shield)
    try:
        _, info = env.reset(seed=0)
        env.step([0.5, 0.0, 0.0, 0.0])
        before = env.unwrapped.backend.ground_truth().position.copy()
        for action in BAD:
            with pytest.raises(ActionError, match=r"^action: must be finite"):
                env.step(action)
        np.testing.assert_array_equal(env.unwrapped.backend.ground_truth().position, before)  # no step taken
        with pytest.raises(ActionError, match=r"^action: expected shape \(4,\)"):
            env.step([0.0, 0.0])
    finally:
        env.close()


@pytest.mark.parametrize("shield", EVERY)
def test_hover_on_bad_input_only_when_asked(shield):
    env = make(shield, nonfinite_action="hover")
    try:
        env.reset(seed=0)
        for _ in range(5):
            env.step([0.2, 0.0, 0.0, 0.0])
        obs, _, _, _, info = env.step(BAD[0])
        s = info["shield"]
        assert s["overridden"] and "non-finite vx" in s["fault"] and s["level"] in ("stop", "evasive")
        assert np.all(np.isfinite(s["applied_action"])) and np.isnan(s["pilot_action"][0])
        if s["level"] == "stop":
            np.testing.assert_array_equal(obs[env.unwrapped.obs_layout["last_action"]][:3], 0.0)
    finally:
        env.close()
    with pytest.raises(ConfigError, match="^nonfinite_action: must be 'raise' or 'hover'"):
        make(shield, nonfinite_action="ignore")


@pytest.mark.parametrize("shield", [None, "none"])
def test_info_shield_is_there_without_a_shield(shield):
    env = make(shield)
    try:
        _, info = env.reset(seed=0)
        assert set(CONTRACT_KEYS) <= set(info["shield"]) and info["shield"]["shield"] == "none"
        for k in range(5):
            action = np.array([2.0 if k % 2 else 0.3, -0.2, 0.1, 0.0], dtype=np.float32)
            _, _, _, _, info = env.step(action)
            s = info["shield"]
            assert s["level"] == "none" and not s["overridden"] and s["fault"] is None  # none decides "pass"
            np.testing.assert_array_equal(s["pilot_action"], action)
            np.testing.assert_array_equal(s["applied_action"], np.clip(action, -1, 1))
    finally:
        env.close()
    with pytest.raises(ConfigError, match="^margin: not a parameter of the 'none' shield"):
        make(shield, shield_kwargs={"margin": 1.0})


def test_render_is_the_same_camera_for_every_shield():
    images = {}
    for shield in EVERY:
        env = make(shield, render_mode="rgb_array")
        try:
            env.reset(seed=0)
            images[shield] = env.render()
            view = env.get_wrapper_attr("live_view")(size=160)  # the map view: its own call
            assert view.shape == (160, 160, 3) and view.dtype == np.uint8
        finally:
            env.close()
    reference = images[None]
    assert reference.ndim == 3 and reference.shape[2] == 3 and reference.dtype == np.uint8
    for shield, image in images.items():
        np.testing.assert_array_equal(image, reference, err_msg=f"shield {shield}")
    env = make("fastslam")
    try:
        env.reset(seed=0)
        assert env.render() is None  # no render mode: nothing, as the env
    finally:
        env.close()


def test_decision_of_builds_the_same_frozen_decision_as_its_constructor():
    import dataclasses

    from shields.base import Decision

    values = {f.name: f"value of {f.name}" for f in dataclasses.fields(Decision)}
    made = Decision.of(**values)
    assert type(made) is Decision and made.__dict__ == Decision(**values).__dict__
    with pytest.raises(dataclasses.FrozenInstanceError):
        made.level = "stop"
    assert dataclasses.replace(made, level="stop").level == "stop"
    del values["yaw_error"]
    with pytest.raises(TypeError, match=r"^Decision.of: missing \['yaw_error'\], unknown \[\]"):
        Decision.of(**values)
    with pytest.raises(TypeError, match=r"unknown \['speed'\]"):
        Decision.of(**values, yaw_error=0.0, speed=1.0)
