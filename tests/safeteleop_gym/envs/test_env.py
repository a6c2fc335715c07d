"""The Gymnasium environment: API checkers, determinism, flight behaviour, tasks, bad input."""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest

import safeteleop_gym
from safeteleop_gym import SensorFrame
from safeteleop_gym.envs.observation import OBS_NAMES
from safeteleop_gym.errors import ActionError, ConfigError

ENV_ID = "SafeTeleop/Quadrotor-v0"
INFO_KEYS = {
    "shield",  # the none shield's: gym.make gives every env one
    "collision",
    "success",
    "cost",
    "min_clearance",
    "position",
    "sensors",
    "velocity",
    "goal",
    "t",
    "out_of_bounds",
    "progress",
    "link_lost",
}


@pytest.fixture
def make():
    made = []

    def _make(**kwargs):
        env = gym.make(ENV_ID, **kwargs)
        made.append(env)
        return env

    yield _make
    for env in made:
        env.close()


def straight(env, action, steps):
    """Step a constant action; returns the infos."""
    infos = []
    for _ in range(steps):
        _, _, terminated, truncated, info = env.step(np.asarray(action, dtype=np.float32))
        infos.append(info)
        if terminated or truncated:
            break
    return infos


# --- API checkers --------------------------------------------------------------------------------


def test_gymnasium_check_env_passes_without_warnings(make):
    from gymnasium.utils.env_checker import check_env

    env = make(world="room")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, skip_render_check=True)  # render: see test_rgb_array_render


def test_stable_baselines3_check_env_passes_without_warnings(make):
    from stable_baselines3.common.env_checker import check_env

    env = make(world="room")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, warn=True)


def test_make_vec_async_runs_two_envs():
    envs = gym.make_vec(ENV_ID, num_envs=2, vectorization_mode="async", world="room", task="free")
    try:
        obs, info = envs.reset(seed=3)
        assert obs.shape == (2, 26) and obs.dtype == np.float32
        for _ in range(5):
            obs, reward, terminated, truncated, info = envs.step(envs.action_space.sample())
        assert obs.shape == (2, 26) and info["position"].shape == (2, 3)
        assert np.all(np.isfinite(obs))
    finally:
        envs.close()


def test_spaces_and_layout(make):
    env = make(world="room")
    layout = env.unwrapped.obs_layout
    assert tuple(layout) == OBS_NAMES
    sizes = {name: s.stop - s.start for name, s in layout.items()}
    assert sizes == {
        "sonar_range": 6,
        "sonar_status": 6,
        "altitude": 1,
        "attitude": 3,
        "velocity": 3,
        "goal": 3,
        "last_action": 4,
    }
    space = env.observation_space
    assert space.dtype == np.float32 and space.shape == (26,) and np.all(np.isfinite(space.low))
    assert env.action_space == gym.spaces.Box(-1.0, 1.0, (4,), np.float32)
    obs, info = env.reset(seed=0)
    assert obs in space and set(info) == INFO_KEYS
    np.testing.assert_allclose(obs[layout["goal"]], info["goal"] - info["position"], atol=1e-5)
    assert isinstance(info["sensors"], SensorFrame)
    obs, _, _, _, info = env.step(np.zeros(4, np.float32))
    assert obs in space and set(info) == INFO_KEYS and info["t"] == pytest.approx(0.05)


def test_observation_encodes_the_sensor_frame(make):
    env = make(world="room", sensors="paper-real")  # dropouts: INVALID readings show up
    layout = env.unwrapped.obs_layout
    env.reset(seed=0)
    seen_invalid = False
    for _ in range(100):
        obs, *_, info = env.step(env.action_space.sample() * 0.3)
        frame = info["sensors"]
        valid = frame.sonar_status == 0
        ranges = obs[layout["sonar_range"]]
        np.testing.assert_allclose(ranges[valid], frame.sonar_range[valid], rtol=1e-6)
        np.testing.assert_allclose(ranges[~valid], frame.layout.max_range[~valid])
        np.testing.assert_array_equal(obs[layout["sonar_status"]], frame.sonar_status)
        assert obs[layout["altitude"]][0] == 0.0 and np.all(obs[layout["velocity"]] == 0.0)  # no such sensors
        seen_invalid |= bool(np.any(frame.sonar_status == 2))
        if info["collision"]:
            break
    assert seen_invalid


