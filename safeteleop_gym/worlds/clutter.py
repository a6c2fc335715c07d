"""Seeded clutter: random boxes and pillars standing on the floor of an open volume.

Settings (the ``procedural`` field of a world; every field optional but ``generator``)::

    procedural:
      generator: clutter
      boxes:                                # yawed boxes standing on the floor
        count: [6, 10]                      # an int, or [min, max] drawn uniformly (inclusive)
        half_extents: {min: [0.3, 0.3, 1.0], max: [1.5, 1.5, 2.0]}   # per axis, uniform; z = half height
        yaw: [0.0, 3.14159]                 # rad, uniform
      cylinders:                            # vertical pillars standing on the floor
        count: [8, 14]
        radius: [0.15, 0.5]                 # m, uniform
        height: [2.0, 4.0]                  # m, uniform
      min_gap: 1.5                          # m between the footprints of any two obstacles
      clear_radius: 3.0                     # m kept free around the start and the goal (in xy)
      region: {min: [x, y], max: [x, y]}    # where footprints may lie; default the bounds' xy
      max_attempts: 200                     # draws per obstacle before giving up on it
      start_region: {min: [x, y], max: [x, y]}   # draw the start's xy here (default: the template's)
      goal_region: {min: [x, y], max: [x, y]}    # likewise the goal's

The template's own boxes and cylinders are kept. The start and goal are drawn first (outside the
template's obstacles), then the obstacles are drawn one at a time (boxes, then
cylinders), each redrawn until its footprint (the obstacle's xy shadow) lies in ``region`` at least
``min_gap`` from the region's edges, farther than ``clear_radius`` from the start and the goal, and
at least ``min_gap`` from every obstacle already placed whose height range overlaps its own. After
``max_attempts`` failed draws that obstacle is skipped, so ``count`` is an upper bound in a crowded
region; the result stays a function of the seed alone.

Reachability: every generated obstacle is a vertical prism from the floor, and footprints are
convex and pairwise at least ``min_gap`` apart, also from the region's edges. Inflating each by the
vehicle's radius ``r < min_gap / 2`` keeps them disjoint and off the edges, and the complement of
disjoint convex sets inside a rectangle is connected: at the start's height a vehicle of diameter
below ``min_gap`` can fly from start to goal (when the template's own obstacles do not block it).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from safeteleop_gym.worlds import footprints as fp
from safeteleop_gym.worlds.procedural import (
    ENDPOINT_DEFAULTS,
    ENDPOINT_FIELDS,
    MAX_ATTEMPTS_FIELD,
    Placement,
    concrete,
    draw_endpoints,
    integer,
    register,
)
from safeteleop_gym.worlds.schema import obstacle_containing
from safeteleop_gym.worlds.settings import Interval, IntRange, Number, Region, Section, VectorRange
from safeteleop_gym.worlds.world import Box, Cylinder, World

MAX_COUNT = 1000
DEFAULTS: dict[str, Any] = {
    "boxes": {
        "count": [0, 0],
        "half_extents": {"min": [0.3, 0.3, 1.0], "max": [1.5, 1.5, 2.0]},
        "yaw": [0.0, math.pi],
    },
    "cylinders": {"count": [0, 0], "radius": [0.15, 0.5], "height": [2.0, 4.0]},
    "min_gap": 1.5,
    "clear_radius": 3.0,
    "region": None,
    "max_attempts": 200,
    **ENDPOINT_DEFAULTS,
}
FIELDS = {
    "boxes": Section(
        {"count": IntRange(maximum=MAX_COUNT), "half_extents": VectorRange(3), "yaw": Interval()}
    ),
    "cylinders": Section(
        {
            "count": IntRange(maximum=MAX_COUNT),
            "radius": Interval(positive=True),
            "height": Interval(positive=True),
        }
    ),
    "min_gap": Number(nonnegative=True),
    "clear_radius": Number(nonnegative=True),
    "region": Region(),
    "max_attempts": MAX_ATTEMPTS_FIELD,
    **ENDPOINT_FIELDS,
}


def draw(template: World, cfg: Mapping[str, Any], rng: np.random.Generator) -> World:
    """Draw the clutter of ``template`` (see the module docstring)."""
    gap, clear = cfg["min_gap"], cfg["clear_radius"]
    region = cfg["region"] or {
        "min": template.bounds_min[:2].tolist(),
        "max": template.bounds_max[:2].tolist(),
    }
    rlo, rhi = np.array(region["min"]), np.array(region["max"])
    start, goal = draw_endpoints(template, cfg, rng, lambda p: obstacle_containing(template, p) is None)
    keep_clear = [start.position[:2]] + ([goal.position[:2]] if goal else [])
    floor = template.floor_z
    placed = Placement(
        [fp.box_footprint(b) for b in template.boxes]
        + [fp.cylinder_footprint(c) for c in template.cylinders],
        "fewer obstacles, a smaller max_attempts or min_gap, or a larger region",
    )

    def fits(f: fp.Footprint, zr: tuple[float, float]) -> bool:
        lo, hi = fp.extent(f)
        if np.any(lo < rlo + gap) or np.any(hi > rhi - gap):
            return False
        if any(fp.point_distance(p, f) <= clear for p in keep_clear):
            return False
        return placed.clear(f, gap, zr)

    cb, cc = cfg["boxes"], cfg["cylinders"]
    n_boxes = integer(rng, cb["count"])
    n_cylinders = integer(rng, cc["count"])
    he_lo, he_hi = np.array(cb["half_extents"]["min"]), np.array(cb["half_extents"]["max"])

    boxes: list[Box] = []
    for _ in range(n_boxes):
        for _ in range(cfg["max_attempts"]):
            he = rng.uniform(he_lo, he_hi)
            yaw = float(rng.uniform(*cb["yaw"]))
            xy = rng.uniform(rlo, rhi)
            box = Box(center=[xy[0], xy[1], floor + he[2]], half_extents=he, yaw=yaw)
            f, zr = fp.box_footprint(box)
            if fits(f, zr):
                boxes.append(box)
                placed.add(f, zr)
                break

    cylinders: list[Cylinder] = []
    for _ in range(n_cylinders):
        for _ in range(cfg["max_attempts"]):
            r = float(rng.uniform(*cc["radius"]))
            h = float(rng.uniform(*cc["height"]))
            xy = rng.uniform(rlo, rhi)
            cyl = Cylinder(center=[xy[0], xy[1], floor + h / 2], radius=r, height=h)
            f, zr = fp.cylinder_footprint(cyl)
            if fits(f, zr):
                cylinders.append(cyl)
                placed.add(f, zr)
                break

    return concrete(template, boxes, cylinders, start, goal)


register(
    "clutter",
    "yawed boxes and pillars standing on the floor, at a minimum gap",
    fields=FIELDS,
    defaults=DEFAULTS,
    draw=draw,
)

# The names the first version of this module exported.
_box_footprint = fp.box_footprint
_cylinder_footprint = fp.cylinder_footprint
_footprint_distance = fp.footprint_distance
