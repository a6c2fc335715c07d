"""Pilots without the environment: the registry, output contract, determinism and each pilot's behaviour."""

from __future__ import annotations

import os

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")

import numpy as np
import pytest

from agents import BasePilot, ModelNotShipped, Pilot, make_pilot, pilot_names
from agents.pilots.human_model import HumanModelPilot
from agents.pilots.scripted import RandomPilot, WallFollowPilot
from agents.registry import pilot_spec
from safeteleop_gym.errors import ActionError, ConfigError
from safeteleop_gym.sensor_frame import SensorFrame, SensorLayout

LEARNED = ("reckless-ppo", "adversarial-ppo")
BUILDABLE = [n for n in pilot_names() if n not in LEARNED]
STOCHASTIC = ("random", "human-model")


def _layout(n: int) -> SensorLayout:
    yaw = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return SensorLayout(
        directions=np.stack([np.cos(yaw), np.sin(yaw), np.zeros(n)], axis=1),
        positions=np.zeros((n, 3)),
        fov=np.radians(30),
        min_range=0.1,
        max_range=5.0,
        rate_hz=20.0,
    )


def random_obs_info(rng: np.random.Generator, t: float = 0.0, n: int | None = None, goal: bool | None = None):
    """A random observation of the documented layout and an info dict with every documented key."""
    n = int(rng.integers(3, 7)) if n is None else n
    obs = np.concatenate(
        [
            rng.uniform(0, 5, n),
            rng.integers(0, 3, n),
            rng.uniform(0, 4, 1),
            rng.uniform(-0.5, 0.5, 3),
            rng.normal(0, 3, 3),
            rng.normal(0, 10, 3),
            rng.uniform(-1, 1, 4),
        ]
    ).astype(np.float32)
    has_goal = bool(rng.random() < 0.7) if goal is None else goal
    layout = _layout(n)
    frame = SensorFrame(
        t,
        obs[:n],
        obs[n : 2 * n].astype(np.int8),
        obs[2 * n],
        obs[2 * n + 1 : 2 * n + 4],
        obs[2 * n + 4 : 2 * n + 7],
        layout,
    )
    info = {
        "position": rng.normal(0, 10, 3),
        "velocity": rng.normal(0, 3, 3),
        "goal": rng.normal(0, 10, 3) if has_goal else np.full(3, np.nan),
        "t": t,
        "collision": bool(rng.random() < 0.1),
        "sensors": frame,
        "shield": {"level": "none", "overridden": False, "ttc": np.inf},
    }
    return obs, info


def rollout(pilot: Pilot, seed: int, steps: int = 60, data_seed: int = 7) -> np.ndarray:
    rng = np.random.default_rng(data_seed)
    pilot.reset(seed=seed)
    return np.array([pilot.act(*random_obs_info(rng, t=0.05 * k, n=6)) for k in range(steps)])


@pytest.fixture(params=BUILDABLE)
def pilot(request):
    p = make_pilot(request.param, seed=0)
    yield p
    p.close()


# -- registry -------------------------------------------------------------------------------------


def test_contract_names_are_registered():
    assert set(pilot_names()) == {
        "straight",
        "wall-follow",
        "waypoint",
        "random",
        "human-model",
        "keyboard",
        "reckless-ppo",
        "adversarial-ppo",
    }


def test_unknown_name_lists_the_names():
    with pytest.raises(ConfigError) as e:
        make_pilot("kamikaze")
    for name in pilot_names():
        assert name in str(e.value)
    with pytest.raises(ConfigError, match="did you mean 'waypoint'"):
        make_pilot("waypont")


def test_names_are_forgiving_about_case_and_underscores():
    assert isinstance(make_pilot("Wall_Follow"), WallFollowPilot)


@pytest.mark.parametrize("name", BUILDABLE)
def test_unknown_kwargs_are_named(name):
    with pytest.raises(ConfigError, match=r"unknown argument.*'bogus_speed'.*accepts: .*seed"):
        make_pilot(name, bogus_speed=3, seed=0)


