"""Flight logs and replay: exact round trips, and a replayed episode re-takes every shield decision."""

from __future__ import annotations

import gzip
import json
import math

import gymnasium as gym
import numpy as np
import pytest

from safeteleop_gym.backends.base import GroundTruth, VehicleBackend
from safeteleop_gym.backends.flight_log import (
    FlightLogWriter,
    FlightRecorder,
    decisions_equal,
    read_flight_log,
)
from safeteleop_gym.backends.replay import ReplayBackend
from safeteleop_gym.errors import BackendError, ConfigError
from safeteleop_gym.sensor_frame import SensorFrame, SonarStatus
from safeteleop_gym.sensors.presets import load_sensors

LAYOUT = load_sensors("paper-sim")[0]


def random_frame(rng: np.random.Generator, t: float) -> SensorFrame:
    n = LAYOUT.n
    status = rng.integers(0, 3, n)
    rng_m = np.where(status == SonarStatus.VALID, rng.uniform(0.2, 5.0, n), LAYOUT.max_range)
    rng_m = np.where(status == SonarStatus.INVALID, np.nan, rng_m)
    vel = rng.normal(size=3)
    vel[rng.integers(3)] = np.nan
    return SensorFrame(
        t=t,
        sonar_range=rng_m,
        sonar_status=status,
        altitude=float(rng.uniform(0, 3)),
        attitude=rng.normal(size=3) * 0.1,
        velocity=vel,
        layout=LAYOUT,
    )


def frames_identical(a: SensorFrame, b: SensorFrame) -> bool:
    same = [
        np.array_equal(getattr(a, k), getattr(b, k), equal_nan=True)
        for k in ("sonar_range", "sonar_status", "attitude", "velocity")
    ]
    return (
        all(same)
        and a.t == b.t
        and (a.altitude == b.altitude or (math.isnan(a.altitude) and math.isnan(b.altitude)))
    )


@pytest.mark.parametrize("suffix", [".jsonl", ".jsonl.gz"])
def test_log_round_trip_is_bit_exact(tmp_path, suffix):
    rng = np.random.default_rng(0)
    path = tmp_path / f"flight{suffix}"
    w = FlightLogWriter(path, LAYOUT, 0.05, {"world": "paper-wall"})
    frames, pilots, shields = [], [], []
    truth = GroundTruth(np.array([1.0, 2.0, 1.5]), np.array([0.1, 0, 0]), np.zeros(3), False, math.inf, False)
    for ep in range(2):
        frames.append(random_frame(rng, 0.0))
        w.reset(frames[-1], seed=ep, truth=truth)
        for k in range(1, 6):
            frames.append(random_frame(rng, k * 0.05 + 1e-12 * rng.random()))
            pilot = rng.uniform(-1, 1, 4)
            applied = (pilot * 0.37).astype(np.float32)
            shield = {
                "level": "slow",
                "ttc": math.inf,
                "distance": float(rng.random()),
                "cell": "U",
                "overridden": True,
                "pilot_action": pilot,
                "applied_action": applied,
                "active_perception": False,
                "fault": None,
            }
            pilots.append(pilot)
            shields.append(shield)
            w.step(
                frames[-1],
                pilot_action=pilot,
                applied_action=applied,
                shield=shield,
                truth=None,
                reward=-0.5,
                truncated=k == 5,
            )
    w.close()
    w.close()
    log = read_flight_log(path)
    assert log.dt == 0.05 and log.meta["world"] == "paper-wall" and len(log.episodes) == 2
    np.testing.assert_array_equal(log.layout.directions, LAYOUT.directions)
    assert log.layout.names == LAYOUT.names
    got = [f for ep in log.episodes for f in ep.frames]
    assert all(frames_identical(a, b) for a, b in zip(frames, got, strict=True))
    ep0 = log.episodes[0]
    assert ep0.seed == 0 and ep0.steps == 5 and ep0.truths[1] is None
    np.testing.assert_array_equal(ep0.truths[0].position, truth.position)
    assert ep0.truths[0].min_clearance == math.inf
    np.testing.assert_array_equal(np.vstack([e.pilot_actions for e in log.episodes]), np.array(pilots))
    logged = [s for e in log.episodes for s in e.shield]
    assert all(decisions_equal(a, b) for a, b in zip(shields, logged, strict=True))
    back = np.array(logged[0]["applied_action"], dtype=np.float32)
    assert back.tobytes() == shields[0]["applied_action"].tobytes()
    assert ep0.truncated.tolist() == [False] * 4 + [True]
    # Strict JSON: no NaN/Infinity tokens.
    opener = gzip.open if suffix.endswith(".gz") else open
    with opener(path, "rt") as f:
        for line in f:
            json.loads(line, parse_constant=lambda c: pytest.fail(f"non-standard JSON constant {c}"))


