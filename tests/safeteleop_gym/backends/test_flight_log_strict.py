"""Flight logs refuse to overwrite, read strictly (line and field named), and replay into their world."""

from __future__ import annotations

import gzip
import json
import os
import re

import gymnasium as gym
import numpy as np
import pytest

import safeteleop_gym  # noqa: F401 - registers the env
from safeteleop_gym.backends.flight_log import MAX_LINE_BYTES, read_flight_log
from safeteleop_gym.backends.replay import replay_episode
from safeteleop_gym.errors import ConfigError, FlightLogError

MAKE = {"world": "paper-wall", "task": "free"}


@pytest.fixture(scope="module")
def log_lines(tmp_path_factory):
    """The lines of a recorded 4-step flight (a header, a reset, 4 steps), shield on."""
    path = tmp_path_factory.mktemp("log") / "flight.jsonl"
    env = gym.make("SafeTeleop/Quadrotor-v0", shield="reactive", record=path, **MAKE)
    env.reset(seed=2)
    for _ in range(4):
        env.step(np.array([0.5, 0.0, 0.0, 0.0], np.float32))
    env.close()
    return path.read_text().splitlines()


def write(path, lines):
    path.write_text("".join(line + "\n" for line in lines))
    return path


def test_record_refuses_an_existing_file_unless_told(tmp_path, log_lines):
    path = write(tmp_path / "kept.jsonl", log_lines)
    with pytest.raises(
        ConfigError, match="exists; choose another path, or replace it with record_overwrite=True"
    ):
        gym.make("SafeTeleop/Quadrotor-v0", record=path, **MAKE)
    assert path.read_text().splitlines() == log_lines
    env = gym.make("SafeTeleop/Quadrotor-v0", record=path, record_overwrite=True, **MAKE)
    env.reset(seed=0)
    env.close()
    assert len(read_flight_log(path).episodes[0].frames) == 1


def test_record_never_overwrites_the_log_being_replayed(tmp_path, log_lines):
    path = write(tmp_path / "replayed.jsonl", log_lines)
    link = tmp_path / "link.jsonl"
    os.symlink(path, link)
    for target in (path, link):
        with pytest.raises(ConfigError, match="is the flight log being replayed"):
            gym.make(
                "SafeTeleop/Quadrotor-v0",
                backend="replay",
                backend_kwargs={"path": path},
                record=target,
                record_overwrite=True,
                **MAKE,
            )
    assert path.read_text().splitlines() == log_lines


def mutate(lines, index, change):
    record = json.loads(lines[index])
    change(record)
    out = list(lines)
    out[index] = json.dumps(record)
    return out


def _set(path, value):
    def change(record):
        *parents, last = path
        for key in parents:
            record = record[key]
        record[last] = value

    return change


def _drop(key):
    return lambda record: record.pop(key)


MUTATIONS = [
    # (line index, change, message)
    (0, _set(("version",), 2), "line 1: version 2, expected 1"),
    (0, _set(("dt",), -1), "line 1: dt: must be a positive number"),
    (0, _set(("layout", "names"), "front"), "line 1: layout.names: must be a list of strings"),
    (0, _set(("layout", "fov"), [1.0]), "line 1: layout.fov: must be a list of 6 numbers"),
    (0, _drop("layout"), "line 1: layout: missing"),
    (1, _set(("type",), "jump"), "line 2: type: must be 'reset' or 'step'"),
    (1, _set(("episode",), 3), "line 2: episode: expected 0 (the next episode), got 3"),
    (1, _set(("seed",), "seven"), "line 2: seed: must be an integer or null"),
    (2, _drop("frame"), "line 3: frame: missing"),
    (2, _set(("frame", "sonar_range"), [1.0, 2.0]), "line 3: frame.sonar_range: must be a list of 6 numbers"),
    (2, _set(("frame", "sonar_range", 3), "far"), "line 3: frame.sonar_range[3]: must be a number"),
    (2, _set(("frame", "sonar_status", 0), 7), "line 3: frame.sonar_status[0]: must be 0, 1 or 2"),
    (2, _set(("frame", "attitude"), None), "line 3: frame.attitude: must be a list of 3 numbers"),
    (2, _set(("pilot_action",), [1, 2, 3]), "line 3: pilot_action: must be a list of 4 numbers"),
    (2, _set(("step",), 5), "line 3: step: expected 1 (the next step), got 5"),
    (2, _set(("episode",), 1), "line 3: episode: expected 0 (the current episode), got 1"),
    (2, _set(("terminated",), "no"), "line 3: terminated: must be true or false"),
    (2, _set(("shield",), {"lvl": "none"}), "line 3: shield.level: must be a string"),
    (2, _set(("shield",), [1]), "line 3: shield: must be an object"),
    (2, _set(("truth", "position"), [1, 2]), "line 3: truth.position: must be a list of 3 numbers"),
    (2, _set(("reward",), {"r": 1}), "line 3: reward: must be a number"),
    (3, lambda record: record.clear(), "line 4: type: missing"),
]


