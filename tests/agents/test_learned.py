"""Learned pilots: loading SB3 models, deterministic and seeded actions, observation-size checks, and
the models shipped in the package."""

from __future__ import annotations

import importlib.resources

import gymnasium as gym
import numpy as np
import pytest
import torch

from agents import Pilot, make_pilot
from agents.learned import LearnedPilot, SymlogFeatures, load_pilot, symlog
from agents.registry import pilot_spec
from safeteleop_gym.errors import ConfigError

SHIPPED = ("reckless-ppo", "adversarial-ppo")
MAX_MODEL_BYTES = 5 * 1024 * 1024


class BoxEnv(gym.Env):
    """An environment with the env's spaces and nothing else (for building an untrained model)."""

    def __init__(self, n: int = 26) -> None:
        self.observation_space = gym.spaces.Box(-100.0, 100.0, (n,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (4,), np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return np.zeros(self.observation_space.shape, np.float32), {}

    def step(self, action):
        return np.zeros(self.observation_space.shape, np.float32), 0.0, True, False, {}


@pytest.fixture(scope="module")
def model_file(tmp_path_factory):
    """An untrained PPO with the training set-up (symlog features), saved as 'tiny-ppo.zip'."""
    from stable_baselines3 import PPO

    model = PPO(
        "MlpPolicy",
        BoxEnv(),
        n_steps=32,
        batch_size=32,
        seed=3,
        device="cpu",
        policy_kwargs={"net_arch": [16], "features_extractor_class": SymlogFeatures, "log_std_init": -0.5},
    )
    path = tmp_path_factory.mktemp("model") / "tiny-ppo.zip"
    model.save(path)
    return path


def observations(n: int = 20, size: int = 26, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).normal(0, 5, (n, size)).astype(np.float32)


def test_symlog_features_match_the_numpy_formula():
    x = np.array([[-30.0, -1.0, -1e-3, 0.0, 1e-3, 0.5, 5.0, 100.0]], np.float32)
    extractor = SymlogFeatures(gym.spaces.Box(-100, 100, (8,), np.float32))
    got = extractor(torch.as_tensor(x)).numpy()
    np.testing.assert_allclose(got, symlog(x), rtol=1e-6)
    np.testing.assert_allclose(symlog([np.e - 1, -(np.e - 1)]), [1.0, -1.0])
    with pytest.raises(ConfigError, match="observation_space: must be flat"):
        SymlogFeatures(gym.spaces.Box(0, 1, (2, 3), np.float32))


def test_loaded_pilot_acts_within_bounds_and_is_named_after_its_file(model_file):
    pilot = load_pilot(model_file)
    assert isinstance(pilot, Pilot) and pilot.name == "tiny-ppo" and pilot.obs_size == 26
    pilot.reset(seed=0)
    for obs in observations(50):
        a = pilot.act(obs * 20, {})  # far outside the training range: still a valid command
        assert a.dtype == np.float32 and a.shape == (4,)
        assert np.all(np.isfinite(a)) and np.all(np.abs(a) <= 1.0)


def test_deterministic_actions_are_the_policy_mean_whatever_the_seed(model_file):
    from stable_baselines3 import PPO

    obs = observations()
    a = load_pilot(model_file, seed=1)
    b = load_pilot(model_file, seed=2)
    got_a, got_b = np.array([a.act(o, {}) for o in obs]), np.array([b.act(o, {}) for o in obs])
    np.testing.assert_array_equal(got_a, got_b)
    # The same as SB3's own deterministic predict.
    model = PPO.load(model_file, device="cpu")
    expected = np.array([model.predict(o, deterministic=True)[0] for o in obs])
    np.testing.assert_allclose(got_a, expected, atol=1e-6)


def test_stochastic_actions_repeat_with_the_seed_and_differ_without(model_file):
    obs = observations()
    pilot = load_pilot(model_file, deterministic=False)

    def roll(seed):
        pilot.reset(seed=seed)
        return np.array([pilot.act(o, {}) for o in obs])

    first, again, other = roll(5), roll(5), roll(6)
    np.testing.assert_array_equal(first, again)
    assert not np.allclose(first, other)
    mean = np.array([load_pilot(model_file).act(o, {}) for o in obs])
    assert not np.allclose(first, mean)


def test_the_default_mode_is_saved_with_the_model(model_file, tmp_path):
    from stable_baselines3 import PPO

    from agents.learned import MODE_ATTRIBUTE

    assert load_pilot(model_file).deterministic  # saved without the attribute: the mean
    model = PPO.load(model_file, device="cpu")
    setattr(model, MODE_ATTRIBUTE, False)
    model.save(tmp_path / "sampling.zip", include=[MODE_ATTRIBUTE])
    assert not load_pilot(tmp_path / "sampling.zip").deterministic
    assert load_pilot(tmp_path / "sampling.zip", deterministic=True).deterministic


def test_observation_size_is_checked(model_file):
    pilot = load_pilot(model_file)
    with pytest.raises(ConfigError, match=r"obs: tiny-ppo expects an observation of size 26.*got 22"):
        pilot.act(np.zeros(22, np.float32), {})
    with pytest.raises(ConfigError, match=r"observation_space: .*\(26,\).*\(22,\)"):
        pilot.check_observation_space(BoxEnv(22).observation_space)
    pilot.check_observation_space(BoxEnv(26).observation_space)


def test_bad_files_and_arguments_are_named(tmp_path, model_file):
    with pytest.raises(ConfigError, match="model_path: no model file"):
        load_pilot(tmp_path / "missing.zip")
    junk = tmp_path / "junk.zip"
    junk.write_bytes(b"not a zip")
    with pytest.raises(ConfigError, match="model_path: .*junk.zip is not a loadable PPO model"):
        load_pilot(junk)
    with pytest.raises(ConfigError, match="algorithm: must be one of"):
        load_pilot(model_file, algorithm="dqn")
    with pytest.raises(ConfigError, match="deterministic"):
        load_pilot(model_file, deterministic="yes")
    with pytest.raises(ConfigError, match=r"unknown argument.*'speed'"):
        make_pilot("reckless-ppo", model_path=model_file, speed=2)


def test_make_pilot_takes_another_model_path(model_file):
    pilot = make_pilot("reckless-ppo", model_path=model_file, seed=0)
    assert isinstance(pilot, LearnedPilot) and pilot.name == "tiny-ppo"


# --- the shipped models --------------------------------------------------------------------------


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_model_is_package_data_and_small(name):
    resource = importlib.resources.files("agents") / "models" / f"{name}.zip"
    assert resource.is_file(), f"{name}.zip is not in the installed package"
    assert pilot_spec(name).model_path().is_file()
    assert len(resource.read_bytes()) <= MAX_MODEL_BYTES
    card = importlib.resources.files("agents") / "models" / f"{name}.md"
    text = card.read_text()
    for needed in ("safeteleop train", "seed", "training time", "Evaluation", "learning curve"):
        assert needed in text, f"{name}.md lacks {needed!r}"


def test_shipped_modes_and_seeded_sampling():
    assert make_pilot("reckless-ppo").deterministic
    adversary = make_pilot("adversarial-ppo")
    assert not adversary.deterministic  # it acts as it was trained: sampling, from its own seed
    obs = observations(30)

    def roll(seed):
        adversary.reset(seed=seed)
        return np.array([adversary.act(o, {}) for o in obs])

    np.testing.assert_array_equal(roll(11), roll(11))
    assert not np.allclose(roll(11), roll(12))


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_model_flies_the_env_with_no_training(name):
    import safeteleop_gym  # noqa: F401

    env = gym.make("SafeTeleop/Quadrotor-v0", world="clutter")
    try:
        pilot = make_pilot(name, seed=0)
        pilot.check_observation_space(env.observation_space)
        obs, info = env.reset(seed=0)
        pilot.reset(seed=0)
        actions = []
        for _ in range(40):
            actions.append(pilot.act(obs, info))
            obs, _r, terminated, truncated, info = env.step(actions[-1])
            if terminated or truncated:
                break
        actions = np.array(actions)
        assert np.all(np.isfinite(actions)) and np.all(np.abs(actions) <= 1.0)
        assert np.abs(actions).max() > 0.1  # the policy commands motion, not a constant zero
    finally:
        env.close()


def test_a_pilot_trained_on_one_sensor_preset_refuses_another():
    import safeteleop_gym  # noqa: F401

    env = gym.make("SafeTeleop/Quadrotor-v0", world="clutter", sensors="paper-real")
    try:
        pilot = make_pilot("reckless-ppo")
        with pytest.raises(ConfigError, match="observation_space: reckless-ppo was trained on"):
            pilot.check_observation_space(env.observation_space)
        obs, info = env.reset(seed=0)
        with pytest.raises(ConfigError, match="obs: reckless-ppo expects an observation of size 26"):
            pilot.act(obs, info)
    finally:
        env.close()
