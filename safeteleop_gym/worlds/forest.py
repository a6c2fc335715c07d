"""A forest of thin pillars: many vertical cylinders, down to 0.1 m radius, at a minimum gap.

The hard case for a map of 1 m cells: a pillar fills a sliver of its cell, and rays through the
rest of the cell argue that it is free. Settings (the ``procedural`` field; every field optional
but ``generator``; the defaults are the ``forest`` preset's)::

    procedural:
      generator: forest
      count: [16, 28]        # pillars in the world, drawn uniformly (inclusive)
      radius: [0.1, 0.3]     # m, drawn per pillar
      height: [3.0, 4.0]     # m, drawn per pillar; they stand on the floor
      gap: [1.2, 1.8]        # m, the world's smallest gap between two pillars (drawn once per world)
      clear_radius: 2.0      # m kept free around the start and the goal (xy)
      region: null           # {min: [x, y], max: [x, y]} where pillars stand; default the bounds' xy
      start_region: null     # {min: [x, y], max: [x, y]}: draw the start's xy here
      goal_region: null      # likewise the goal's
      max_attempts: 300      # draws per pillar; WorldGenerationError when one finds no room

Each pillar is redrawn until it stands inside ``region`` at least ``gap`` from its edges, farther
than ``clear_radius`` from the start and the goal, and at least ``gap`` from every other pillar
and every obstacle of the template.

Reachability: the pillars are disjoint vertical cylinders pairwise at least ``gap`` apart and at
least ``gap`` from the region's edges. Inflated by the vehicle's radius ``r < gap / 2`` they stay
disjoint and off the edges, and the complement of disjoint convex sets in a rectangle is
connected: a vehicle narrower than ``gap`` (the hull is 0.76 m wide) can fly from the start to
the goal at any height (when the template's own obstacles do not block it).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from safeteleop_gym.errors import WorldGenerationError
from safeteleop_gym.worlds import _checks as ck
from safeteleop_gym.worlds import footprints as fp
from safeteleop_gym.worlds.procedural import (
    ENDPOINT_DEFAULTS,
    ENDPOINT_FIELDS,
    MAX_ATTEMPTS_FIELD,
    Budget,
    Placement,
    concrete,
    draw_endpoints,
    family_preset,
    integer,
    register,
    uniform,
)
from safeteleop_gym.worlds.registry import register_world
from safeteleop_gym.worlds.schema import obstacle_containing
from safeteleop_gym.worlds.settings import Interval, IntRange, Number, Region
from safeteleop_gym.worlds.world import Cylinder, World

DEFAULTS: dict[str, Any] = {
    "count": [16, 28],
    "radius": [0.1, 0.3],
    "height": [3.0, 4.0],
    "gap": [1.2, 1.8],
    "clear_radius": 2.0,
    "region": None,
    "max_attempts": 300,
    **ENDPOINT_DEFAULTS,
}
FIELDS = {
    "count": IntRange(maximum=400),
    "radius": Interval(positive=True),
    "height": Interval(positive=True),
    "gap": Interval(positive=True),
    "clear_radius": Number(nonnegative=True),
    "region": Region(),
    "max_attempts": MAX_ATTEMPTS_FIELD,
    **ENDPOINT_FIELDS,
}
_HINT = "lower procedural.count or procedural.gap, or widen procedural.region"


def draw(template: World, cfg: Mapping[str, Any], rng: np.random.Generator) -> World:
    """Draw the pillars of ``template`` (see the module docstring)."""
    region = cfg["region"] or {"min": template.bounds_min[:2], "max": template.bounds_max[:2]}
    start, goal = draw_endpoints(template, cfg, rng, lambda p: obstacle_containing(template, p) is None)
    keep_clear = [start.position[:2]] + ([goal.position[:2]] if goal else [])
    gap = uniform(rng, cfg["gap"])
    lo, hi = np.asarray(region["min"], float) + gap, np.asarray(region["max"], float) - gap
    placed = Placement(
        [(fp.box_footprint(b)[0], None) for b in template.boxes]
        + [(fp.cylinder_footprint(c)[0], None) for c in template.cylinders],
        _HINT,
    )
    n = integer(rng, cfg["count"])
    if n and np.any(lo > hi):
        raise WorldGenerationError(
            f"procedural: the region {ck.fmt(region['min'])}..{ck.fmt(region['max'])} leaves no room "
            f"for a pillar {gap:.2f} m from its edges; {_HINT}"
        )
    pillars: list[Cylinder] = []
    for i in range(n):
        for _ in Budget(cfg["max_attempts"], f"pillar {i + 1} of {n} at a {gap:.2f} m gap", _HINT):
            r, h = uniform(rng, cfg["radius"]), uniform(rng, cfg["height"])
            xy = rng.uniform(lo, hi)
            disk = fp.Footprint("disk", xy, r, 1.0, 0.0)
            if (
                np.all(xy - r >= lo)
                and np.all(xy + r <= hi)
                and all(fp.point_distance(p, disk) > cfg["clear_radius"] for p in keep_clear)
                and placed.clear(disk, gap)
            ):
                pillars.append(Cylinder([xy[0], xy[1], template.floor_z + h / 2], r, h))
                placed.add(disk)
                break
    return concrete(template, cylinders=pillars, start=start, goal=goal)


register(
    "forest",
    "thin pillars (radius down to 0.1 m) at a minimum gap",
    fields=FIELDS,
    defaults=DEFAULTS,
    draw=draw,
)

#: The family's frame: bounds, nominal start and goal (xy), half sizes of the regions they are drawn in.
FRAME = (([0, -8, 0], [30, 8, 4]), (2, 0), (28, 0), (0.5, 5))
register_world(
    "forest", family_preset("forest", "forest", *FRAME), "16-28 pillars of radius 0.1-0.3 m, 1.2-1.8 m apart"
)
register_world(
    "forest-thin",
    family_preset("forest-thin", "forest", *FRAME, radius=[0.1, 0.12], count=[24, 34], gap=[1.2, 1.5]),
    "24-34 pillars of radius 0.1-0.12 m, 1.2-1.5 m apart",
)
