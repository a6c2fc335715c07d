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

Rules beyond the types: every number finite, coordinates within +-10 km, half extents, radii and
heights in [1 mm, 20 km]; ``bounds.min < bounds.max`` on every axis; at most
:data:`MAX_OBSTACLES` obstacles; start and goal inside the closed bounds, above the floor and
outside every obstacle (the simulator also keeps the start a hull's radius clear). A file is read
within the limits of :mod:`safeteleop_gym.documents` (a regular file of at most 1 MiB, at most
32 levels deep and 100 000 values with YAML aliases expanded); a dict is measured the same way.
Errors are :class:`~safeteleop_gym.errors.ConfigError` whose message starts
with the bad field's path, e.g. ``boxes[3].half_extents: must be 3 positive numbers, got [1, -2, 3]``.
"""

from __future__ import annotations

import difflib
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from safeteleop_gym import documents
from safeteleop_gym.errors import ConfigError
from safeteleop_gym.validation import show
from safeteleop_gym.worlds import _checks as ck
from safeteleop_gym.worlds.world import Box, Cylinder, Goal, Pose, World

MAX_OBSTACLES = 2000
"""Most boxes and cylinders a world file (or dict) may hold: each is a PyBullet shape to build
and a term of every clearance query."""
TOP_FIELDS = ("name", "bounds", "boxes", "cylinders", "start", "goal", "procedural")
FILE_SUFFIXES = (".yaml", ".yml", ".json")


def load_world(spec: str | os.PathLike | Mapping[str, Any] | World) -> World:
    """The world described by ``spec``.

    Parameters
    ----------
    spec : str, path, dict or World
        A preset name (:func:`~safeteleop_gym.worlds.registry.world_names`, any case), a path to a
        ``.yaml``, ``.yml`` or ``.json`` file, JSON text of the schema (a string starting with
        ``{``, as ``safeteleop sitl --world`` takes), a dict of the schema above, or a World
        (returned as is).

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
        if spec.lstrip().startswith("{"):
            return world_from_dict(_json_text(spec))
        if spec in WORLDS:
            return world_from_dict(world_spec(spec), default_name=WORLDS.entry(spec).name)
        if spec.lower().endswith(FILE_SUFFIXES) or os.sep in spec or "/" in spec or os.path.exists(spec):
            return _load_file(Path(spec))
        names = WORLDS.names()
        close = difflib.get_close_matches(spec.strip().lower(), names, n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise ConfigError(
            f"world: unknown preset {show(spec)}{hint}; presets are {', '.join(names)} "
            "(or give a path to a .yaml, .yml or .json file, or JSON text)"
        )
    if isinstance(spec, Mapping):
        return world_from_dict(spec)
    raise ConfigError(
        "world: expected a preset name, a path to a .yaml/.yml/.json file, a dict or a World, "
        f"got {type(spec).__name__}"
    )


def _json_text(text: str) -> Mapping[str, Any]:
    """A world given as JSON text (``'{"bounds": ...}'``), as on the command line, within the file limits."""
    data = documents.parse(text, "json", "world: JSON text")
    if not isinstance(data, Mapping):
        raise ConfigError(f"world: JSON text must hold an object with fields {', '.join(TOP_FIELDS)}")
    return data


def _load_file(path: Path) -> World:
    kind = documents.suffix_kind(path)
    if kind is None:
        raise ConfigError(
            f"world: {path}: unsupported file type {path.suffix.lower() or '(none)'!r}; "
            "expected .yaml, .yml or .json"
        )
    data = documents.parse(documents.read_text(path, "world", "world file"), kind, f"world: {path}")
    if not isinstance(data, Mapping):
        raise ConfigError(f"world: {path} must hold a mapping with fields {', '.join(TOP_FIELDS)}")
    try:
        return world_from_dict(data, default_name=path.stem, checked=True)
    except ConfigError as e:
        raise ConfigError(f"{e} (in {path})") from None


def world_from_dict(data: Mapping[str, Any], *, default_name: str = "custom", checked: bool = False) -> World:
    """Validate a dict of the schema above and build the World (see :func:`load_world`).

    ``checked``: ``data`` was read by :mod:`safeteleop_gym.documents`, which bounded its size
    and depth already (a dict from Python is measured here).
    """
    if not checked:
        documents.check_plain(data, "world")
    d = ck.fields(data, "", TOP_FIELDS, required=("bounds", "start"))

    name = d.get("name", default_name)
    if not isinstance(name, str) or not name:
        raise ConfigError(f"name: must be a non-empty string, got {ck.fmt(name)}")

    b = ck.fields(d["bounds"], "bounds", ("min", "max"), required=("min", "max"))
    lo = ck.position(b["min"], "bounds.min")
    hi = ck.position(b["max"], "bounds.max")
    if not np.all(lo < hi):
        raise ConfigError(
            f"bounds: min must be below max on every axis, got min {ck.fmt(lo)} max {ck.fmt(hi)}"
        )

    raw_boxes, raw_cylinders = (
        ck.sequence(d.get("boxes"), "boxes"),
        ck.sequence(d.get("cylinders"), "cylinders"),
    )
    if len(raw_boxes) + len(raw_cylinders) > MAX_OBSTACLES:
        raise ConfigError(
            f"boxes: {len(raw_boxes)} boxes and {len(raw_cylinders)} cylinders, more than the "
            f"{MAX_OBSTACLES} obstacles a world may hold"
        )
    boxes = tuple(_box(v, f"boxes[{i}]") for i, v in enumerate(raw_boxes))
    cylinders = tuple(_cylinder(v, f"cylinders[{i}]") for i, v in enumerate(raw_cylinders))

    s = ck.fields(d["start"], "start", ("position", "yaw"), required=("position",))
    start = Pose(ck.position(s["position"], "start.position"), ck.angle(s.get("yaw", 0.0), "start.yaw"))

    goal = None
    if d.get("goal") is not None:
        g = ck.fields(d["goal"], "goal", ("position", "radius"), required=("position",))
        goal = Goal(
            ck.position(g["position"], "goal.position"),
            ck.size(g.get("radius", 1.0), "goal.radius"),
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
        center=ck.position(v["center"], f"{path}.center"),
        half_extents=ck.sizes(v["half_extents"], f"{path}.half_extents"),
        yaw=ck.angle(v.get("yaw", 0.0), f"{path}.yaw"),
    )


def _cylinder(value: Any, path: str) -> Cylinder:
    v = ck.fields(value, path, ("center", "radius", "height"), required=("center", "radius", "height"))
    return Cylinder(
        center=ck.position(v["center"], f"{path}.center"),
        radius=ck.size(v["radius"], f"{path}.radius"),
        height=ck.size(v["height"], f"{path}.height"),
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
    hit = nearest_obstacle(world, p)
    return hit[0] if hit is not None and hit[1] == 0.0 else None


def nearest_obstacle(world: World, p: np.ndarray) -> tuple[str, float] | None:
    """The field path of the obstacle nearest to point ``p`` and its distance, m (0 inside);
    None in a world without obstacles. Of equally near ones, the first (boxes before cylinders)."""
    from safeteleop_gym.worlds import _reference

    boxes, cylinders = world.packed
    pts = np.asarray(p, dtype=np.float64).reshape(1, 3)
    best: tuple[str, float] | None = None
    for kind, packed, distances in (
        ("boxes", boxes, _reference.box_distances),
        ("cylinders", cylinders, _reference.cylinder_distances),
    ):
        if len(packed):
            d = distances(pts, packed)[0]
            i = int(np.argmin(d))
            if best is None or d[i] < best[1]:
                best = (f"{kind}[{i}]", float(d[i]))
    return best