def test_a_truncated_last_line_is_skipped_and_bad_logs_are_named(tmp_path):
    rng = np.random.default_rng(1)
    path = tmp_path / "cut.jsonl"
    w = FlightLogWriter(path, LAYOUT, 0.05)
    w.reset(random_frame(rng, 0))
    w.step(random_frame(rng, 0.05), pilot_action=np.zeros(4), applied_action=np.zeros(4))
    w.close()
    text = path.read_text()
    path.write_text(text + text.splitlines()[-1][:40])  # a write cut short
    with pytest.warns(RuntimeWarning, match="line 4: cut short"):
        assert read_flight_log(path).episodes[0].steps == 1
    bad = tmp_path / "bad.jsonl"
    bad.write_text('{"format": "something-else"}\n')
    with pytest.raises(BackendError, match="header"):
        read_flight_log(bad)
    lines = text.splitlines()
    bad.write_text("\n".join([lines[0], "{not json", lines[1]]) + "\n")
    with pytest.raises(BackendError, match="line 2"):
        read_flight_log(bad)
    with pytest.raises(BackendError, match="cannot read"):
        read_flight_log(tmp_path / "missing.jsonl")
    w2 = FlightLogWriter(tmp_path / "x.jsonl", LAYOUT, 0.05)
    with pytest.raises(BackendError, match="before reset"):
        w2.step(random_frame(rng, 0), pilot_action=np.zeros(4), applied_action=np.zeros(4))
    w2.close()


class MemoryShield(gym.Wrapper):
    """A stand-in shield with memory and a seeded random draw: its decision depends on every frame
    it has seen, in order, so only an exact replay re-takes it."""

    def __init__(self, env, seed=0):
        super().__init__(env)
        self.seed = seed

    def reset(self, **kw):
        obs, info = self.env.reset(**kw)
        self._frame = info["sensors"]
        self._rng = np.random.default_rng(self.seed)
        self._memory = 0.0
        return obs, info

    def step(self, action):
        f = self._frame
        front = f.sonar_range[0] if f.sonar_status[0] == SonarStatus.VALID else 10.0
        self._memory = 0.8 * self._memory + 0.2 * front + 1e-3 * self._rng.random()
        level = "stop" if self._memory < 3.0 else "slow" if self._memory < 6.0 else "none"
        scale = {"none": 1.0, "slow": 0.5, "stop": 0.0}[level]
        applied = (np.asarray(action, dtype=np.float64) * scale).astype(np.float32)
        obs, r, term, trunc, info = self.env.step(applied)
        self._frame = info["sensors"]
        info["shield"] = {
            "level": level,
            "overridden": scale != 1.0,
            "ttc": math.inf,
            "distance": float(self._memory),
            "cell": "O",
            "pilot_action": np.asarray(action),
            "applied_action": applied,
            "active_perception": False,
        }
        return obs, r, term, trunc, info


def fly_recorded(tmp_path, steps=60):
    from safeteleop_gym.envs.quadrotor import QuadrotorEnv

    path = tmp_path / "live.jsonl"
    env = FlightRecorder(MemoryShield(QuadrotorEnv(world="paper-wall", task="free")), path)
    live = []
    _, info = env.reset(seed=11)
    live.append(info)
    for _ in range(steps):
        _, _, term, trunc, info = env.step(np.array([1.0, 0.0, 0.0, 0.0], dtype=np.float32))
        live.append(info)
        if term or trunc:
            break
    env.close()
    return path, live


def test_recorder_logs_what_the_env_saw(tmp_path):
    path, live = fly_recorded(tmp_path)
    log = read_flight_log(path)
    ep = log.episodes[0]
    assert log.meta["world"] == "paper-wall" and log.meta["backend"] == "SimBackend"
    assert ep.seed == 11 and ep.steps == len(live) - 1
    assert all(frames_identical(i["sensors"], f) for i, f in zip(live, ep.frames, strict=True))
    assert all(decisions_equal(i["shield"], s) for i, s in zip(live[1:], ep.shield, strict=True))
    np.testing.assert_array_equal(ep.truths[-1].position, live[-1]["position"])
    assert {"slow", "stop"} <= set(ep.levels)  # the stand-in shield did act


def test_replay_through_the_env_re_takes_every_decision(tmp_path):
    from safeteleop_gym.envs.quadrotor import QuadrotorEnv

    path, live = fly_recorded(tmp_path)
    log = read_flight_log(path)
    ep = log.episodes[0]
    backend = ReplayBackend(path)
    assert isinstance(backend, VehicleBackend) and backend.layout.names == LAYOUT.names
    env = MemoryShield(QuadrotorEnv(world="paper-wall", task="free", backend=backend))
    _, info = env.reset(seed=ep.seed)
    assert frames_identical(info["sensors"], live[0]["sensors"])
    replayed = []
    for action in ep.pilot_actions:
        _, _, term, trunc, info = env.step(action)
        replayed.append(info)
        assert not term
    mismatches = [
        k
        for k, (a, b) in enumerate(zip(replayed, ep.shield, strict=True))
        if not decisions_equal(a["shield"], b)
    ]
    assert mismatches == []
    # Ground truth comes back too, so rewards, collisions and positions match the live run.
    np.testing.assert_array_equal(replayed[-1]["position"], live[-1]["position"])
    # The commands the replay received are the live applied ones, scaled to m/s.
    np.testing.assert_allclose(backend.commands[5][0], ep.applied_actions[5][0] * 5.0)
    # Past the end of the log: the last frame again, and the log reports itself finished.
    assert not backend.link_lost
    env.step(np.zeros(4, dtype=np.float32))
    assert backend.link_lost
    env.close()


