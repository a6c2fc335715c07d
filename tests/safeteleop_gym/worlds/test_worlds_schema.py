"""load_world: presets, files, round trips and validation messages that name the field."""

from __future__ import annotations

import copy
import json
import re
from pathlib import Path

import numpy as np
import pytest
import yaml

from safeteleop_gym.errors import ConfigError
from safeteleop_gym.worlds import Box, Cylinder, Goal, Pose, World, load_world, world_names
from safeteleop_gym.worlds.families import FAMILIES, family_of

BASE = {
    "bounds": {"min": [-2, -10, 0], "max": [30, 10, 4]},
    "boxes": [
        {"center": [20, 0, 2], "half_extents": [0.1, 10, 2], "yaw": 0.0},
        {"center": [10, 5, 1], "half_extents": [1, 1, 1]},
        {"center": [10, -5, 1], "half_extents": [1, 1, 1], "yaw": 0.5},
        {"center": [5, 5, 1], "half_extents": [0.5, 0.5, 1]},
    ],
    "cylinders": [{"center": [8, 3, 2], "radius": 0.3, "height": 4}],
    "start": {"position": [0, 0, 1.5], "yaw": 0.0},
    "goal": {"position": [15, 0, 1.5], "radius": 1.0},
}


def edited(path: str, value=None, delete: bool = False) -> dict:
    """BASE with the field at dotted ``path`` (``boxes.3.half_extents``) set or deleted."""
    d = copy.deepcopy(BASE)
    *head, last = path.split(".")
    node = d
    for key in head:
        node = node[int(key)] if key.isdigit() else node[key]
    if delete:
        del node[last]
    elif last.isdigit():
        node[int(last)] = value
    else:
        node[last] = value
    return d