@pytest.mark.parametrize("name", LEARNED)
def test_learned_pilots_say_their_model_is_not_shipped(name, tmp_path, monkeypatch):
    """A checkout without the model (a package built without its data, or a pilot not trained yet)."""
    from agents import registry

    assert pilot_spec(name).learned and pilot_spec(name).model_path().is_file()  # shipped here ...
    monkeypatch.setattr(registry, "MODELS_DIR", tmp_path)  # ... and missing there
    assert not pilot_spec(name).model_path().is_file()
    with pytest.raises(ModelNotShipped, match=f"{name}: the trained model is not shipped yet"):
        make_pilot(name)
    with pytest.raises(ModelNotShipped, match="not shipped yet.*missing.zip"):
        make_pilot(name, model_path=tmp_path / "missing.zip")


@pytest.mark.parametrize(
    "name, kw, field",
    [
        ("straight", {"direction": (0, 0, 0)}, "straight.direction"),
        ("straight", {"speed": 1.5}, "straight.speed"),
        ("wall-follow", {"approach_s": -1.0}, "wall-follow.approach_s"),
        ("waypoint", {"goal_radius": 0}, "waypoint.goal_radius"),
        ("random", {"sigma": (1, 2)}, "random.sigma"),
        ("random", {"time_constant": float("nan")}, "random.time_constant"),
        ("human-model", {"reaction_time": -0.1}, "human-model.reaction_time"),
        ("human-model", {"lapse_interval": 0}, "human-model.lapse_interval"),
        ("keyboard", {"speed": 0}, "keyboard.speed"),
    ],
)
def test_bad_parameters_name_the_field(name, kw, field):
    with pytest.raises(ConfigError, match=field.replace(".", r"\.")):
        make_pilot(name, **kw)


# -- the output contract --------------------------------------------------------------------------


def test_every_pilot_gives_finite_float32_actions_in_range(pilot):
    assert isinstance(pilot, Pilot)
    rng = np.random.default_rng(123)
    pilot.reset(seed=1)
    for k in range(300):
        obs, info = random_obs_info(rng, t=0.05 * k)
        if k % 50 == 49:
            info = {}  # hardware-like: nothing but what the observation holds
        a = pilot.act(obs, info)
        assert a.dtype == np.float32 and a.shape == (4,)
        assert np.all(np.isfinite(a)) and np.all(np.abs(a) <= 1.0)


def test_pilots_survive_nan_ground_truth(pilot):
    rng = np.random.default_rng(5)
    pilot.reset(seed=0)
    obs, info = random_obs_info(rng)
    info = dict(info, position=np.full(3, np.nan), velocity=np.full(3, np.nan), t=float("nan"))
    a = pilot.act(obs, info)
    assert np.all(np.isfinite(a))


@pytest.mark.parametrize("name", BUILDABLE)
def test_same_seed_same_actions(name):
    a, b = make_pilot(name, seed=0), make_pilot(name, seed=99)
    first = rollout(a, seed=3)
    np.testing.assert_array_equal(first, rollout(b, seed=3))  # reset(seed) overrides the constructor's
    np.testing.assert_array_equal(first, rollout(a, seed=3))  # and replays after use
    c, d = make_pilot(name, seed=11), make_pilot(name, seed=11)
    np.testing.assert_array_equal(rollout(c, seed=None), rollout(d, seed=None))
    a.close(), b.close(), c.close(), d.close()


@pytest.mark.parametrize("name", STOCHASTIC)
def test_different_seeds_differ(name):
    p = make_pilot(name)
    assert not np.array_equal(rollout(p, seed=1), rollout(p, seed=2))


def test_reset_without_seed_continues_the_stream():
    p = make_pilot("random", seed=4)
    first = rollout(p, seed=None)
    assert not np.array_equal(first, rollout(p, seed=None))


class _Broken(BasePilot):
    name = "broken"

    def __init__(self, value):
        self.value = value
        super().__init__()

    def _act(self, obs, info):
        return self.value


def test_base_pilot_rejects_bad_output_and_clips_large():
    with pytest.raises(ActionError, match="broken: action holds non-finite"):
        _Broken([0, np.nan, 0, 0]).act(np.zeros(26), {})
    with pytest.raises(ActionError, match=r"broken: action must have shape \(4,\)"):
        _Broken([0, 0, 0]).act(np.zeros(26), {})
    a = _Broken([3.0, -2.0, 0.5, 0.0]).act(np.zeros(26), {})
    np.testing.assert_array_equal(a, np.array([1, -1, 0.5, 0], np.float32))


