"""Fuzzing every door user input comes in by: world files (YAML with aliases, JSON), env and shield
keyword arguments, ``safeteleop bench`` flags, flight logs and result files.

Each case either succeeds or raises one of the project's errors (a ``SafeTeleopError``, or
argparse's usage error for a malformed flag) — never a raw exception from inside — within a
per-case time limit (:func:`conftest.within`), so a hang is a failure naming the input. Examples
are derandomized: CI runs the same cases every time, and a failure reproduces.
"""

from __future__ import annotations

import argparse
import contextlib
import gzip
import json
import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
import yaml
from conftest import within
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import safeteleop_gym  # noqa: F401 - registers the env
from safeteleop_gym.backends.flight_log import read_flight_log
from safeteleop_gym.bench import cli
from safeteleop_gym.bench.store import EPISODES_FILE, EpisodeStore, scan_rows
from safeteleop_gym.errors import SafeTeleopError
from safeteleop_gym.worlds import load_world

LIMIT_S = 5.0
FUZZ = settings(
    derandomize=True,
    deadline=None,  # the hard limit is `within`; hypothesis' deadline only reports after the fact
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
    database=None,
)

WORLD = {
    "bounds": {"min": [-2, -10, 0], "max": [30, 10, 4]},
    "boxes": [{"center": [20, 0, 2], "half_extents": [0.1, 10, 2], "yaw": 0.0}],
    "cylinders": [{"center": [8, 3, 2], "radius": 0.3, "height": 4}],
    "start": {"position": [0, 0, 1.5], "yaw": 0.0},
    "goal": {"position": [15, 0, 1.5], "radius": 1.0},
}

# Values an attacker reaches for: huge and tiny numbers, non-finite floats, wrong types.
nasty_numbers = st.sampled_from(
    [0, -1, 1e-300, -1e-300, 1e308, -1e308, 10**309, -(10**400), 2**63, math.nan, math.inf, -math.inf, True]
)
nasty = st.one_of(
    nasty_numbers,
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(),
    st.text(max_size=8),
    st.none(),
    st.lists(st.floats(-1e3, 1e3), max_size=4),
    st.dictionaries(st.text(max_size=4), st.integers(), max_size=2),
)


def project_errors_only(run):
    """Run ``run()``: success, or a SafeTeleopError (with RuntimeWarnings recorded, not raised)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        try:
            return run()
        except SafeTeleopError:
            return None


# --- world files -----------------------------------------------------------------------------


def _set(doc, path, value):
    node = doc
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value


WORLD_FIELDS = [
    ("bounds", "min"),
    ("bounds", "max", 2),
    ("boxes", 0, "center"),
    ("boxes", 0, "half_extents", 1),
    ("boxes", 0, "yaw"),
    ("boxes",),
    ("cylinders", 0, "radius"),
    ("cylinders", 0, "height"),
    ("start", "position"),
    ("start", "position", 0),
    ("start", "yaw"),
    ("goal", "radius"),
    ("goal",),
    ("procedural",),
]


@settings(FUZZ, max_examples=120)
@given(edits=st.lists(st.tuples(st.sampled_from(WORLD_FIELDS), nasty), min_size=1, max_size=3))
def test_world_dicts_with_bad_fields(edits):
    doc = json.loads(json.dumps(WORLD))
    for path, value in edits:
        with contextlib.suppress(KeyError, TypeError, IndexError):  # an earlier edit replaced a parent
            _set(doc, path, value)
    with within(LIMIT_S, f"load_world({doc!r:.200})"):
        project_errors_only(lambda: load_world(doc))


@st.composite
def alias_bombs(draw):
    """A world in YAML with one field set to an alias that nests ``depth`` levels of ``width`` aliases
    (a "billion laughs" when both are large; the attack's 581 bytes held 16 levels)."""
    depth = draw(st.integers(1, 40))
    width = draw(st.integers(1, 12))
    field = draw(st.sampled_from(["start.position", "boxes", "bounds.min", "goal.radius", "extra"]))
    lines = ["a0: &a0 [1, 2, 3]"]
    lines += [f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * width)}]" for i in range(1, depth + 1)]
    world = json.loads(json.dumps(WORLD))
    bomb = f"*a{depth}"
    if field == "extra":
        lines.append(f"extra: {bomb}")
    else:
        _set(world, field.split("."), "BOMB")
    for key, value in world.items():
        lines.append(f"{key}: {json.dumps(value)}".replace('"BOMB"', bomb))
    return "\n".join(lines) + "\n"