def test_a_perturbed_replay_is_caught(tmp_path):
    """The comparison can fail: a different shield seed changes the stand-in's decisions."""
    from safeteleop_gym.envs.quadrotor import QuadrotorEnv

    path, _ = fly_recorded(tmp_path, steps=30)
    ep = read_flight_log(path).episodes[0]
    env = MemoryShield(QuadrotorEnv(world="paper-wall", task="free", backend=ReplayBackend(path)), seed=1)
    env.reset(seed=ep.seed)
    diffs = 0
    for action, logged in zip(ep.pilot_actions, ep.shield, strict=True):
        info = env.step(action)[-1]
        diffs += not decisions_equal(info["shield"], logged)
    env.close()
    assert diffs > 0


def test_replay_backend_arguments(tmp_path):
    path, _ = fly_recorded(tmp_path, steps=3)
    with pytest.raises(ConfigError, match="dt"):
        ReplayBackend(path, dt=0.1)
    with pytest.raises(ConfigError, match="episode"):
        ReplayBackend(path, episode=4)
    b = ReplayBackend(path, episode=0)
    with pytest.raises(RuntimeError, match="reset"):
        b.read_frame()
    b.reset()
    assert b.step_index == 0 and b.pilot_actions.shape == (3, 4)
    with pytest.raises(ValueError, match="command"):
        b.send_command(np.array([np.inf, 0, 0, 0]))
    b.close()
    b.close()


def test_a_recorded_fastslam_episode_replays_with_every_decision_equal(tmp_path):
    """The must-show: a shield run offline on the recorded frames makes exactly its live decisions."""
    import shields
    from safeteleop_gym.envs.quadrotor import QuadrotorEnv

    path = tmp_path / "fastslam.jsonl.gz"
    rng = np.random.default_rng(5)
    shielded = shields.ShieldWrapper(QuadrotorEnv(world="paper-wall", task="free"), shield="fastslam")
    live = FlightRecorder(shielded, path)
    live.reset(seed=3)
    live_decisions = []
    for k in range(200):
        # Full ahead with some sideways and yaw wobble, so active perception and overrides both occur.
        action = np.array([1.0, 0.3 * math.sin(k / 9), 0.0, 0.5 * rng.uniform(-1, 1)], dtype=np.float32)
        live_decisions.append(live.step(action)[-1]["shield"])
    live.close()
    ep = read_flight_log(path).episodes[0]
    assert {"slow", "stop"} <= set(ep.levels) and any(d["active_perception"] for d in live_decisions)

    backend = ReplayBackend(path)
    live_backend_params = QuadrotorEnv(world="paper-wall", task="free").backend
    assert backend.params == live_backend_params.params  # the shield's vehicle model comes along
    assert backend.command_limits == live_backend_params.command_limits
    live_backend_params.close()
    replay_env = QuadrotorEnv(world="paper-wall", task="free", backend=backend)
    env = shields.ShieldWrapper(replay_env, shield="fastslam")
    env.reset(seed=ep.seed)
    replayed = [env.step(a)[-1]["shield"] for a in ep.pilot_actions]
    env.close()
    assert len(replayed) == 200
    assert [k for k in range(200) if not decisions_equal(replayed[k], live_decisions[k])] == []
    assert [k for k in range(200) if not decisions_equal(replayed[k], ep.shield[k])] == []


def test_the_env_truncates_with_link_lost_when_the_log_runs_out(tmp_path):
    from safeteleop_gym.envs.quadrotor import QuadrotorEnv

    path, _ = fly_recorded(tmp_path, steps=5)
    env = QuadrotorEnv(world="paper-wall", task="free", backend=ReplayBackend(path))
    assert env.reset(seed=11)[1]["link_lost"] is False
    flags = [env.step(np.zeros(4, dtype=np.float32))[3:] for _ in range(6)]
    env.close()
    assert [t for t, _ in flags] == [False] * 5 + [True]
    assert [i["link_lost"] for _, i in flags] == [False] * 5 + [True]


def test_replay_by_name_through_gym_make(tmp_path):
    from safeteleop_gym.backends.registry import backend_names
    from safeteleop_gym.backends.replay import replay_episode

    assert "replay" in backend_names()
    path = tmp_path / "by-name.jsonl"
    live = gym.make("SafeTeleop/Quadrotor-v0", world="paper-wall", task="free", shield="reactive")
    env = FlightRecorder(live, path)
    env.reset(seed=2)
    for _ in range(40):
        env.step(np.array([1.0, 0.0, 0.0, 0.2], dtype=np.float32))
    env.close()
    out = replay_episode(path, shield="reactive", world="paper-wall", task="free")
    assert out["steps"] == 40 and out["mismatches"] == []