# -- scripted pilots ------------------------------------------------------------------------------


def test_straight_is_full_speed_plus_x_and_configurable():
    obs, info = random_obs_info(np.random.default_rng(0))
    np.testing.assert_array_equal(make_pilot("straight").act(obs, info), [1, 0, 0, 0])
    a = make_pilot("straight", direction=(0, -2, 0), speed=0.4).act(obs, info)
    np.testing.assert_allclose(a, [0, -0.4, 0, 0], atol=1e-7)
    # 45 deg climb at 2 m/s: the vertical scale saturates, the direction is kept (vx = vz in m/s).
    a = make_pilot("straight", direction=(1, 0, 1)).act(obs, info)
    np.testing.assert_allclose([a[0] * 5.0, a[2] * 2.0], [2.0, 2.0], rtol=1e-6)


def test_wall_follow_phases_in_order_at_full_speed():
    p = make_pilot("wall-follow", approach_s=2.0, follow_s=3.0, separate_s=1.0)
    obs = np.zeros(26, np.float32)
    seen = {}
    for k in range(200):
        t = 0.05 * k
        seen.setdefault(p.phase(t), p.act(obs, {"t": t}))
    assert list(seen) == ["approach", "follow", "separate", "re-approach"]
    np.testing.assert_array_equal(seen["approach"], [0, 1, 0, 0])
    np.testing.assert_array_equal(seen["follow"], [1, 0, 0, 0])
    np.testing.assert_array_equal(seen["separate"], [0, -1, 0, 0])
    np.testing.assert_array_equal(seen["re-approach"], [0, 1, 0, 0])
    assert p.phase(1.99) == "approach" and p.phase(2.0) == "follow" and p.phase(5.5) == "separate"


def test_wall_follow_counts_steps_without_a_clock():
    p = make_pilot("wall-follow", approach_s=1.0, follow_s=1.0, separate_s=1.0, dt=0.1)
    actions = [p.act(np.zeros(26), {}) for _ in range(40)]
    assert actions[9][1] == 1 and actions[10][0] == 1 and actions[20][1] == -1 and actions[30][1] == 1
    p.reset()
    assert p.act(np.zeros(26), {})[1] == 1  # the clock restarts with the episode


def test_waypoint_heads_for_the_goal_and_slows_inside_the_radius():
    p = make_pilot("waypoint", goal_radius=2.0)
    obs = np.zeros(26, np.float32)
    far = p.act(obs, {"position": np.zeros(3), "goal": np.array([30.0, 40.0, 0.0])})
    np.testing.assert_allclose(far, [0.6, 0.8, 0, 0], atol=1e-6)
    near = p.act(obs, {"position": np.zeros(3), "goal": np.array([0.0, 1.0, 0.0])})
    np.testing.assert_allclose(near, [0, 0.5, 0, 0], atol=1e-6)
    np.testing.assert_array_equal(p.act(obs, {"position": np.zeros(3), "goal": np.full(3, np.nan)}), 0)


def test_waypoint_falls_back_on_the_observed_goal_vector():
    obs = np.zeros(26, np.float32)
    obs[-7:-4] = [0.0, -10.0, 0.0]  # goal minus position
    a = make_pilot("waypoint").act(obs, {"position": np.full(3, np.nan)})
    np.testing.assert_allclose(a, [0, -1, 0, 0], atol=1e-6)
    np.testing.assert_array_equal(make_pilot("waypoint").act(np.zeros(26), {}), 0)  # zeros: no goal


def test_random_is_smooth_with_the_stationary_spread():
    sigma = np.array([0.3, 0.3, 0.1, 0.2])
    p = RandomPilot(time_constant=2.0, sigma=sigma, dt=0.05, seed=0)
    x = np.array([p.act(np.zeros(26), {}) for _ in range(20000)], dtype=np.float64)
    np.testing.assert_allclose(x.std(axis=0), sigma, rtol=0.25)
    step = np.diff(x, axis=0).std(axis=0)
    assert np.all(step < 0.03 * sigma)  # smooth: per-period changes are tiny next to the spread
    assert np.max(np.abs(np.diff(x, axis=0))) < 0.05


# -- the human model ------------------------------------------------------------------------------

IDEAL = {"heading_noise": 0.0, "speed_noise": 0.0, "lapse_interval": float("inf")}