@settings(FUZZ, max_examples=60)
@given(text=alias_bombs())
def test_yaml_worlds_with_nested_aliases(tmp_path, text):
    path = tmp_path / "bomb.yaml"
    path.write_text(text)
    with within(LIMIT_S, f"load_world of {len(text)} bytes of YAML"):
        project_errors_only(lambda: load_world(str(path)))


@settings(FUZZ, max_examples=80)
@given(
    data=st.data(),
    suffix=st.sampled_from([".yaml", ".json"]),
)
def test_world_files_with_random_bytes_changed(tmp_path, data, suffix):
    text = json.dumps(WORLD) if suffix == ".json" else yaml.safe_dump(WORLD)
    raw = bytearray(text.encode())
    for _ in range(data.draw(st.integers(1, 6), label="changes")):
        i = data.draw(st.integers(0, len(raw) - 1), label="at")
        raw[i] = data.draw(st.integers(0, 255), label="byte")
    path = tmp_path / f"world{suffix}"
    path.write_bytes(bytes(raw))
    with within(LIMIT_S, f"load_world of {bytes(raw)!r:.200}"):
        project_errors_only(lambda: load_world(str(path)))


# --- env and shield keyword arguments ----------------------------------------------------------

ENV_KEYS = {
    "max_speed": nasty,
    "dt": nasty,
    "time_limit": nasty,
    "faults": st.dictionaries(
        st.sampled_from(
            ["latency", "yaw_bias", "sonar_dropout", "stuck_sonar", "velocity_bias", "noise_scale"]
        ),
        nasty,
        max_size=2,
    ),
    "shield_kwargs": st.one_of(
        nasty, st.dictionaries(st.sampled_from(["num_particles", "resolution", "margin"]), nasty, max_size=2)
    ),
    "backend_kwargs": st.dictionaries(
        st.just("vehicle"),
        st.dictionaries(
            st.sampled_from(["physics_hz", "max_speed", "mass", "hull_radius"]), nasty, max_size=2
        ),
        max_size=1,
    ),
}


@settings(FUZZ, max_examples=40)
@given(
    shield=st.sampled_from([None, "reactive", "fastslam", "oracle"]),
    kwargs=st.fixed_dictionaries({}, optional=ENV_KEYS),
    action=st.lists(nasty_numbers | st.floats(-2, 2), min_size=4, max_size=4),
)
def test_env_and_shield_keyword_arguments(shield, kwargs, action):
    if shield is None:
        kwargs.pop("shield_kwargs", None)

    def fly():
        env = gym.make("SafeTeleop/Quadrotor-v0", world="paper-wall", task="free", shield=shield, **kwargs)
        try:
            env.reset(seed=0)
            env.step(np.zeros(4, np.float32))
            env.step(np.asarray([float(min(max(a, -1e300), 1e300)) for a in action], np.float32))
        finally:
            env.close()

    with within(3 * LIMIT_S, f"gym.make(shield={shield!r}, **{kwargs!r:.200})"):
        project_errors_only(fly)


# --- bench flags -------------------------------------------------------------------------------

FLAG_VALUES = {
    "--episodes": st.sampled_from(["0", "-1", "1", str(10**30), "nan", "x", "3"]),
    "--max-time": st.sampled_from(["0", "-1", "nan", "inf", "1e308", "1e-300", "5", "x"]),
    "--episode-timeout": st.sampled_from(["0", "nan", "inf", "-5", "1e308", "2"]),
    "--workers": st.sampled_from(["-1", "0", "2", "1000000", "x"]),
    "--seed-offset": st.sampled_from(["-1", "0", str(2**64), "7"]),
    "--pilots": st.sampled_from(["straight", "", ",", "nobody", "straight,straight", "a" * 5000]),
    "--shields": st.sampled_from(["none", "fastslam,magic", "", "none,,reactive"]),
    "--worlds": st.sampled_from(["paper-wall", "/dev/zero", "/nonexistent.yaml", "", "room,atlantis"]),
    "--faults": st.sampled_from(["none", "cosmic", "", "harsh"]),
    "--split": st.sampled_from(["test", "train", "holdout"]),
    "--out": st.sampled_from(["/dev/null", "/proc/version", "OUT"]),
}


