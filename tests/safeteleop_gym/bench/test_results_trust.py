"""Results that verify themselves: rows checked (schema and checksum) when read, untrusted lines set
aside and their episodes flown again, the summary refusing a store it cannot trust, and a full disk
ending with one clear line and nothing half-written."""

from __future__ import annotations

import argparse
import csv
import errno
import json
import os
import re
import types

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_bench_fake import fake_episode

from safeteleop_gym.bench import cli
from safeteleop_gym.bench import store as store_module
from safeteleop_gym.bench.atomic_file import replace_atomically
from safeteleop_gym.bench.matrix import build_matrix
from safeteleop_gym.bench.row_schema import check_row, checksum, with_checksum
from safeteleop_gym.bench.runner import call_safely
from safeteleop_gym.bench.store import EPISODES_FILE, REJECTED_FILE, EpisodeStore, scan_rows, trusted_rows
from safeteleop_gym.errors import ConfigError

SPECS = build_matrix(["straight"], ["none", "fastslam"], ["fake"], episodes=3, max_steps=200)
FLAGS = ["--pilots", "straight", "--shields", "none,fastslam", "--worlds", "paper-wall", "--episodes", "3"]


@pytest.fixture(scope="module")
def rows():
    return [call_safely(fake_episode, s) for s in SPECS]


def written(tmp_path, rows):
    with EpisodeStore(tmp_path) as s:
        for r in rows:
            s.append(r)
    return tmp_path / EPISODES_FILE


def test_a_stored_row_carries_a_checksum_of_its_fields(tmp_path, rows):
    path = written(tmp_path, rows)
    stored = [json.loads(line) for line in path.read_text().splitlines()]
    assert all(r["checksum"] == checksum(r) and r["checksum"].startswith("sha256:") for r in stored)
    assert trusted_rows(path) == stored


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda r: r.pop("key"), "key: must be a non-empty string, got '<missing>'"),
        (lambda r: r.update(kuy=r.pop("key")), "key: must be a non-empty string"),
        (lambda r: r.pop("shield"), "shield: must be a non-empty string"),
        (lambda r: r.update(seed=-1), "seed: must be an integer >= 0, got -1"),
        (lambda r: r.update(seed=4), "key: 'straight|none|fake|none|0' is not the key of its fields"),
        (lambda r: r.update(collision="yes"), "collision: must be true or false, got 'yes'"),
        (lambda r: r.update(collision=None), "collision: must be true or false, got None"),
        (lambda r: r.update(intervention_rate=1.5), "intervention_rate: must be a number in [0, 1], got 1.5"),
        (lambda r: r.update(steps=2.5), "steps: must be an integer >= 0, got 2.5"),
        (lambda r: r.update(error=7), "error: must be a string or null, got 7"),
    ],
)
def test_a_row_that_fails_its_schema_names_the_field(rows, change, message):
    row = dict(rows[0])
    change(row)
    with pytest.raises(ValueError, match="^" + re.escape(message)):
        check_row(with_checksum(row))


def test_a_changed_value_fails_its_checksum(rows):
    row = with_checksum(rows[0])
    row["collision"] = not row["collision"]
    with pytest.raises(ValueError, match="^checksum: .* does not match the row's fields"):
        check_row(row)
    del row["checksum"]
    with pytest.raises(ValueError, match="^checksum: missing"):
        check_row(row)


def test_a_renamed_key_is_set_aside_and_its_episode_flown_again(tmp_path, capsys):
    """The attack's one-bit flip: ``"key"`` -> ``"kuy"`` once made an episode vanish (n = 5, exit 0)."""
    out = tmp_path / "out"
    argv = [
        *FLAGS,
        "--episode-fn",
        "test_bench_fake:fake_episode",
        "--out",
        str(out),
        "--no-plots",
        "--no-progress",
    ]
    assert _run(argv) == 0
    path = out / EPISODES_FILE
    lines = path.read_text().splitlines()
    path.write_text("\n".join([*lines[:2], lines[2].replace('"key"', '"kuy"', 1), *lines[3:]]) + "\n")
    capsys.readouterr()
    with pytest.raises(ConfigError, match=r"cannot be trusted: line 3: key: must be a non-empty string"):
        trusted_rows(path)
    assert _run(argv) == 0
    err = capsys.readouterr().err
    assert "set aside 1 unreadable or untrusted line(s) in episodes.rejected.jsonl (line 3: key:" in err
    assert "5 already in" in err and "running 1 " in err
    assert len(trusted_rows(path)) == 6
    with (out / "summary.csv").open() as f:
        assert sum(int(c["n"]) for c in csv.DictReader(f)) == 6
    (rejected,) = [json.loads(line) for line in (out / REJECTED_FILE).read_text().splitlines()]
    assert rejected["line"] == 3 and '"kuy"' in rejected["text"]