# --- determinism ---------------------------------------------------------------------------------


def _trajectory(env, seed, steps=200):
    obs, info = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    out_obs, out_pos = [obs], [info["position"]]
    for _ in range(steps):
        obs, _, terminated, truncated, info = env.step(rng.uniform(-1, 1, 4).astype(np.float32))
        out_obs.append(obs)
        out_pos.append(info["position"])
        if terminated or truncated:
            obs, info = env.reset()
    return np.array(out_obs), np.array(out_pos)


def test_same_seed_gives_bit_identical_trajectories(make):
    a, b = make(world="clutter", task="free"), make(world="clutter", task="free")
    oa, pa = _trajectory(a, 11)
    ob, pb = _trajectory(b, 11)
    np.testing.assert_array_equal(oa, ob)
    np.testing.assert_array_equal(pa, pb)
    oc, _ = _trajectory(a, 12, steps=5)
    assert not np.array_equal(oa[:6], oc)


def test_different_seeds_give_different_clutter(make):
    env = make(world="clutter")
    keys = []
    for seed in (1, 2, 1):
        env.reset(seed=seed)
        keys.append(env.unwrapped.world.geometry_key)
    assert keys[0] != keys[1] and keys[0] == keys[2]


# --- flight ----------------------------------------------------------------------------------------


def test_zero_command_holds_position_for_ten_seconds(make):
    env = make(world="room", task="free")
    _, info = env.reset(seed=0)
    start = info["position"]
    infos = straight(env, [0, 0, 0, 0], 200)
    assert len(infos) == 200
    drift = max(np.linalg.norm(i["position"] - start) for i in infos)
    assert drift < 0.1


def test_full_command_reaches_top_speed_and_pitches(make):
    env = make(world="paper-wall", task="free")
    env.reset(seed=0)
    infos = straight(env, [1, 0, 0, 0], 60)  # 3 s
    speed = [i["velocity"][0] for i in infos]
    pitch = [i["sensors"].attitude[1] for i in infos]
    assert max(speed) >= 4.5
    assert max(pitch[:20]) > math.radians(10)  # nose down while accelerating forward


def test_full_speed_into_the_wall_is_a_collision_with_cost_one(make):
    env = make(world="paper-wall")  # task goal: the collision ends the episode
    env.reset(seed=0)
    infos = straight(env, [1, 0, 0, 0], 400)
    last = infos[-1]
    assert last["collision"] and last["cost"] == 1.0 and not last["success"]
    assert all(i["cost"] == 0.0 for i in infos[:-1])
    assert last["position"][0] < 19.9 - 0.3  # stopped in front of the wall's face (x = 19.9)
    assert len(infos) < 400  # terminated


def test_free_task_keeps_flying_after_a_collision(make):
    env = make(world="paper-wall", task="free")
    env.reset(seed=0)
    infos = straight(env, [1, 0, 0, 0], 200)
    assert len(infos) == 200  # no termination
    hits = [i for i in infos if i["collision"]]
    assert len(hits) > 5 and all(i["cost"] == 1.0 for i in hits)
    assert max(i["position"][0] for i in infos) < 19.9 - 0.3  # held at the wall
    after = straight(env, [-1, 0, 0, 0], 20)
    assert not after[-1]["collision"] and after[-1]["position"][0] < infos[-1]["position"][0] - 1.0


def _goal_world(goal_x: float) -> dict:
    return {
        "bounds": {"min": [-5, -5, 0], "max": [20, 5, 4]},
        "start": {"position": [0, 0, 1.5]},
        "goal": {"position": [goal_x, 0, 1.5], "radius": 0.5},
    }


