"""make_shield and ShieldWrapper: names, parameters, the info contract, faults, truth, rendering."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import safeteleop_gym
import shields
from safeteleop_gym.errors import ConfigError
from safeteleop_gym.occupancy_grid import CLASS_LETTERS
from safeteleop_gym.sensors.presets import load_sensors
from safeteleop_gym.shield_info import CONTRACT_KEYS
from safeteleop_gym.shield_info import THREAT_LEVELS as LEVELS
from safeteleop_gym.worlds import load_world
from shields.base import Decision

LAYOUT = load_sensors("paper-sim")[0]
CONTRACT = CONTRACT_KEYS


def make_env(shield, nonfinite_action="raise", **kwargs):
    return gym.make(
        safeteleop_gym.ENV_ID,
        world="paper-wall",
        task="free",
        shield=shield,
        shield_kwargs=kwargs or None,
        nonfinite_action=nonfinite_action,
    )


def wrapper_of(env) -> shields.ShieldWrapper:
    while not isinstance(env, shields.ShieldWrapper):
        env = env.env
    return env


# --------------------------------------------------------------------------- make_shield


def test_shield_names():
    assert set(shields.shield_names()) >= {"none", "reactive", "fastslam", "fastslam-guard", "oracle", "px4"}


def test_unknown_name_lists_the_names():
    with pytest.raises(ConfigError, match="^shield: unknown shield 'magic'") as e:
        shields.make_shield("magic", LAYOUT)
    assert all(name in str(e.value) for name in shields.shield_names())


def test_unknown_or_bad_parameter_names_it():
    with pytest.raises(ConfigError, match="cp_dist"):
        shields.make_shield("reactive", LAYOUT, cp_dist=1.0)
    with pytest.raises(ConfigError, match="margin"):
        shields.make_shield("fastslam", LAYOUT, margin=-0.1)
    with pytest.raises(ConfigError, match="no_such"):
        shields.make_shield("fastslam", LAYOUT, no_such=1)
    with pytest.raises(ConfigError, match="world"):
        shields.make_shield("oracle", LAYOUT)
    with pytest.raises(ConfigError, match="bin_deg"):
        shields.make_shield("px4", LAYOUT, bin_deg=7.0)


def test_every_shield_takes_the_action_scales():
    world = load_world("paper-wall")
    for name in shields.shield_names():
        extra = {"world": world} if name == "oracle" else {}
        s = shields.make_shield(
            name, LAYOUT, max_speed=3.0, max_vertical_speed=1.0, max_yaw_rate=1.0, dt=0.1, **extra
        )
        assert isinstance(s, shields.Shield)
        assert s.config.max_speed == 3.0 and s.dt == 0.1


# --------------------------------------------------------------------------- the wrapper


@pytest.mark.parametrize("name", ["none", "reactive", "fastslam", "oracle", "px4"])
def test_info_shield_on_reset_and_every_step(name):
    env = shields.ShieldWrapper(
        gym.make(safeteleop_gym.ENV_ID, world="paper-wall", task="free"),
        shield=name,
        **({"seed": 0} if name == "fastslam" else {}),
    )
    try:
        _, info = env.reset(seed=0)
        assert set(CONTRACT) <= set(info["shield"])
        for k in range(30):
            action = np.array([1.0, 0.2, 0.0, 0.1 * (k % 3)], dtype=np.float32)
            obs, _, _, _, info = env.step(action)
            s = info["shield"]
            assert set(CONTRACT) <= set(s) and "fault" in s
            assert s["level"] in LEVELS and s["cell"] in CLASS_LETTERS.values()
            assert isinstance(s["overridden"], bool) and isinstance(s["active_perception"], bool)
            assert s["ttc"] >= 0 and s["distance"] >= 0
            np.testing.assert_array_equal(s["pilot_action"], action)
            applied = s["applied_action"]
            assert applied.dtype == np.float32 and np.all(np.abs(applied) <= 1)
            # What the env flew is what the shield applied (the observation's last action).
            np.testing.assert_allclose(obs[env.unwrapped.obs_layout["last_action"]], applied, atol=1e-6)
            assert s["overridden"] == (not np.array_equal(applied, action))
    finally:
        env.close()


def test_gym_make_wraps_by_name_and_passes_the_env_scales():
    env = gym.make(safeteleop_gym.ENV_ID, world="paper-wall", task="free", max_speed=3.0, shield="reactive")
    try:
        w = wrapper_of(env)
        assert w.shield.config.max_speed == 3.0
        assert w.shield.dt == env.unwrapped.dt
        assert w.shield.config.max_yaw_rate == pytest.approx(env.unwrapped.backend.command_limits[2])
    finally:
        env.close()


def test_non_finite_pilot_action_reaches_the_vehicle_as_hover_when_asked():
    env = make_env("fastslam", nonfinite_action="hover", seed=0)
    try:
        env.reset(seed=0)
        for _ in range(20):
            env.step([1.0, 0.0, 0.0, 0.0])
        obs, _, _, _, info = env.step([math.nan, 0.0, math.inf, 0.0])
        s = info["shield"]
        assert s["fault"] is not None and "pilot_action" in s["fault"] and s["overridden"]
        assert np.all(np.isfinite(s["applied_action"]))
        assert np.all(s["applied_action"][:3] == 0) or s["level"] == "evasive"
        assert np.isnan(s["pilot_action"][0])  # the record keeps what the pilot sent
    finally:
        env.close()


def test_a_shield_instance_passes_through_as_is():
    class Halve:
        name = "halve"

        def reset(self, frame):
            self.frames = [frame]

        def step(self, frame, pilot_action):
            self.frames.append(frame)
            a = np.asarray(pilot_action, dtype=np.float32) * 0.5
            return Decision(
                level="slow",
                overridden=True,
                pilot_action=np.asarray(pilot_action, float),
                applied_action=a,
                shield=self.name,
            )

    mine = Halve()
    env = gym.make(safeteleop_gym.ENV_ID, world="paper-wall", task="free", shield=mine)
    try:
        w = wrapper_of(env)
        assert w.shield is mine
        _, info0 = env.reset(seed=0)
        _, _, _, _, info = env.step([1.0, 0.0, 0.0, 0.0])
        assert info["shield"]["level"] == "slow" and info["shield"]["applied_action"][0] == 0.5
        assert mine.frames[0] is info0["sensors"] and mine.frames[1] is info0["sensors"]  # the latest frame
    finally:
        env.close()


def test_non_finite_output_of_a_user_shield_never_reaches_the_vehicle():
    class Broken:
        name = "broken"

        def reset(self, frame):
            pass

        def step(self, frame, pilot_action):
            return Decision(applied_action=np.full(4, np.nan, dtype=np.float32))

    env = shields.ShieldWrapper(
        gym.make(safeteleop_gym.ENV_ID, world="paper-wall", task="free"), shield=Broken()
    )
    try:
        env.reset(seed=0)
        obs, *_ = env.step([1.0, 0.0, 0.0, 0.0])  # the env itself refuses NaN; it got hover
        assert np.all(obs[env.unwrapped.obs_layout["last_action"]] == 0)
    finally:
        env.close()


def test_wrapper_validates_up_front():
    base = gym.make(safeteleop_gym.ENV_ID, world="paper-wall", task="free")
    try:
        with pytest.raises(TypeError, match="env"):
            shields.ShieldWrapper("not an env")
        with pytest.raises(TypeError, match="shield"):
            shields.ShieldWrapper(base, shield=42)
        with pytest.raises(ConfigError, match="shield"):
            shields.ShieldWrapper(base, shield="magic")
        with pytest.raises(ConfigError, match="margin"):
            shields.ShieldWrapper(base, shield=shields.make_shield("reactive", LAYOUT), margin=0.1)
        w = shields.ShieldWrapper(base, shield="reactive")
        with pytest.raises(gym.error.ResetNeeded):
            w.step([0, 0, 0, 0])
    finally:
        base.close()


def test_oracle_gets_ground_truth_and_the_world():
    env = make_env("oracle")
    try:
        _, info = env.reset(seed=0)
        w = wrapper_of(env)
        for _ in range(10):
            before = info["position"]
            _, _, _, _, info = env.step([1.0, 0.0, 0.0, 0.0])
            # It decided from the true state at the start of the step, and now holds the new one.
            np.testing.assert_allclose(info["shield"]["position"], before)
            np.testing.assert_allclose(w.shield.truth.position, info["position"])
        assert w.shield.world.key == env.unwrapped.world.key
    finally:
        env.close()


def test_same_seed_same_decisions():
    def run(shield_seed=3):
        env = make_env("fastslam", seed=shield_seed)
        try:
            env.reset(seed=5)
            out = []
            for k in range(60):
                _, _, _, _, info = env.step([1.0, 0.3 * math.sin(k / 5), 0.0, 0.0])
                out.append(info["shield"]["applied_action"].copy())
            return np.array(out)
        finally:
            env.close()

    first = run()
    np.testing.assert_array_equal(first, run())
    # The shield's own seed still matters when the env is seeded (both feed the filter).
    assert not np.array_equal(first, run(shield_seed=4))


def test_render_is_the_env_camera_and_the_live_view_its_own_call():
    env = gym.make(
        safeteleop_gym.ENV_ID,
        world="paper-wall",
        task="free",
        shield="fastslam",
        shield_kwargs={"seed": 0},
        render_mode="rgb_array",
    )
    try:
        env.reset(seed=0)
        for _ in range(10):
            env.step([1.0, 0.0, 0.0, 0.0])
        np.testing.assert_array_equal(env.render(), env.unwrapped.render())
        view = env.get_wrapper_attr("live_view")()
        assert view.shape == (480, 480, 3) and view.dtype == np.uint8
        assert wrapper_of(env).live_view(size=200).shape == (200, 200, 3)
    finally:
        env.close()
    env = make_env("reactive")
    try:
        env.reset(seed=0)
        assert env.render() is None  # no render mode, like the env
    finally:
        env.close()