@settings(FUZZ, max_examples=80)
@given(
    flags=st.dictionaries(st.sampled_from(sorted(FLAG_VALUES)), st.none(), min_size=1, max_size=4),
    data=st.data(),
)
def test_bench_flags_are_planned_or_refused_in_one_line(tmp_path, flags, data):
    argv = ["--pilots", "straight", "--shields", "none", "--worlds", "paper-wall", "--episodes", "1"]
    for flag in flags:
        value = data.draw(FLAG_VALUES[flag], label=flag)
        argv += [flag, str(tmp_path / "out") if value == "OUT" else value]
    parser = argparse.ArgumentParser()
    cli.add_arguments(parser)
    with within(LIMIT_S, f"bench {' '.join(argv)[:300]}"):
        try:
            args = parser.parse_args(argv)
        except SystemExit as e:  # argparse's one-line usage error
            assert e.code == 2
            return
        args.episode_fn = "test_bench_fake:fake_episode"
        project_errors_only(lambda: cli.plan(args))


# --- flight logs -------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def flight_log(tmp_path_factory):
    path = tmp_path_factory.mktemp("fuzz") / "flight.jsonl"
    env = gym.make("SafeTeleop/Quadrotor-v0", world="paper-wall", task="free", shield="reactive", record=path)
    env.reset(seed=1)
    for _ in range(5):
        env.step(np.array([0.6, 0.1, 0.0, 0.0], np.float32))
    env.close()
    return path.read_bytes()


@settings(FUZZ, max_examples=150)
@given(data=st.data(), compress=st.booleans())
def test_flight_logs_with_random_damage(tmp_path, flight_log, data, compress):
    raw = bytearray(gzip.compress(flight_log, mtime=0) if compress else flight_log)
    kind = data.draw(st.sampled_from(["bytes", "bits", "truncate", "lines"]), label="damage")
    if kind == "truncate":
        raw = raw[: data.draw(st.integers(0, len(raw)), label="length")]
    elif kind == "lines" and not compress:
        lines = bytes(raw).splitlines(keepends=True)
        raw = bytearray(b"".join(data.draw(st.permutations(lines), label="order")[: len(lines) - 1]))
    else:
        for _ in range(data.draw(st.integers(1, 8), label="changes")):
            i = data.draw(st.integers(0, len(raw) - 1), label="at")
            raw[i] = (
                raw[i] ^ (1 << data.draw(st.integers(0, 7)))
                if kind == "bits"
                else data.draw(st.integers(0, 255))
            )
    path = tmp_path / ("f.jsonl.gz" if compress else "f.jsonl")
    path.write_bytes(bytes(raw))
    with within(LIMIT_S, f"read_flight_log after {kind} damage"):
        project_errors_only(lambda: read_flight_log(path))


# --- result files ------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    from safeteleop_gym.bench.episode import error_row
    from safeteleop_gym.bench.matrix import build_matrix

    out = tmp_path_factory.mktemp("fuzz-results")
    with EpisodeStore(out) as s:
        for spec in build_matrix(["straight"], ["none", "fastslam"], ["fake"], episodes=3, max_steps=200):
            row = error_row(spec, "RuntimeError: a failed episode")
            if spec.seed % 2:  # a flown episode
                row.update(error=None, traceback=None, collision=bool(spec.seed % 4), success=False, steps=12)
                row.update({k: 0.25 for k in row if k.startswith("frac_") or k == "intervention_rate"})
            s.append(row)
    return (out / EPISODES_FILE).read_bytes()


@settings(FUZZ, max_examples=100)
@given(data=st.data())
def test_result_files_with_random_damage(tmp_path, results, data):
    raw = bytearray(results)
    for _ in range(data.draw(st.integers(1, 6), label="changes")):
        i = data.draw(st.integers(0, len(raw) - 1), label="at")
        raw[i] = data.draw(st.integers(0, 255), label="byte")
    if data.draw(st.booleans(), label="cut"):
        raw = raw[: data.draw(st.integers(0, len(raw)), label="length")]
    (tmp_path / EPISODES_FILE).write_bytes(bytes(raw))
    originals = [json.loads(line) for line in results.splitlines()]
    with within(LIMIT_S, "the store on a damaged episodes.jsonl"):
        trusted, _bad = scan_rows(tmp_path / EPISODES_FILE)
        assert all(r in originals for r in trusted)  # nothing silently wrong
        with warnings.catch_warnings(), contextlib.ExitStack() as stack:
            warnings.simplefilter("ignore", RuntimeWarning)
            store = stack.enter_context(EpisodeStore(tmp_path))
            assert all(r in originals for r in store.rows)
