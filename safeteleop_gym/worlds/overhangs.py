"""A hall with things overhead: beams across it, shelves from its walls, stretches of low ceiling.

The hard cases are vertical: a beam whose underside is just above the flight height (the hull
reaches 0.38 m above its centre), a shelf board seen edge on, a ceiling that comes down to meet a
climbing vehicle. Settings (the ``procedural`` field; every field optional but ``generator``; the
defaults are the ``overhangs`` preset's)::

    procedural:
      generator: overhangs
      width: [4.0, 7.0]      # m between the hall's side walls (centred on the bounds' y), per world
      items: [2, 4]          # overhead things along the hall, drawn uniformly (inclusive)
      kinds: [beam, shelf, ceiling]   # what an item may be, drawn uniformly per item
      spacing: 2.5           # m along x at least between two items
      beam: {underside: [1.0, 2.2], depth: [0.15, 0.4], thickness: [0.15, 0.4]}   # m; across the hall
      shelf: {height: [0.6, 2.2], depth: [0.4, 1.5], length: [1.0, 3.0], thickness: [0.03, 0.1]}
      ceiling: {underside: [1.7, 2.4], length: [2.0, 4.0]}   # m; from the underside to the top
      wall_thickness: 0.2    # m, the side walls
      clear_radius: 2.0      # m along x at least between an item and the start or the goal
      start_region: null     # {min: [x, y], max: [x, y]}: draw the start's xy here (inside the hall)
      goal_region: null      # likewise the goal's
      max_attempts: 500      # draws of the items until they fit between the start and the goal

A beam spans the hall from wall to wall (``depth`` along x, ``thickness`` tall, its underside at
``underside`` above the floor); a shelf is a board on one side wall (drawn), ``depth`` into the
hall and ``length`` along it, its underside at ``height``; a low ceiling spans the hall for
``length``. The items stand in a row along +x between the start and the goal, with the spare
length spread between them at random.

Reachability: beams and ceilings leave the whole width of the hall free below their undersides,
and a shelf leaves at least ``width - depth`` free beside it at every height. A vehicle narrower
than the lowest underside (``beam.underside``, ``ceiling.underside``) and than ``width`` less the
deepest shelf flies low along the hall, beside each shelf, from the start to the goal.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from safeteleop_gym.errors import ConfigError
from safeteleop_gym.worlds import _checks as ck
from safeteleop_gym.worlds.procedural import (
    ENDPOINT_DEFAULTS,
    ENDPOINT_FIELDS,
    MAX_ATTEMPTS_FIELD,
    Budget,
    concrete,
    draw_endpoints,
    family_preset,
    integer,
    register,
    uniform,
)
from safeteleop_gym.worlds.registry import register_world
from safeteleop_gym.worlds.schema import obstacle_containing
from safeteleop_gym.worlds.settings import Choices, Interval, IntRange, Number, Section
from safeteleop_gym.worlds.world import Box, World

KINDS = ("beam", "shelf", "ceiling")
DEFAULTS: dict[str, Any] = {
    "width": [4.0, 7.0],
    "items": [2, 4],
    "kinds": list(KINDS),
    "spacing": 2.5,
    "beam": {"underside": [1.0, 2.2], "depth": [0.15, 0.4], "thickness": [0.15, 0.4]},
    "shelf": {"height": [0.6, 2.2], "depth": [0.4, 1.5], "length": [1.0, 3.0], "thickness": [0.03, 0.1]},
    "ceiling": {"underside": [1.7, 2.4], "length": [2.0, 4.0]},
    "wall_thickness": 0.2,
    "clear_radius": 2.0,
    "max_attempts": 500,
    **ENDPOINT_DEFAULTS,
}
_POSITIVE = Interval(positive=True)
FIELDS = {
    "width": _POSITIVE,
    "items": IntRange(minimum=1, maximum=50),
    "kinds": Choices(KINDS),
    "spacing": Number(nonnegative=True),
    "beam": Section({"underside": _POSITIVE, "depth": _POSITIVE, "thickness": _POSITIVE}),
    "shelf": Section({"height": _POSITIVE, "depth": _POSITIVE, "length": _POSITIVE, "thickness": _POSITIVE}),
    "ceiling": Section({"underside": _POSITIVE, "length": _POSITIVE}),
    "wall_thickness": Number(positive=True),
    "clear_radius": Number(nonnegative=True),
    "max_attempts": MAX_ATTEMPTS_FIELD,
    **ENDPOINT_FIELDS,
}


def check(cfg: dict[str, Any], path: str, world: World) -> None:
    """The hall fits the bounds; shelves leave room beside them; everything is under the top."""
    half = float(world.bounds_max[1] - world.bounds_min[1]) / 2
    if cfg["width"][1] / 2 + cfg["wall_thickness"] > half:
        raise ConfigError(
            f"{ck.join(path, 'width')}: the widest hall with its walls must fit the bounds' "
            f"{ck.fmt(2 * half)} m in y, got {ck.fmt(cfg['width'])}"
        )
    if cfg["shelf"]["depth"][1] >= cfg["width"][0]:
        raise ConfigError(
            f"{ck.join(path, 'shelf.depth')}: must stay below the narrowest hall "
            f"({ck.fmt(cfg['width'][0])} m), got {ck.fmt(cfg['shelf']['depth'])}"
        )
    top = float(world.bounds_max[2] - world.floor_z)
    highest = {
        "beam.underside": cfg["beam"]["underside"][1] + cfg["beam"]["thickness"][1],
        "shelf.height": cfg["shelf"]["height"][1] + cfg["shelf"]["thickness"][1],
        "ceiling.underside": cfg["ceiling"]["underside"][1],
    }
    for name, z in highest.items():
        if z >= top:
            raise ConfigError(
                f"{ck.join(path, name)}: must keep the item under the bounds' height {ck.fmt(top)} m"
            )


def draw(template: World, cfg: Mapping[str, Any], rng: np.random.Generator) -> World:
    """Draw the hall and its overhead items (see the module docstring)."""
    floor, top = template.floor_z, float(template.bounds_max[2])
    yc = float(template.bounds_min[1] + template.bounds_max[1]) / 2
    hw = uniform(rng, cfg["width"]) / 2
    t = cfg["wall_thickness"]

    def free(p: np.ndarray) -> bool:
        return abs(p[1] - yc) < hw - 0.5 and obstacle_containing(template, p) is None

    start, goal = draw_endpoints(template, cfg, rng, free)
    x0, x1 = float(template.bounds_min[0]), float(template.bounds_max[0])
    span_lo = start.position[0] + cfg["clear_radius"]
    span_hi = (goal.position[0] if goal is not None else x1) - cfg["clear_radius"]

    def box(xa: float, xb: float, ya: float, yb: float, za: float, zb: float) -> Box:
        return Box(
            [(xa + xb) / 2, (ya + yb) / 2, (za + zb) / 2], [(xb - xa) / 2, (yb - ya) / 2, (zb - za) / 2]
        )

    boxes = [box(x0, x1, yc + hw, yc + hw + t, floor, top), box(x0, x1, yc - hw - t, yc - hw, floor, top)]
    n = integer(rng, cfg["items"])
    hint = (
        "lower procedural.items, procedural.spacing or the items' lengths, or move the start and goal apart"
    )
    for _ in Budget(cfg["max_attempts"], f"{n} overhead items {cfg['spacing']:g} m apart", hint):
        kinds = [cfg["kinds"][int(rng.integers(len(cfg["kinds"])))] for _ in range(n)]
        dims = [{k: uniform(rng, v) for k, v in cfg[kind].items()} for kind in kinds]
        # Along the hall: a beam's depth, a shelf's or a ceiling's length.
        lengths = np.array(
            [d["depth"] if k == "beam" else d["length"] for k, d in zip(kinds, dims, strict=True)]
        )
        spare = span_hi - span_lo - lengths.sum() - (n - 1) * cfg["spacing"]
        if spare >= 0:
            break
    gaps = rng.dirichlet(np.ones(n + 1)) * spare  # the spare length, spread at random
    x = span_lo + gaps[0]
    for i, (kind, d) in enumerate(zip(kinds, dims, strict=True)):
        xa, xb = x, x + lengths[i]
        if kind == "beam":
            z = floor + d["underside"]
            boxes.append(box(xa, xb, yc - hw, yc + hw, z, z + d["thickness"]))
        elif kind == "ceiling":
            boxes.append(box(xa, xb, yc - hw, yc + hw, floor + d["underside"], top))
        else:
            z = floor + d["height"]
            side = 1.0 if rng.random() < 0.5 else -1.0
            inner = yc + side * (hw - d["depth"])
            ya, yb = sorted((inner, yc + side * hw))
            boxes.append(box(xa, xb, ya, yb, z, z + d["thickness"]))
        x = xb + cfg["spacing"] + gaps[i + 1]
    return concrete(template, boxes, start=start, goal=goal)


register(
    "overhangs",
    "a hall with beams, shelves and low ceilings overhead",
    fields=FIELDS,
    defaults=DEFAULTS,
    draw=draw,
    check=check,
)

#: The family's frame: bounds, nominal start and goal (xy), half sizes of the regions they are drawn in.
FRAME = (([0, -4, 0], [30, 4, 3.5]), (1.5, 0), (28.5, 0), (0.5, 1))
register_world(
    "overhangs",
    family_preset("overhangs", "overhangs", *FRAME),
    "a hall with 2-4 beams, shelves and low ceilings",
)
register_world(
    "beams",
    family_preset("beams", "overhangs", *FRAME, kinds=["beam"], items=[2, 4]),
    "beams across the hall",
)
register_world(
    "shelves",
    family_preset("shelves", "overhangs", *FRAME, kinds=["shelf"], items=[2, 5]),
    "shelf boards on the side walls",
)
register_world(
    "low-ceilings",
    family_preset("low-ceilings", "overhangs", *FRAME, kinds=["ceiling"], items=[1, 3]),
    "stretches of low ceiling",
)