def test_base_is_valid() -> None:
    w = load_world(BASE)
    assert w.name == "custom"
    assert len(w.boxes) == 4 and len(w.cylinders) == 1
    np.testing.assert_array_equal(w.bounds_min, [-2, -10, 0])
    assert w.boxes[2].yaw == 0.5 and w.boxes[1].yaw == 0.0
    assert w.goal is not None and w.goal.radius == 1.0


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        (edited("boxes.3.half_extents", [1, -2, 3]), "boxes[3].half_extents: must be 3 positive numbers"),
        (edited("boxes.3.half_extents", [1, 2]), "boxes[3].half_extents: must be 3 positive numbers"),
        (
            edited("boxes.0.colour", "red"),
            "boxes[0].colour: unknown field; expected center, half_extents, yaw",
        ),
        (edited("boxes.1.center", [10, float("nan"), 1]), "boxes[1].center: must be 3 finite numbers"),
        (edited("boxes.1.yaw", float("inf")), "boxes[1].yaw: must be finite"),
        (edited("boxes.1.yaw", "0.5"), "boxes[1].yaw: must be a number"),
        (edited("boxes.1.yaw", True), "boxes[1].yaw: must be a number"),
        (edited("boxes.2.center", delete=True), "boxes[2].center: required field missing"),
        (edited("boxes.2", [1, 2, 3]), "boxes[2]: must be a mapping"),
        (edited("boxes", {"a": 1}), "boxes: must be a list"),
        (edited("cylinders.0.radius", 0), "cylinders[0].radius: must be a positive number"),
        (edited("cylinders.0.height", -1), "cylinders[0].height: must be a positive number"),
        (edited("cylinders.0.height", delete=True), "cylinders[0].height: required field missing"),
        (edited("bounds.max", [30, 10, 0]), "bounds: min must be below max on every axis"),
        (edited("bounds.min", [-2, -10]), "bounds.min: must be 3 numbers"),
        (edited("bounds", delete=True), "bounds: required field missing"),
        (edited("start.position", [40, 0, 1.5]), "start.position: [40, 0, 1.5] lies outside bounds"),
        (edited("start.position", [10, 5, 1.5]), "start.position: inside boxes[1]"),
        (edited("start.position", [5.2, 5.2, 0.5]), "start.position: inside boxes[3]"),
        (edited("start.position", [8, 3.1, 1]), "start.position: inside cylinders[0]"),
        (edited("start.position", [0, 0, 0]), "start.position: [0, 0, 0] is not above the floor"),
        (edited("start.pos", [0, 0, 1]), "start.pos: unknown field; expected position, yaw"),
        (edited("goal.position", [15, 0, 9]), "goal.position: [15, 0, 9] lies outside bounds"),
        (edited("goal.position", [20, 3, 1]), "goal.position: inside boxes[0]"),
        (edited("goal.radius", 0), "goal.radius: must be a positive number"),
        (edited("wind", 3), "wind: unknown field; expected name, bounds, boxes, cylinders, start, goal"),
        (edited("name", ""), "name: must be a non-empty string"),
        (edited("procedural", {"generator": "maze"}), "procedural.generator: unknown generator 'maze'"),
        (
            edited("procedural", {"generator": "clutter", "boxes": {"count": [5, 2]}}),
            "procedural.boxes.count: min must not exceed max",
        ),
        (
            edited("procedural", {"generator": "clutter", "boxes": {"count": 2.5}}),
            "procedural.boxes.count: must be an integer",
        ),
        (
            edited("procedural", {"generator": "clutter", "cylinders": {"radius": [0, 1]}}),
            "procedural.cylinders.radius: must be [min, max] of positive numbers",
        ),
        (
            edited(
                "procedural",
                {"generator": "clutter", "boxes": {"half_extents": {"min": [1, 1, 1], "max": [2, 0.5, 2]}}},
            ),
            "procedural.boxes.half_extents: min must not exceed max",
        ),
        (
            edited("procedural", {"generator": "clutter", "min_gap": -1}),
            "procedural.min_gap: must be a non-negative number",
        ),
        (
            edited("procedural", {"generator": "clutter", "region": {"min": [0, 0], "max": [50, 5]}}),
            "procedural.region: [0, 0]..[50, 5] lies outside the bounds' xy",
        ),
        (edited("procedural", {"generator": "clutter", "seed": 3}), "procedural.seed: unknown field"),
        (edited("procedural", {"boxes": {}}), "procedural.generator: required field missing"),
    ],
)
def test_validation_names_the_field(spec: dict, message: str) -> None:
    with pytest.raises(ConfigError, match="^" + re.escape(message)):
        load_world(spec)


def test_config_error_is_a_value_error() -> None:
    with pytest.raises(ValueError):
        load_world(edited("boxes.0.half_extents", [0, 1, 1]))


def test_unknown_preset_lists_the_presets() -> None:
    with pytest.raises(ConfigError, match="unknown preset 'rooom'") as err:
        load_world("rooom")
    for name in world_names():
        assert name in str(err.value)


def test_bad_spec_type() -> None:
    with pytest.raises(ConfigError, match="^world: expected a preset name"):
        load_world(42)  # type: ignore[arg-type]


def test_world_is_returned_as_is() -> None:
    w = load_world("room")
    assert load_world(w) is w


@pytest.mark.parametrize("name", list(world_names()))
def test_presets_load_with_goal(name: str) -> None:
    w = load_world(name)
    assert isinstance(w, World) and w.name == name
    assert w.goal is not None and w.goal.radius > 0
    assert (w.procedural is not None) == (family_of(name) is not None)


def test_the_contract_presets_and_every_family() -> None:
    fixed = {"paper-wall", "paper-wall-follow", "room", "warehouse", "corridor"}
    families = {p for f in FAMILIES.values() for p in f.presets}
    assert "clutter" in families and set(world_names()) == fixed | families


@pytest.mark.parametrize("name", list(world_names()))
def test_round_trip(name: str) -> None:
    w = load_world(name)
    d = w.to_dict()
    again = load_world(d)
    assert again.to_dict() == d
    assert again.key == w.key and again.geometry_key == w.geometry_key
    # to_dict is plain data: it survives JSON unchanged.
    assert load_world(json.loads(json.dumps(d))).key == w.key


