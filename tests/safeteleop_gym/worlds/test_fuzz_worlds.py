"""Fuzzing ``load_world``: random world specs, valid and broken, from dicts, YAML and JSON files.

Whatever it is given, ``load_world`` returns a World or raises ConfigError whose message starts
with the path of a field of the schema (never a KeyError, a numpy error or a silent NaN).
"""

from __future__ import annotations

import json
import math
import re
import string
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from safeteleop_gym.errors import ConfigError
from safeteleop_gym.worlds import World, load_world

FUZZ = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
#: A message starts with a field path, ``boxes[3].half_extents: ...`` or ``world: ...``.
FIELD_PATH = re.compile(r"^(?P<top>[^.\[:\n]+)(\[\d+\])?(\.[^.:\n]+(\[\d+\])?)*: \S")
TOP = ("world", "name", "bounds", "boxes", "cylinders", "start", "goal", "procedural")


def names_a_field(msg: str, spec: Any) -> bool:
    """The message starts with a path into the schema, or with an unknown key the spec holds."""
    m = FIELD_PATH.match(msg)
    if m is None:
        return False
    top = m.group("top")
    # An odd key is quoted in the message (``' ': unknown field``).
    return top in TOP or (isinstance(spec, dict) and (top in map(str, spec) or top in map(repr, spec)))


KEY_CHARS = string.ascii_letters + string.digits + "_- "
num = st.one_of(st.floats(-40, 40, allow_nan=False), st.integers(-40, 40))
pos = st.floats(0.05, 6)
vec3 = st.lists(num, min_size=3, max_size=3)
garbage = st.one_of(
    st.none(),
    st.booleans(),
    st.text(max_size=6),
    st.integers(-(10**20), 10**20),
    st.floats(),
    st.lists(st.floats(), max_size=5),
    st.dictionaries(st.text(KEY_CHARS, min_size=1, max_size=4), st.integers(), max_size=3),
    st.just("1e-1"),
    st.just([1, 2]),
    st.just([math.nan, 0, 0]),
    st.just([math.inf, 0, 0]),
)

box = st.fixed_dictionaries(
    {"center": vec3, "half_extents": st.lists(pos, min_size=3, max_size=3)},
    optional={"yaw": st.floats(-4, 4)},
)
cylinder = st.fixed_dictionaries({"center": vec3, "radius": pos, "height": pos})
interval = st.tuples(st.integers(0, 4), st.integers(0, 4)).map(sorted)
length = st.tuples(pos, pos).map(sorted)
region = st.fixed_dictionaries(
    {
        "min": st.lists(st.floats(-20, 5), min_size=2, max_size=2),
        "max": st.lists(st.floats(0, 25), min_size=2, max_size=2),
    }
)
attempts = st.integers(1, 30)
procedural = st.one_of(
    st.fixed_dictionaries(
        {"generator": st.just("clutter")},
        optional={
            "boxes": st.fixed_dictionaries({}, optional={"count": interval}),
            "cylinders": st.fixed_dictionaries({}, optional={"count": interval}),
            "min_gap": st.floats(0, 3),
            "clear_radius": st.floats(0, 4),
            "max_attempts": st.integers(1, 50),
        },
    ),
    st.fixed_dictionaries(
        {"generator": st.just("forest")},
        optional={
            "count": interval,
            "radius": length,
            "gap": length,
            "region": region,
            "start_region": region,
            "max_attempts": attempts,
        },
    ),
    st.fixed_dictionaries(
        {"generator": st.just("walls")},
        optional={
            "walls": interval.map(lambda r: [max(r[0], 1), max(r[1], 1)]),
            "spacing": pos,
            "door": st.fixed_dictionaries({}, optional={"width": length, "height": length}),
            "yaw": st.tuples(st.floats(-1, 0), st.floats(0, 1)).map(list),
            "max_attempts": attempts,
        },
    ),
    st.fixed_dictionaries(
        {"generator": st.just("corridors")},
        optional={
            "shape": st.lists(st.sampled_from(["L", "T", "zigzag"]), min_size=1),
            "width": length,
            "legs": length,
            "turn": st.tuples(st.floats(0, 45), st.floats(45, 90)).map(list),
            "ceiling": st.floats(0, 1),
            "max_attempts": attempts,
        },
    ),
    st.fixed_dictionaries(
        {"generator": st.just("overhangs")},
        optional={
            "width": length,
            "items": interval.map(lambda r: [max(r[0], 1), max(r[1], 1)]),
            "kinds": st.lists(st.sampled_from(["beam", "shelf", "ceiling"]), min_size=1),
            "goal_region": region,
            "max_attempts": attempts,
        },
    ),
)


