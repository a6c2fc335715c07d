"""Runners: local processes stream the same rows as in-process runs; failures become error rows."""

from __future__ import annotations

import time

import pytest
from test_bench_fake import (
    fake_crashing_episode,
    fake_episode,
    fake_raising_function,
    fake_slow_episode,
)

from safeteleop_gym.bench.matrix import build_matrix
from safeteleop_gym.bench.runner import InlineRunner, ProcessRunner, make_runner
from safeteleop_gym.errors import ConfigError


def _specs(n=6):
    return build_matrix(["straight", "random"], ["none", "fastslam"], ["fake"], episodes=n, max_steps=200)


def _by_key(rows):
    return {r["key"]: {k: v for k, v in r.items() if k not in ("wall_time_s", "cpu_time_s")} for r in rows}


def test_processes_give_the_rows_of_an_in_process_run():
    specs = _specs()
    inline = list(InlineRunner().run(specs, fake_episode))
    procs = list(ProcessRunner(2).run(specs, fake_episode))
    assert len(procs) == len(specs)
    assert _by_key(procs) == _by_key(inline)


def test_a_raising_episode_function_and_a_dead_worker_become_error_rows():
    specs = _specs(4)
    rows = _by_key(ProcessRunner(2).run(specs, fake_raising_function))
    assert len(rows) == len(specs)
    errs = [r for r in rows.values() if r["error"]]
    assert len(errs) == 4 and all("RuntimeError: boom" in r["error"] and r["traceback"] for r in errs)
    rows = _by_key(ProcessRunner(2).run(specs, fake_crashing_episode))
    assert len(rows) == len(specs)  # the sweep went on after each crash
    died = [r for r in rows.values() if r["error"]]
    assert {r["seed"] for r in died} == {2} and len(died) == 4
    assert all("exited with code 3" in r["error"] and r["collision"] is None for r in died)


def test_an_overrunning_episode_is_abandoned():
    specs = build_matrix(["straight"], ["none"], ["fake"], episodes=3, max_steps=50)
    t0 = time.monotonic()
    # The clock of an episode includes its worker's start (spawn and imports): on a loaded machine
    # that alone can take seconds, so the bound is well above it and far below the 60 s overrun.
    rows = _by_key(ProcessRunner(2, episode_timeout=12.0).run(specs, fake_slow_episode))
    assert time.monotonic() - t0 < 45
    assert [r["seed"] for r in rows.values() if r["error"]] == [1]
    assert "EpisodeTimeout" in next(r["error"] for r in rows.values() if r["error"])


def test_runner_arguments_are_checked():
    with pytest.raises(ConfigError, match="workers"):
        ProcessRunner(0)
    with pytest.raises(ConfigError, match="start_method"):
        ProcessRunner(2, start_method="fork")
    assert isinstance(make_runner(0), InlineRunner)


def test_an_episode_that_raises_becomes_an_error_row():
    from test_bench_fake import FakeEnv, FakePilot

    from safeteleop_gym.bench.episode import METRIC_KEYS, run_episode
    from safeteleop_gym.bench.matrix import EpisodeSpec

    spec = EpisodeSpec("raises", "none", "paper-wall", "none", 3, max_steps=20)
    row = run_episode(spec, env_factory=FakeEnv, pilot_factory=FakePilot)
    assert row["error"] == "ValueError: world: the fake refuses seed 3"
    assert "FakeEnv" in row["traceback"] or "__init__" in row["traceback"]
    assert all(row[k] is None for k in METRIC_KEYS) and row["key"] == spec.key
    # the real episode function too: a world that does not exist
    row = run_episode(EpisodeSpec("straight", "none", "no-such-world", "none", 0, max_steps=20))
    assert row["error"] and row["collision"] is None