def test_round_trip_realized_clutter() -> None:
    w = load_world("clutter").realize(7)
    assert load_world(w.to_dict()).key == w.key


def test_key_tracks_content() -> None:
    a = load_world(BASE)
    assert load_world(copy.deepcopy(BASE)).key == a.key
    moved = load_world(edited("boxes.1.center", [10, 5.5, 1]))
    assert moved.key != a.key and moved.geometry_key != a.geometry_key
    other_goal = load_world(edited("goal.position", [14, 0, 1.5]))
    assert other_goal.key != a.key and other_goal.geometry_key == a.geometry_key


def test_yaml_and_json_files(tmp_path: Path) -> None:
    ref = load_world(BASE)
    yml = tmp_path / "hall.yaml"
    yml.write_text(yaml.safe_dump(BASE))
    js = tmp_path / "hall.json"
    js.write_text(json.dumps(BASE))
    for spec in (yml, str(yml), js, str(js)):
        w = load_world(spec)
        assert w.name == "hall"
        assert w.key == ref.key


def test_yaml_of_to_dict(tmp_path: Path) -> None:
    w = load_world("warehouse")
    f = tmp_path / "w.yml"
    f.write_text(yaml.safe_dump(w.to_dict()))
    assert load_world(f).key == w.key and load_world(f).name == "warehouse"


def test_file_errors(tmp_path: Path) -> None:
    missing = tmp_path / "nope.yaml"
    with pytest.raises(ConfigError, match=re.escape(f"cannot read world file {missing}")):
        load_world(missing)
    with pytest.raises(ConfigError, match="cannot read world file"):
        load_world(str(missing))
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(ConfigError, match="is not valid JSON"):
        load_world(bad)
    txt = tmp_path / "w.txt"
    txt.write_text("{}")
    with pytest.raises(ConfigError, match="unsupported file type"):
        load_world(txt)
    listy = tmp_path / "list.yaml"
    listy.write_text("- 1\n- 2\n")
    with pytest.raises(ConfigError, match="must hold a mapping"):
        load_world(listy)


def test_file_field_error_names_field_and_file(tmp_path: Path) -> None:
    f = tmp_path / "broken.yaml"
    f.write_text(yaml.safe_dump(edited("boxes.3.half_extents", [1, -2, 3])))
    with pytest.raises(ConfigError, match=r"^boxes\[3\]\.half_extents: .*broken\.yaml") as err:
        load_world(f)
    assert str(f) in str(err.value)


def test_yaml_exponent_hint(tmp_path: Path) -> None:
    f = tmp_path / "e.yaml"
    f.write_text(yaml.safe_dump(BASE).replace("radius: 0.3", "radius: 3e-1"))
    with pytest.raises(ConfigError, match=r"^cylinders\[0\]\.radius: must be a positive number.*YAML"):
        load_world(f)


def test_direct_construction_freezes_arrays() -> None:
    w = World(
        "w",
        [0, 0, 0],
        [1, 1, 1],
        boxes=[Box([0.5, 0.5, 0.5], [0.1, 0.1, 0.1])],
        cylinders=[Cylinder([0.2, 0.2, 0.5], 0.1, 1.0)],
        start=Pose([0.9, 0.9, 0.5]),
        goal=Goal([0.1, 0.9, 0.5]),
    )
    assert isinstance(w.boxes, tuple) and w.bounds_max.dtype == np.float64
    with pytest.raises(ValueError):
        w.boxes[0].center[0] = 3.0
    assert load_world(w.to_dict()).key == w.key


def test_world_pickles() -> None:
    import pickle

    w = load_world("clutter").realize(4)
    _ = w.key, w.packed
    again = pickle.loads(pickle.dumps(w))
    assert again.key == w.key and again.to_dict() == w.to_dict()