@settings(max_examples=60, deadline=2000)
@given(data=st.data())
def test_any_bit_flip_loses_no_row_and_counts_no_wrong_one(tmp_path_factory, rows, data):
    path = written(tmp_path_factory.mktemp("flip"), rows)
    original = path.read_bytes()
    lines = original.splitlines(keepends=True)
    index = data.draw(st.integers(0, len(original) - 1), label="byte")
    bit = data.draw(st.integers(0, 7), label="bit")
    flipped = bytearray(original)
    flipped[index] ^= 1 << bit
    path.write_bytes(bytes(flipped))
    trusted, bad = scan_rows(path)
    originals = [json.loads(line) for line in lines]
    # Nothing silently wrong: a trusted row is exactly one that was written (a flip that leaves the
    # values unchanged, e.g. a last digit beyond a float's precision, leaves the row right too).
    assert all(r in originals for r in trusted)
    assert len({r["key"] for r in trusted}) == len(trusted)
    # Nothing lost: every row not trusted is a reported line (two if a newline was flipped away).
    assert len(trusted) + len(bad) >= len(lines) - 1 and len(bad) >= (len(trusted) < len(lines))


def test_the_summary_refuses_a_store_it_cannot_trust(tmp_path, rows):
    path = written(tmp_path, rows)
    lines = path.read_text().splitlines()
    lines[1] = lines[1].replace('"steps":', '"steps":1', 1)
    lines[4] = lines[4][:30]
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(ConfigError) as e:
        trusted_rows(path)
    message = str(e.value)
    assert message.startswith(f"summary: {path} cannot be trusted: line 2: checksum:")
    assert "line 5: not JSON" in message and "Nothing is summarised" in message


def test_an_episode_function_returning_a_bad_row_is_an_error_row():
    spec = SPECS[0]
    assert "RowError" in call_safely(lambda s: {"pilot": "x"}, spec)["error"]
    other = call_safely(fake_episode, SPECS[1])
    assert "is another episode's" in call_safely(lambda s: other, spec)["error"]
    assert call_safely(lambda s: [1, 2], spec)["error"].startswith("RowError: ")


def _full_disk_after(writes: int):
    calls = {"n": 0}

    def write(fd, data):
        calls["n"] += 1
        if calls["n"] > writes:
            os.write(fd, bytes(data)[:10])  # part of the line reaches the disk, then it is full
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return os.write(fd, data)

    return types.SimpleNamespace(**{**vars(os), "write": write})


def test_a_full_disk_is_one_line_and_leaves_no_half_row(tmp_path, monkeypatch, capsys):
    out = tmp_path / "out"
    monkeypatch.setattr(store_module, "os", _full_disk_after(2))
    argv = [*FLAGS, "--episode-fn", "test_bench_fake:fake_episode", "--workers", "0", "--out", str(out)]
    assert _run([*argv, "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith(
        f"safeteleop bench: error: out: cannot write {out / EPISODES_FILE}: No space left"
    )
    assert "the 2 episodes written before are kept, run the same command again to resume" in err[-1]
    assert "Traceback" not in "\n".join(err)
    assert len(trusted_rows(out / EPISODES_FILE)) == 2  # no half row
    assert sorted(p.name for p in out.iterdir()) == [".episodes.lock", EPISODES_FILE]
    monkeypatch.undo()
    assert _run([*argv, "--no-progress", "--no-plots"]) == 0
    assert len(trusted_rows(out / EPISODES_FILE)) == 6


def test_an_output_is_replaced_whole_or_not_at_all(tmp_path):
    path = tmp_path / "summary.md"
    path.write_text("old")

    def fails(tmp):
        tmp.write_text("half")
        raise OSError(errno.ENOSPC, "No space left on device")

    with pytest.raises(OSError):
        replace_atomically(path, fails)
    assert path.read_text() == "old" and [p.name for p in tmp_path.iterdir()] == ["summary.md"]
    replace_atomically(path, lambda tmp: tmp.write_text("new"))
    assert path.read_text() == "new"


def _run(argv) -> int:
    parser = argparse.ArgumentParser()
    cli.add_arguments(parser)
    return cli.run(parser.parse_args(argv))
