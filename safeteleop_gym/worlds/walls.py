"""Walls across the flight with openings in them: doors (from the floor) and windows.

The hard cases: a jamb met at an angle, a no-echo reading through the gap that argues the
wall's cells are free, a window's sill and head just below and above the flight height.
Settings (the ``procedural`` field; every field optional but ``generator``; the defaults are the
``walls`` preset's)::

    procedural:
      generator: walls
      walls: [1, 3]          # walls between the start and the goal, drawn uniformly (inclusive)
      spacing: 4.0           # m along x between two walls (faces), at every y
      thickness: [0.1, 0.3]  # m, per wall
      yaw: [-0.2, 0.2]       # rad, per wall: its turn away from square to the +x direction
      openings: [1, 2]       # per wall
      window_share: 0.4      # probability that an opening is a window rather than a door
      door: {width: [1.0, 2.0], height: [2.0, 2.4]}              # m; a door starts at the floor
      window: {width: [1.0, 2.0], sill: [0.5, 1.0], height: [1.1, 1.6]}   # m; sill above the floor
      pier: 0.5              # m of wall at least between two openings
      edge: 1.0              # m of wall at least between an opening and the bounds' side
      clear_radius: 2.0      # m along x at least between a wall and the start or the goal
      start_region: null     # {min: [x, y], max: [x, y]}: draw the start's xy here
      goal_region: null      # likewise the goal's
      max_attempts: 500      # draws of the walls' layout, and of each wall's openings

A wall rises from the floor to the top of the bounds and runs past the bounds' sides, so the
only way on is through an opening (flying round a wall leaves the volume, which ends an episode).
The start lies before the first wall and the goal beyond the last (along +x).

Reachability: consecutive walls are at least ``spacing`` apart everywhere, so the slab between
two walls is a connected volume from the floor to the top; every opening is a rectangular hole
through its wall at least ``door.width`` / ``window.width`` wide and ``door.height`` /
``window.height`` tall. A vehicle narrower than ``spacing`` and than the smallest opening (width
and height; the hull is 0.76 m wide) flies from the start's slab through one opening of each wall
to the goal's.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from safeteleop_gym.errors import ConfigError, WorldGenerationError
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
from safeteleop_gym.worlds.settings import Interval, IntRange, Number, Probability, Section
from safeteleop_gym.worlds.world import Box, World

DEFAULTS: dict[str, Any] = {
    "walls": [1, 3],
    "spacing": 4.0,
    "thickness": [0.1, 0.3],
    "yaw": [-0.2, 0.2],
    "openings": [1, 2],
    "window_share": 0.4,
    "door": {"width": [1.0, 2.0], "height": [2.0, 2.4]},
    "window": {"width": [1.0, 2.0], "sill": [0.5, 1.0], "height": [1.1, 1.6]},
    "pier": 0.5,
    "edge": 1.0,
    "clear_radius": 2.0,
    "max_attempts": 500,
    **ENDPOINT_DEFAULTS,
}
FIELDS = {
    "walls": IntRange(minimum=1, maximum=20),
    "spacing": Number(positive=True),
    "thickness": Interval(positive=True),
    "yaw": Interval(limits=(-1.0, 1.0)),
    "openings": IntRange(minimum=1, maximum=10),
    "window_share": Probability(),
    "door": Section({"width": Interval(positive=True), "height": Interval(positive=True)}),
    "window": Section(
        {
            "width": Interval(positive=True),
            "sill": Interval(nonnegative=True),
            "height": Interval(positive=True),
        }
    ),
    "pier": Number(nonnegative=True),
    "edge": Number(nonnegative=True),
    "clear_radius": Number(nonnegative=True),
    "max_attempts": MAX_ATTEMPTS_FIELD,
    **ENDPOINT_FIELDS,
}
#: How far (m) a wall runs past the bounds' sides.
OVERRUN = 0.5


def check(cfg: dict[str, Any], path: str, world: World) -> None:
    """Openings must fit under the top of the bounds (walls rise to it)."""
    top = float(world.bounds_max[2] - world.floor_z)
    if cfg["door"]["height"][1] > top:
        raise ConfigError(
            f"{ck.join(path, 'door.height')}: at most the bounds' height {ck.fmt(top)} m, "
            f"got {ck.fmt(cfg['door']['height'])}"
        )
    w = cfg["window"]
    if w["sill"][1] + w["height"][1] > top:
        raise ConfigError(
            f"{ck.join(path, 'window')}: the highest sill plus the tallest window "
            f"({ck.fmt(w['sill'][1] + w['height'][1])} m) must stay under the bounds' height {ck.fmt(top)} m"
        )


def draw(template: World, cfg: Mapping[str, Any], rng: np.random.Generator) -> World:
    """Draw the walls and their openings (see the module docstring)."""
    start, goal = draw_endpoints(template, cfg, rng, lambda p: obstacle_containing(template, p) is None)
    x_lo = start.position[0] + cfg["clear_radius"]
    x_hi = (goal.position[0] if goal is not None else template.bounds_max[0]) - cfg["clear_radius"]
    y0, y1 = float(template.bounds_min[1]), float(template.bounds_max[1])
    yc, half_y = (y0 + y1) / 2, (y1 - y0) / 2
    n = integer(rng, cfg["walls"])
    hint = "lower procedural.walls, procedural.spacing or procedural.yaw, or move the start and goal apart"
    for _ in Budget(cfg["max_attempts"], f"{n} walls {cfg['spacing']:g} m apart", hint):
        xs = np.sort(rng.uniform(x_lo, x_hi, n)) if x_hi > x_lo else np.full(n, x_lo)
        yaws = np.array([uniform(rng, cfg["yaw"]) for _ in range(n)])
        ts = np.array([uniform(rng, cfg["thickness"]) for _ in range(n)])
        # Each wall's centre line at the two sides of the bounds (x at y0 and at y1).
        shift = np.tan(yaws) * half_y
        ends = np.stack([xs + shift, xs - shift])  # a wall of yaw > 0 leans back (+y end toward -x)
        half_t = ts / (2 * np.cos(yaws))  # a wall's half thickness along x
        near, far = ends - half_t, ends + half_t
        if (
            x_hi > x_lo
            and near.min() >= x_lo
            and far.max() <= x_hi
            and np.all(near[:, 1:] - far[:, :-1] >= cfg["spacing"])
        ):
            break
    boxes: list[Box] = []
    for i in range(n):
        boxes += _wall(template, cfg, rng, i, float(xs[i]), yc, half_y, float(yaws[i]), float(ts[i]))
    return concrete(template, boxes, start=start, goal=goal)


def _wall(template, cfg, rng, i, xc, yc, half_y, yaw, t) -> list[Box]:
    """The boxes of wall ``i`` through ``(xc, yc)``: the pieces between its openings, and the
    lintels, sills and heads above and below them."""
    c, s = math.cos(yaw), math.sin(yaw)
    along = np.array([-s, c])  # the wall's direction in xy; u is the distance along it from (xc, yc)
    u_end = half_y / c + OVERRUN
    u_free = (half_y - cfg["edge"]) / c  # openings stay within +-u_free
    k = integer(rng, cfg["openings"])
    kinds = ["window" if rng.random() < cfg["window_share"] else "door" for _ in range(k)]
    dims = [{key: uniform(rng, rng_range) for key, rng_range in cfg[kind].items()} for kind in kinds]
    widths = np.array([d["width"] for d in dims])
    hint = "lower procedural.openings, the widths of procedural.door and .window, or procedural.pier"
    need = float(widths.sum()) + (k - 1) * cfg["pier"]
    if need > 2 * u_free:
        raise WorldGenerationError(
            f"procedural: {k} opening(s) of wall {i + 1} need {need:.2f} m with their piers, the wall "
            f"has {2 * u_free:.2f} m between its edges; {hint}"
        )
    for _ in Budget(cfg["max_attempts"], f"{k} openings in wall {i + 1}", hint):
        centres = rng.uniform(-u_free + widths / 2, u_free - widths / 2)
        order = np.argsort(centres)
        lo, hi = centres[order] - widths[order] / 2, centres[order] + widths[order] / 2
        if np.all(lo[1:] - hi[:-1] >= cfg["pier"]):
            break

    floor, top = template.floor_z, float(template.bounds_max[2])
    centre = np.array([xc, yc])

    def piece(u0: float, u1: float, z0: float, z1: float) -> Box:
        mid = centre + along * (u0 + u1) / 2
        return Box([mid[0], mid[1], (z0 + z1) / 2], [t / 2, (u1 - u0) / 2, (z1 - z0) / 2], yaw)

    boxes, u = [], -u_end
    for j, (a, b) in zip(order, zip(lo, hi, strict=True), strict=True):
        boxes.append(piece(u, a, floor, top))
        d = dims[j]
        if kinds[j] == "door":
            if floor + d["height"] < top:
                boxes.append(piece(a, b, floor + d["height"], top))
        else:
            if d["sill"] > 0:
                boxes.append(piece(a, b, floor, floor + d["sill"]))
            if floor + d["sill"] + d["height"] < top:
                boxes.append(piece(a, b, floor + d["sill"] + d["height"], top))
        u = b
    boxes.append(piece(u, u_end, floor, top))
    return boxes


register(
    "walls",
    "walls across the flight with doors and windows",
    fields=FIELDS,
    defaults=DEFAULTS,
    draw=draw,
    check=check,
)

#: The family's frame: bounds, nominal start and goal (xy), half sizes of the regions they are drawn in.
FRAME = (([0, -8, 0], [30, 8, 3]), (2, 0), (28, 0), (0.5, 5))
register_world("walls", family_preset("walls", "walls", *FRAME), "1-3 walls, each with 1-2 doors or windows")
register_world(
    "doorway",
    family_preset(
        "doorway", "walls", *FRAME, walls=1, openings=1, window_share=0.0, door={"width": [1.0, 1.4]}
    ),
    "one wall with one door 1.0-1.4 m wide",
)
register_world(
    "window",
    family_preset("window", "walls", *FRAME, walls=1, openings=1, window_share=1.0),
    "one wall with one window",
)