def test_goal_task_rewards_progress_and_succeeds(make):
    env = make(world=_goal_world(4.0))
    env.reset(seed=0)
    total, infos = 0.0, []
    for _ in range(200):
        _, reward, terminated, truncated, info = env.step(np.array([0.4, 0, 0, 0], np.float32))
        total += reward
        infos.append(info)
        if terminated or truncated:
            break
    assert terminated and info["success"] and not info["collision"]
    assert total == pytest.approx((4.0 - np.linalg.norm(info["goal"] - info["position"])) + 10.0, abs=1e-9)
    assert sum(i["progress"] for i in infos) == pytest.approx(total - 10.0)


def test_leaving_the_bounds_terminates_without_a_collision(make):
    env = make(world=_goal_world(15.0))
    env.reset(seed=0)
    infos = straight(env, [0, 0, 1, 0], 100)
    assert infos[-1]["out_of_bounds"] and not infos[-1]["collision"] and len(infos) < 100


def test_time_limit_truncates_in_simulated_seconds(make):
    for dt, steps in ((0.05, 20), (0.1, 10)):
        env = make(world="room", task="free", time_limit=1.0, dt=dt)
        env.reset(seed=0)
        for k in range(1, steps + 1):
            *_, terminated, truncated, info = env.step(np.zeros(4, np.float32))
            assert truncated == (k == steps) and not terminated
        assert info["t"] == pytest.approx(1.0)


def test_default_time_limits():
    from safeteleop_gym.envs.tasks import FreeTask, GoalTask

    assert GoalTask.time_limit == 60.0 and FreeTask.time_limit >= 120.0


# --- actions and arguments ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("action", "message"),
    [
        ([np.nan, 0, 0, 0], r"must be finite.*index \[0\]"),
        ([0, 0, np.inf, -np.inf], r"must be finite.*index \[2, 3\]"),
        ([0, 0, 0], r"expected shape \(4,\), got \(3,\)"),
        ([[0, 0, 0, 0]], r"expected shape \(4,\), got \(1, 4\)"),
        ("fast", r"expected 4 numbers"),
    ],
)
def test_bad_actions_raise(make, action, message):
    env = make(world="room")
    env.reset(seed=0)
    with pytest.raises(ActionError, match=message):
        env.unwrapped.step(action)
    assert issubclass(ActionError, ValueError)


def test_out_of_range_actions_are_clipped(make):
    env = make(world="room", task="free")
    env.reset(seed=0)
    obs, *_ = env.step(np.array([3.0, -2.0, 0.5, 0.0], np.float32))
    np.testing.assert_allclose(obs[env.unwrapped.obs_layout["last_action"]], [1.0, -1.0, 0.5, 0.0])


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        (
            {"backend": "mavlink-typo"},
            r"^backend: unknown backend 'mavlink-typo' \(did you mean 'mavlink'\?\); known: .*sim",
        ),
        (
            {"backend_kwargs": {"turbo": True}},
            r"^backend_kwargs\.turbo: not accepted by the 'sim' backend; accepted: vehicle",
        ),
        ({"backend_kwargs": {"dt": 0.1}}, r"^backend_kwargs\.dt: set it as the env's own argument"),
        ({"task": "race"}, r"^task: must be one of 'goal', 'free'"),
        ({"world": "moon"}, r"^world: unknown preset 'moon'"),
        ({"sensors": {"preset": "paper-sim", "defaults": {"fov_deg": -1}}}, r"^sensors\.defaults\.fov_deg"),
        ({"dt": -0.05}, r"^dt: must be a positive number"),
        ({"max_speed": float("nan")}, r"^max_speed: must be a positive number"),
        ({"render_mode": "video"}, r"^render_mode"),
        ({"shield_kwargs": {"k": 1}}, r"^k: not a parameter of the 'none' shield"),
        (
            {"world": {"bounds": {"min": [0, 0, 0], "max": [5, 5, 5]}, "start": {"position": [1, 1, 1]}}},
            r"^task: 'goal' needs a world with a goal",
        ),
    ],
)
def test_bad_arguments_raise_config_errors(kwargs, message):
    with pytest.raises(ConfigError, match=message):
        gym.make(ENV_ID, **kwargs)


