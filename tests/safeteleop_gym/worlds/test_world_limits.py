"""World input is bounded: every attack on a world file or dict ends in a ConfigError, quickly.

Each case here once gave a raw exception (OverflowError, RecursionError, MemoryError) or a hang
(an error message that expanded every YAML alias; a FIFO opened for reading). Each runs under a
time limit, so a hang is a failure.
"""

from __future__ import annotations

import json
import os
import re
from pathlib import Path

import pytest
from conftest import within

from safeteleop_gym import documents
from safeteleop_gym.errors import ConfigError
from safeteleop_gym.worlds import load_world
from safeteleop_gym.worlds.schema import MAX_OBSTACLES

BASE = {"bounds": {"min": [0, 0, 0], "max": [10, 10, 4]}, "start": {"position": [1, 1, 1.5]}}
LIMIT_S = 2.0


def with_(**fields) -> dict:
    return {**BASE, **fields}


def refused(spec, match: str) -> str:
    with within(LIMIT_S, "load_world"), pytest.raises(ConfigError, match=match) as e:
        load_world(spec)
    msg = str(e.value)
    assert "\n" not in msg and len(msg) < 400, msg
    assert msg.count("world:") <= 1, f"said twice: {msg}"
    return msg


@pytest.mark.parametrize("big", [10**309, -(10**400), 10**5000], ids=["1e309", "-1e400", "5000-digits"])
def test_integers_beyond_the_float_range_are_not_finite(big):
    refused(with_(start={"position": [big, 1, 1.5]}), r"^start\.position: must be 3 finite numbers")
    refused(with_(start={"position": [1, 1, 1.5], "yaw": big}), r"^start\.yaw: must be finite")
    box = {"center": [5, 5, 1], "half_extents": [1, 1, big]}
    refused(with_(boxes=[box]), r"^boxes\[0\]\.half_extents: ")


def test_a_list_that_contains_itself_is_refused():
    loop: list = [1, 2]
    loop.append(loop)
    refused(with_(boxes=[{"center": loop, "half_extents": [1, 1, 1]}]), "contains itself")


def test_deep_nesting_is_refused():
    deep: list = []
    inner = deep
    for _ in range(100_000):
        inner.append([])
        inner = inner[0]
    refused(with_(boxes=deep), "nested deeper than")


def test_coordinates_and_sizes_stay_physical():
    refused(
        with_(bounds={"min": [0, 0, 0], "max": [1e308, 10, 4]}), r"^bounds\.max: coordinates must lie within"
    )
    refused(
        with_(cylinders=[{"center": [5, 5, 1], "radius": 1e-300, "height": 2}]), r"^cylinders\[0\]\.radius"
    )
    refused(with_(boxes=[{"center": [5, 5, 1], "half_extents": [1, 1e300, 1]}]), r"^boxes\[0\]\.half_extents")


def test_too_many_obstacles_are_refused():
    box = {"center": [9, 9, 1], "half_extents": [0.1, 0.1, 0.1]}
    refused(with_(boxes=[box] * (MAX_OBSTACLES + 1)), f"more than the {MAX_OBSTACLES} obstacles")


def nested_anchors(levels: int, fan: int = 3) -> str:
    """``start.position`` as ``levels`` nested anchors, each aliased ``fan`` times: small text, an
    expansion of ``3 * fan**levels`` numbers (the attack's 581-byte world had 16 levels)."""
    node = "&a0 [1, 2, 3]"
    for k in range(1, levels + 1):
        node = f"&a{k} [{node}" + f", *a{k - 1}" * (fan - 1) + "]"
    return "bounds: {min: [0, 0, 0], max: [10, 10, 4]}\nstart:\n  position: " + node + "\n"


def test_nested_yaml_anchors_are_refused_without_expanding_them(tmp_path: Path):
    f = tmp_path / "anchors.yaml"
    f.write_text(nested_anchors(16))
    assert f.stat().st_size < 700
    refused(f, "aliases are expanded")
    f.write_text(nested_anchors(4))  # 243 numbers: a plain type error, named and short
    assert "start.position: must be 3 numbers" in refused(f, "start.position")


def test_billion_laughs_and_self_referencing_aliases(tmp_path: Path):
    lol = ['a0: &a0 ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]']
    lol += [f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 9) + "]" for i in range(1, 10)]
    f = tmp_path / "lol.yaml"
    f.write_text("\n".join(lol) + "\n")
    refused(f, "aliases are expanded")
    f.write_text("bounds: &b {min: [0, 0, 0], max: *b}\nstart: {position: [1, 1, 1]}\n")
    refused(f, "contains it")


def test_deep_and_odd_yaml_and_json(tmp_path: Path):
    f = tmp_path / "w.yaml"
    f.write_text("bounds: " + "[" * 5000 + "]" * 5000 + "\n")
    refused(f, "not valid YAML|nested deeper")
    f.write_text(f"bounds: {{min: [0, 0, 0], max: [10, 10, {'9' * 5000}]}}\nstart: {{position: [1, 1, 1]}}\n")
    refused(f, "cannot be read|must be")
    j = tmp_path / "w.json"
    j.write_text('{"bounds": ' + "[" * 100_000 + "]" * 100_000 + "}")
    refused(j, "nested deeper|not valid JSON")
    j.write_text(json.dumps(BASE).replace("1.5", "NaN"))
    refused(j, "not valid JSON")
    j.write_text(json.dumps(BASE).replace("1.5", "9" * 5000))
    refused(j, "not valid JSON")


def test_files_that_are_not_regular_are_refused_without_blocking(tmp_path: Path):
    fifo = tmp_path / "pipe.yaml"
    os.mkfifo(fifo)
    refused(fifo, "not a regular file")  # opening it for reading used to wait for a writer
    zero = tmp_path / "zero.yaml"
    zero.symlink_to("/dev/zero")
    refused(zero, "not a regular file")
    folder = tmp_path / "dir.yaml"
    folder.mkdir()
    refused(folder, "is a directory")


def test_large_and_binary_files_are_refused(tmp_path: Path):
    big = tmp_path / "big.yaml"
    big.write_text("# " + "x" * documents.MAX_FILE_BYTES + "\n")
    refused(big, "more than the")
    binary = tmp_path / "bin.yaml"
    binary.write_bytes(b"bounds: \xff\xfe\n")
    refused(binary, "not UTF-8")


def test_plain_data_limits_are_generous_for_real_worlds():
    w = load_world(with_(boxes=[{"center": [5, 5, 1], "half_extents": [0.2, 0.2, 1]}] * 100))
    assert len(w.boxes) == 100


@pytest.mark.parametrize(("field", "where"), [("start", "start.yaw"), ("box", "boxes[0].yaw")])
def test_a_yaw_beyond_two_turns_is_refused(field, where):
    spec = {
        "bounds": {"min": [-2, -10, 0], "max": [30, 10, 4]},
        "boxes": [
            {"center": [20, 0, 2], "half_extents": [0.1, 10, 2], "yaw": 90.0 if field == "box" else 0.0}
        ],
        "start": {"position": [0, 0, 1.5], "yaw": 90.0 if field == "start" else 3.0},
    }
    with pytest.raises(
        ConfigError, match=rf"^{re.escape(where)}: must be an angle within \+-12.57 rad .*in degrees\?"
    ):
        load_world(spec)
