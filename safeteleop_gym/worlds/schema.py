"""Build a :class:`World` from a preset name, a YAML/JSON file or a dict, validating every field.

The schema (YAML shown; JSON and dicts alike)::

    name: my-world                                  # optional; default: the file's stem or "custom"
    bounds: {min: [-2, -10, 0], max: [30, 10, 4]}   # flying volume, m; min z is the floor
    boxes:                                          # optional list
      - {center: [20, 0, 2], half_extents: [0.1, 10, 2], yaw: 0.0}   # yaw optional, rad about z
    cylinders:                                      # optional list of vertical cylinders
      - {center: [8, 3, 2], radius: 0.3, height: 4} # center = middle of the axis
    start: {position: [0, 0, 1.5], yaw: 0.0}        # yaw optional
    goal: {position: [15, 0, 1.5], radius: 1.0}     # optional; radius optional (1 m)
    procedural: {generator: forest, ...}            # optional; see safeteleop_gym.worlds.procedural

Rules beyond the types: every number finite; ``bounds.min < bounds.max`` on every axis; half
extents, radii and heights positive; start and goal inside the closed bounds, above the floor and
outside every obstacle. Errors are :class:`~safeteleop_gym.errors.ConfigError` whose message starts
with the bad field's path, e.g. ``boxes[3].half_extents: must be 3 positive numbers, got [1, -2, 3]``.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from safeteleop_gym.errors import ConfigError
from safeteleop_gym.worlds import _checks as ck
from safeteleop_gym.worlds.world import Box, Cylinder, Goal, Pose, World

TOP_FIELDS = ("name", "bounds", "boxes", "cylinders", "start", "goal", "procedural")
FILE_SUFFIXES = (".yaml", ".yml", ".json")


def load_world(spec: str | os.PathLike | Mapping[str, Any] | World) -> World:
    """The world described by ``spec``.

    Parameters
    ----------
    spec : str, path, dict or World
        A preset name (:func:`~safeteleop_gym.worlds.registry.world_names`), a path to a ``.yaml``,
        ``.yml`` or ``.json`` file, a dict of the schema above, or a World (returned as is).

    Returns
    -------
    World
        Validated. A procedural world (``clutter``, ``forest``, ...) is a template: call ``realize(seed)``.

    Raises
    ------
    ConfigError
        Naming the bad field (and the file, for a file), the unknown preset (listing the
        presets), or the unreadable path.
    """
    from safeteleop_gym.worlds.registry import WORLDS, world_spec

    if isinstance(spec, World):
        return spec
    if isinstance(spec, os.PathLike):
        return _load_file(Path(spec))
    if isinstance(spec, str):
        if spec in WORLDS:
            return world_from_dict(world_spec(spec), default_name=spec)
        if spec.lower().endswith(FILE_SUFFIXES) or os.sep in spec or "/" in spec or os.path.exists(spec):
            return _load_file(Path(spec))
        raise ConfigError(
            f"world: unknown preset {spec!r}; presets are {', '.join(WORLDS.names())} "
            "(or give a path to a .yaml, .yml or .json file)"
        )
    if isinstance(spec, Mapping):
        return world_from_dict(spec)
    raise ConfigError(
        "world: expected a preset name, a path to a .yaml/.yml/.json file, a dict or a World, "
        f"got {type(spec).__name__}"
    )


def _load_file(path: Path) -> World:
    suffix = path.suffix.lower()
    if suffix not in FILE_SUFFIXES:
        raise ConfigError(
            f"world: {path}: unsupported file type {suffix or '(none)'!r}; expected .yaml, .yml or .json"
        )
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        reason = e.strerror if isinstance(e, OSError) and e.strerror else str(e)
        raise ConfigError(f"world: cannot read world file {path}: {reason}") from None
    try:
        data = json.loads(text) if suffix == ".json" else yaml.safe_load(text)
    except (json.JSONDecodeError, yaml.YAMLError) as e:
        kind = "JSON" if suffix == ".json" else "YAML"
        raise ConfigError(f"world: {path} is not valid {kind}: {e}") from None
    if not isinstance(data, Mapping):
        raise ConfigError(f"world: {path} must hold a mapping with fields {', '.join(TOP_FIELDS)}")
    try:
        return world_from_dict(data, default_name=path.stem)
    except ConfigError as e:
        raise ConfigError(f"{e} (in {path})") from None


def world_from_dict(data: Mapping[str, Any], *, default_name: str = "custom") -> World:
    """Validate a dict of the schema above and build the World (see :func:`load_world`)."""
    d = ck.fields(data, "", TOP_FIELDS, required=("bounds", "start"))

    name = d.get("name", default_name)
    if not isinstance(name, str) or not name:
        raise ConfigError(f"name: must be a non-empty string, got {ck.fmt(name)}")

    b = ck.fields(d["bounds"], "bounds", ("min", "max"), required=("min", "max"))
    lo = ck.vector(b["min"], "bounds.min")
    hi = ck.vector(b["max"], "bounds.max")
    if not np.all(lo < hi):
        raise ConfigError(
            f"bounds: min must be below max on every axis, got min {ck.fmt(lo)} max {ck.fmt(hi)}"
        )

    boxes = tuple(_box(v, f"boxes[{i}]") for i, v in enumerate(ck.sequence(d.get("boxes"), "boxes")))
    cylinders = tuple(
        _cylinder(v, f"cylinders[{i}]") for i, v in enumerate(ck.sequence(d.get("cylinders"), "cylinders"))
    )

    s = ck.fields(d["start"], "start", ("position", "yaw"), required=("position",))
    start = Pose(ck.vector(s["position"], "start.position"), ck.number(s.get("yaw", 0.0), "start.yaw"))

    goal = None
    if d.get("goal") is not None:
        g = ck.fields(d["goal"], "goal", ("position", "radius"), required=("position",))
        goal = Goal(
            ck.vector(g["position"], "goal.position"),
            ck.number(g.get("radius", 1.0), "goal.radius", positive=True),
        )

    world = World(
        name=name, bounds_min=lo, bounds_max=hi, boxes=boxes, cylinders=cylinders, start=start, goal=goal
    )
    _check_free(world, start.position, "start.position")
    if goal is not None:
        _check_free(world, goal.position, "goal.position")

    if d.get("procedural") is not None:
        from safeteleop_gym.worlds.registry import GENERATORS

        raw = d["procedural"]
        if not isinstance(raw, Mapping) or "generator" not in raw:
            raise ConfigError("procedural.generator: required field missing")
        normalize_settings = GENERATORS.entry(raw["generator"], "procedural.generator").meta["normalize"]
        settings = normalize_settings(d["procedural"], "procedural", world)
        world = World(
            name=name,
            bounds_min=lo,
            bounds_max=hi,
            boxes=boxes,
            cylinders=cylinders,
            start=start,
            goal=goal,
            procedural=settings,
        )
    return world


def _box(value: Any, path: str) -> Box:
    v = ck.fields(value, path, ("center", "half_extents", "yaw"), required=("center", "half_extents"))
    return Box(
        center=ck.vector(v["center"], f"{path}.center"),
        half_extents=ck.vector(v["half_extents"], f"{path}.half_extents", positive=True),
        yaw=ck.number(v.get("yaw", 0.0), f"{path}.yaw"),
    )


def _cylinder(value: Any, path: str) -> Cylinder:
    v = ck.fields(value, path, ("center", "radius", "height"), required=("center", "radius", "height"))
    return Cylinder(
        center=ck.vector(v["center"], f"{path}.center"),
        radius=ck.number(v["radius"], f"{path}.radius", positive=True),
        height=ck.number(v["height"], f"{path}.height", positive=True),
    )


def _check_free(world: World, p: np.ndarray, path: str) -> None:
    """``p`` must lie in the closed bounds, above the floor, and outside every obstacle."""
    if not world.in_bounds(p):
        raise ConfigError(
            f"{path}: {ck.fmt(p)} lies outside bounds {ck.fmt(world.bounds_min)}..{ck.fmt(world.bounds_max)}"
        )
    if not p[2] > world.floor_z:
        raise ConfigError(f"{path}: {ck.fmt(p)} is not above the floor (z = {ck.fmt(world.floor_z)})")
    hit = obstacle_containing(world, p)
    if hit is not None:
        raise ConfigError(f"{path}: inside {hit}")


def obstacle_containing(world: World, p: np.ndarray) -> str | None:
    """The field path (``boxes[2]``) of the first obstacle whose closed volume holds point ``p``."""
    from safeteleop_gym.worlds import _reference

    boxes, cylinders = world.packed
    pts = np.asarray(p, dtype=np.float64).reshape(1, 3)
    for i in range(len(boxes)):
        if _reference.distance(pts, boxes[i : i + 1], cylinders[:0], -np.inf)[0] == 0.0:
            return f"boxes[{i}]"
    for i in range(len(cylinders)):
        if _reference.distance(pts, boxes[:0], cylinders[i : i + 1], -np.inf)[0] == 0.0:
            return f"cylinders[{i}]"
    return None