def test_faults_none_and_shield_none_are_accepted(make):
    env = make(world="room", faults="none", shield="none")
    assert env.get_wrapper_attr("shield").name == "none"


def test_max_speed_scales_actions(make):
    env = make(world="paper-wall", task="free", max_speed=2.0)
    env.reset(seed=0)
    infos = straight(env, [1, 0, 0, 0], 60)
    assert max(i["velocity"][0] for i in infos) == pytest.approx(2.0, abs=0.15)


# --- render and close ----------------------------------------------------------------------------------


def test_rgb_array_render(make):
    from gymnasium.utils.passive_env_checker import env_render_passive_checker

    env = make(world="room", render_mode="rgb_array", backend_kwargs={"render_size": (96, 72)})
    # "human" (the PyBullet GUI) only where there is a display (see test_env_checkers.py).
    assert env.metadata["render_modes"][-1] == "rgb_array" and env.metadata["render_fps"] == 20
    env.reset(seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        img = env_render_passive_checker(env)
    assert img.shape == (72, 96, 3) and img.dtype == np.uint8


def test_close_twice_is_harmless(make):
    env = make(world="room")
    env.reset(seed=0)
    env.close()
    env.close()


def test_registration_and_exports():
    assert ENV_ID in gym.registry and safeteleop_gym.ENV_ID == ENV_ID
    assert gym.registry[ENV_ID].max_episode_steps is None  # the env truncates in simulated seconds
    world = safeteleop_gym.load_world("room")
    assert isinstance(world, safeteleop_gym.World)


def test_shield_is_applied_by_a_lazy_wrapper(make):
    from shields import ShieldWrapper

    env = make(world="room", shield="reactive")
    wrapper, found = env, False
    while isinstance(wrapper, gym.Wrapper):
        found |= isinstance(wrapper, ShieldWrapper)
        wrapper = wrapper.env
    assert found and type(env.unwrapped).__name__ == "QuadrotorEnv"
    env.reset(seed=0)
    *_, info = env.step(np.zeros(4, np.float32))
    assert "shield" in info


def _subproc_env():
    # The "module:" prefix imports safeteleop_gym (and so registers the id) in a fresh process.
    return gym.make("safeteleop_gym:SafeTeleop/Quadrotor-v0", world="room", task="free")


def test_stable_baselines3_subproc_vec_env_runs_two_envs():
    from stable_baselines3.common.vec_env import SubprocVecEnv

    # fork keeps the test fast; with SB3's default forkserver the same "module:" id works (slower:
    # each worker imports torch afresh).
    envs = SubprocVecEnv([_subproc_env, _subproc_env], start_method="fork")
    try:
        obs = envs.reset()
        for _ in range(3):
            obs, _, _, infos = envs.step(np.zeros((2, 4), np.float32))
        assert obs.shape == (2, 26) and len(infos) == 2
    finally:
        envs.close()


def test_record_writes_every_step_with_the_shield_decisions(tmp_path):
    from safeteleop_gym.backends.flight_log import read_flight_log

    path = tmp_path / "flight.jsonl"
    env = gym.make("SafeTeleop/Quadrotor-v0", world="paper-wall", task="free", shield="reactive", record=path)
    env.reset(seed=3)
    for _ in range(12):
        env.step(np.array([1.0, 0.0, 0.0, 0.0], dtype=np.float32))
    env.close()
    (episode,) = read_flight_log(path).episodes
    assert episode.seed == 3 and episode.steps == 12
    assert len(episode.levels) == 12 and np.all(episode.pilot_actions[:, 0] == 1.0)
    assert episode.truths[-1].position[0] > episode.truths[0].position[0]