@pytest.mark.parametrize(("index", "change", "message"), MUTATIONS)
def test_a_corrupted_field_is_named_with_its_line(tmp_path, log_lines, index, change, message):
    path = write(tmp_path / "bad.jsonl", mutate(log_lines, index, change))
    with pytest.raises(FlightLogError, match="^" + re.escape(f"flight log '{path}' {message}")):
        read_flight_log(path)


@pytest.mark.parametrize(
    ("damage", "message"),
    [
        (lambda lines: [lines[0], "{not json", *lines[1:]], "line 2: not JSON"),
        (lambda lines: [lines[0], lines[1].replace("0.", "NaN", 1), *lines[2:]], "line 2: not JSON"),
        (lambda lines: [lines[0], "[" * 100_000, *lines[1:]], "line 2: (nested too deeply|not JSON)"),
        (
            lambda lines: [lines[0], lines[2], lines[1], *lines[3:]],
            "line 2: episode: expected 0|line 2: type",
        ),
        (lambda lines: [lines[0], lines[1], *lines[3:]], "line 3: step: expected 1 .*, got 2"),
        (lambda lines: lines[1:], "line 1: not a safeteleop-flight-log header"),
        (
            lambda lines: [lines[0], "x" * (MAX_LINE_BYTES + 5), *lines[1:]],
            f"line 2: longer than {MAX_LINE_BYTES}",
        ),
        (lambda lines: [], "line 1: holds no complete header line"),
    ],
)
def test_damaged_lines_are_reported(tmp_path, log_lines, damage, message):
    path = write(tmp_path / "bad.jsonl", damage(log_lines))
    with pytest.raises(FlightLogError, match=message):
        read_flight_log(path)


def test_bytes_that_are_not_text_and_broken_gzip_are_reported(tmp_path, log_lines):
    raw = ("\n".join(log_lines) + "\n").encode()
    path = tmp_path / "latin.jsonl"
    path.write_bytes(raw.replace(b'"step"', b'"st\xe9p"', 1))
    with pytest.raises(FlightLogError, match="line 3: not UTF-8 text"):
        read_flight_log(path)
    packed = gzip.compress(raw)
    flipped = bytearray(packed)
    flipped[len(flipped) // 2] ^= 0x40
    (tmp_path / "flip.jsonl.gz").write_bytes(bytes(flipped))
    with pytest.raises(FlightLogError, match="flip.jsonl.gz' line"):
        read_flight_log(tmp_path / "flip.jsonl.gz")
    (tmp_path / "plain.jsonl.gz").write_bytes(raw)
    with pytest.raises(FlightLogError, match="line 1: cannot read it"):
        read_flight_log(tmp_path / "plain.jsonl.gz")
    # A gzip stream cut short (the recorder killed): the complete lines are read, with a warning.
    (tmp_path / "cut.jsonl.gz").write_bytes(packed[: len(packed) - 12])
    with pytest.warns(RuntimeWarning, match="cut short"):
        log = read_flight_log(tmp_path / "cut.jsonl.gz")
    assert log.episodes[0].steps <= 4


def test_a_fifo_or_a_directory_is_refused_without_blocking(tmp_path):
    fifo = tmp_path / "pipe.jsonl"
    os.mkfifo(fifo)
    with pytest.raises(FlightLogError, match="not a regular file"):
        read_flight_log(fifo)
    with pytest.raises(FlightLogError, match="is a directory"):
        read_flight_log(tmp_path)
    with pytest.raises(FlightLogError, match="No such file"):
        read_flight_log(tmp_path / "missing.jsonl")


def test_a_replay_into_another_world_says_so(tmp_path, log_lines):
    path = write(tmp_path / "flight.jsonl", log_lines)
    with pytest.raises(
        ConfigError, match=r"^world: episode 0 of .* was flown in world paper-wall \(\w+\), not in room"
    ):
        replay_episode(path, shield="reactive", world="room", task="free")
    assert replay_episode(path, shield="reactive", **MAKE)["mismatches"] == []


def test_a_recording_onto_a_full_disk_is_one_error_and_closes_the_env(monkeypatch):
    closed = []
    from safeteleop_gym.backends.sim import SimBackend

    original = SimBackend.close
    monkeypatch.setattr(SimBackend, "close", lambda self: (closed.append(self), original(self)))
    with pytest.raises(
        FlightLogError, match="^flight log '/dev/full': cannot write: No space left on device$"
    ):
        gym.make("SafeTeleop/Quadrotor-v0", record="/dev/full", record_overwrite=True, **MAKE)
    assert len(closed) == 1