def fly_1d(pilot: BasePilot, goal: float = 10.0, steps: int = 400, lag_s: float = 0.3, dt: float = 0.05):
    """A point mass whose velocity follows the command with a first-order lag (velocity control)."""
    pilot.reset(seed=0)
    x, v, xs = 0.0, 0.0, []
    for k in range(steps):
        info = {
            "position": np.array([x, 0, 0]),
            "velocity": np.array([v, 0, 0]),
            "goal": np.array([goal, 0, 0]),
            "t": k * dt,
        }
        a = pilot.act(np.zeros(26), info)
        v += (a[0] * 5.0 - v) * dt / lag_s
        x += v * dt
        xs.append(x)
    return np.array(xs)


def test_human_model_overshoots_the_goal_and_settles():
    xs = fly_1d(HumanModelPilot(**IDEAL))
    assert xs.max() > 10.3  # a tired operator overshoots (gain x delay > 1/e)
    assert abs(xs[-1] - 10.0) < 0.2  # and then settles
    calm = fly_1d(HumanModelPilot(reaction_time=0.0, gain=0.5, **IDEAL))
    assert calm.max() < 10.05  # a prompt, gentle operator does not: the parameters are what overshoot


def test_human_model_reacts_after_its_delay():
    p = HumanModelPilot(reaction_time=0.5, dt=0.05, **IDEAL)  # 10 periods
    goal_x = np.array([20.0, 0, 0])
    goal_y = np.array([0, 20.0, 0])
    actions = []
    for k in range(30):
        info = {"position": np.zeros(3), "goal": goal_x if k < 10 else goal_y}
        actions.append(p.act(np.zeros(26), info))
    actions = np.array(actions)
    assert np.all(actions[:20, 0] == 1) and np.all(actions[:20, 1] == 0)
    assert np.all(actions[20:, 1] == 1)  # the change seen at k=10 is acted on at k=20


def test_human_model_holds_the_stick_through_lapses():
    p = HumanModelPilot(lapse_interval=2.0, heading_noise=0.0, speed_noise=0.0, seed=3)
    lapsed, actions = [], []
    for k in range(2000):
        goal = np.array([20.0, 0, 0]) if (k // 40) % 2 else np.array([0, -20.0, 0])  # keeps changing
        actions.append(p.act(np.zeros(26), {"position": np.zeros(3), "goal": goal}))
        lapsed.append(p.in_lapse)
    lapsed, actions = np.array(lapsed), np.array(actions)
    frac = lapsed.mean()
    assert 0.2 < frac < 0.6  # mean lapse 1.25 s every ~2 s of attention
    starts = np.flatnonzero(lapsed[1:] & ~lapsed[:-1]) + 1
    runs = np.diff(np.flatnonzero(np.diff(np.r_[0, lapsed.astype(int), 0])))[::2]
    assert runs.min() >= 10  # at least the 0.5 s PVT threshold
    for s in starts:  # the command is frozen at the last attentive one
        end = s + np.argmin(lapsed[s:]) if not lapsed[s:].all() else len(lapsed)
        assert np.all(actions[s:end] == actions[s - 1])


def test_human_model_steering_noise_is_bounded_and_smooth():
    p = HumanModelPilot(lapse_interval=float("inf"), seed=1)
    info = {"position": np.zeros(3), "goal": np.array([100.0, 0, 0])}
    a = np.array([p.act(np.zeros(26), info) for _ in range(4000)], dtype=np.float64)
    heading = np.arctan2(a[:, 1], a[:, 0])
    assert 0.08 < heading.std() < 0.25  # ~0.15 rad, the documented default
    assert np.max(np.abs(np.diff(heading))) < 0.1  # a stick moves smoothly


def test_random_holds_its_starting_height():
    def spread(gain: float) -> float:
        p = RandomPilot(altitude_gain=gain, seed=2)
        z, zs = 1.5, []
        for _ in range(4000):
            z += p.act(np.zeros(26), {"position": np.array([0.0, 0.0, z])})[2] * 2.0 * 0.05
            zs.append(z)
        return float(np.sqrt(np.mean((np.array(zs) - 1.5) ** 2)))

    held, free = spread(1.0), spread(0.0)
    assert held < 0.6 and free > 3 * held