@st.composite
def world_specs(draw) -> dict[str, Any]:
    """A spec that is often valid: bounds around the origin, the start near it."""
    lo = draw(st.lists(st.floats(-20, 0), min_size=3, max_size=3))
    hi = draw(st.lists(st.floats(0.5, 25), min_size=3, max_size=3))
    start = [draw(st.floats(a, b)) for a, b in zip(lo, hi, strict=True)]
    spec: dict[str, Any] = {"bounds": {"min": lo, "max": hi}, "start": {"position": start}}
    if draw(st.booleans()):
        spec["start"]["yaw"] = draw(st.floats(-7, 7))
    if draw(st.booleans()):
        spec["boxes"] = draw(st.lists(box, max_size=4))
    if draw(st.booleans()):
        spec["cylinders"] = draw(st.lists(cylinder, max_size=3))
    if draw(st.booleans()):
        spec["goal"] = {"position": [draw(st.floats(a, b)) for a, b in zip(lo, hi, strict=True)]}
        if draw(st.booleans()):
            spec["goal"]["radius"] = draw(st.floats(0.1, 3))
    if draw(st.booleans()):
        spec["name"] = draw(st.text(min_size=1, max_size=8))
    if draw(st.integers(0, 3)) == 0:
        spec["procedural"] = draw(procedural)
    return spec


def _mutate(draw, node: Any, depth: int = 0) -> Any:
    """Break ``node`` in one place: replace a value, drop or add a key, shorten a list."""
    if isinstance(node, dict) and node and depth < 4 and draw(st.integers(0, 3)):
        key = draw(st.sampled_from(sorted(node, key=str)))
        out = dict(node)
        action = draw(st.sampled_from(["descend", "descend", "drop", "add"]))
        if action == "drop":
            del out[key]
        elif action == "add":
            out[draw(st.sampled_from(["colour", "Bounds", "center ", "yaw2", 3]))] = 1
        else:
            out[key] = _mutate(draw, node[key], depth + 1)
        return out
    if isinstance(node, list) and node and depth < 4 and draw(st.integers(0, 3)):
        i = draw(st.integers(0, len(node) - 1))
        out = list(node)
        if draw(st.booleans()):
            out[i] = _mutate(draw, node[i], depth + 1)
        else:
            del out[i]
        return out
    return draw(garbage)


@st.composite
def broken_specs(draw) -> Any:
    spec = draw(world_specs())
    for _ in range(draw(st.integers(1, 3))):
        spec = _mutate(draw, spec)
    return spec


def _check(spec: Any) -> World | None:
    """Load ``spec``; a World, or None after a ConfigError with a field-path message."""
    try:
        world = load_world(spec)
    except ConfigError as e:
        msg = str(e)
        assert names_a_field(msg, spec), f"message does not start with a field path: {msg!r}"
        assert len(msg) < 600 and "Traceback" not in msg
        return None
    assert isinstance(world, World)
    assert np.all(np.isfinite(world.bounds_min)) and np.all(world.bounds_min < world.bounds_max)
    assert np.isfinite(world.start.position).all() and math.isfinite(world.start.yaw)
    if world.is_procedural:
        try:
            world = world.realize(0)
        except ConfigError as e:  # a generator that cannot place its obstacles says so
            assert names_a_field(str(e), spec), str(e)
            return None
    d = float(world.distance(world.start.position))
    assert d > 0 and not math.isnan(d)  # the start is outside every obstacle
    return world


@FUZZ
@given(world_specs())
def test_plausible_specs_load_or_name_the_bad_field(spec):
    _check(spec)


@FUZZ
@given(broken_specs())
def test_broken_specs_raise_config_error_naming_a_field(spec):
    _check(spec)


@FUZZ
@given(st.one_of(garbage, st.lists(garbage, max_size=3)))
def test_anything_at_all_is_a_config_error_or_a_world(spec):
    if isinstance(spec, str) and spec:
        spec = f"no-such-preset-{abs(hash(spec))}"  # not a path on this machine
    _check(spec)


@settings(max_examples=60, deadline=None)
@given(st.one_of(world_specs(), broken_specs()), st.sampled_from([".yaml", ".json"]), st.booleans())
def test_world_files_load_or_name_the_field_and_the_file(spec, suffix, corrupt):
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / f"w{suffix}"
        try:
            text = json.dumps(spec) if suffix == ".json" else yaml.safe_dump(spec)
        except (TypeError, ValueError, yaml.YAMLError):
            return  # not representable in the format: nothing to load
        if corrupt:
            text = text[: len(text) // 2] + "\x00{[" + text[len(text) // 2 :]
        path.write_text(text, encoding="utf-8")
        try:
            load_world(path)
        except ConfigError as e:
            msg = str(e)
            assert names_a_field(msg, spec), msg
            assert str(path) in msg or msg.startswith("world:"), msg


def test_an_empty_unknown_key_is_named_readably():
    """Found by the fuzzer: ``{"": 0}`` once gave the message ``": unknown field; ..."``."""
    with pytest.raises(ConfigError) as e:
        load_world({"": 0, "bounds": {"min": [0, 0, 0], "max": [1, 1, 1]}, "start": {"position": [0.5] * 3}})
    assert names_a_field(str(e.value), {}) or str(e.value).startswith("''"), str(e.value)
