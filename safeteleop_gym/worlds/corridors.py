"""A walled corridor with turns: an L, a T junction or a zigzag, with or without a ceiling.

The hard cases: the outer wall of a turn met head on, the inner corner cut by a pilot steering for
the goal, walls on both sides close enough that a 1 m cell holds wall and free space at once.
Settings (the ``procedural`` field; every field optional but ``generator``; the defaults are the
``corridors`` preset's)::

    procedural:
      generator: corridors
      shape: [L, T, zigzag]  # drawn uniformly per world
      width: [1.6, 3.0]      # m between the walls, drawn once per world
      legs: [4.0, 9.0]       # m, each leg's length along the centre line (a T's stem and arms too)
      turn: [60, 90]         # degrees, each turn of an L or a zigzag (its side drawn too)
      zigzag_legs: [3, 5]    # legs of a zigzag
      thickness: 0.2         # m, the walls
      ceiling: 0.5           # probability of a ceiling
      ceiling_height: [2.2, 3.0]   # m above the floor, its underside
      end_gap: 1.5           # m from the start and the goal to the corridor's end walls
      max_attempts: 200      # layouts drawn until one fits the bounds without crossing itself

The corridor begins behind the template's start, its first leg along the start's yaw; the goal
lies on the centre line ``end_gap`` before the far end (for a T, the end of one arm, drawn; the
other arm is a dead end), at the height and with the radius of the template's goal. Walls rise
from the floor to the top of the bounds; a ceiling is a slab from its underside to the top.

Reachability: the corridor's free space is the union of its legs' rectangles (a T's stem and
crossbar), each at least ``width`` wide and overlapping its neighbour at every joint; walls lie
outside that union (the inner wall of a turn ends at the mitre point of the two legs' inner
faces, the turns are at most 90 degrees, and legs that are not neighbours are kept apart). A
vehicle narrower than ``width`` (and than the ceiling's height, with one) flies along the centre
line from the start to the goal.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from safeteleop_gym.errors import ConfigError
from safeteleop_gym.worlds import _checks as ck
from safeteleop_gym.worlds import footprints as fp
from safeteleop_gym.worlds.procedural import (
    MAX_ATTEMPTS_FIELD,
    Budget,
    concrete,
    family_preset,
    integer,
    register,
    uniform,
)
from safeteleop_gym.worlds.registry import register_world
from safeteleop_gym.worlds.settings import Choices, Interval, IntRange, Number, Probability
from safeteleop_gym.worlds.world import Box, Goal, World

SHAPES = ("L", "T", "zigzag")
DEFAULTS: dict[str, Any] = {
    "shape": list(SHAPES),
    "width": [1.6, 3.0],
    "legs": [4.0, 9.0],
    "turn": [60.0, 90.0],
    "zigzag_legs": [3, 5],
    "thickness": 0.2,
    "ceiling": 0.5,
    "ceiling_height": [2.2, 3.0],
    "end_gap": 1.5,
    "max_attempts": 200,
}
FIELDS = {
    "shape": Choices(SHAPES),
    "width": Interval(positive=True),
    "legs": Interval(positive=True),
    "turn": Interval(limits=(0.0, 90.0)),
    "zigzag_legs": IntRange(minimum=2, maximum=12),
    "thickness": Number(positive=True),
    "ceiling": Probability(),
    "ceiling_height": Interval(positive=True),
    "end_gap": Number(nonnegative=True),
    "max_attempts": MAX_ATTEMPTS_FIELD,
}


def check(cfg: dict[str, Any], path: str, world: World) -> None:
    """The ceiling must lie under the top of the bounds and above the start and the goal."""
    top = float(world.bounds_max[2] - world.floor_z)
    if cfg["ceiling"] > 0 and cfg["ceiling_height"][1] >= top:
        raise ConfigError(
            f"{ck.join(path, 'ceiling_height')}: must stay under the bounds' height {ck.fmt(top)} m, "
            f"got {ck.fmt(cfg['ceiling_height'])}"
        )
    heights = [world.start.position[2]] + ([world.goal.position[2]] if world.goal is not None else [])
    high = max(heights) - world.floor_z
    if cfg["ceiling"] > 0 and cfg["ceiling_height"][0] <= high:
        raise ConfigError(
            f"{ck.join(path, 'ceiling_height')}: must be above the start and the goal "
            f"({ck.fmt(high)} m above the floor), got {ck.fmt(cfg['ceiling_height'])}"
        )


class _Walls:
    """Wall boxes in leg frames: ``tau`` along a leg's direction, ``lam`` to its left, from an origin."""

    def __init__(self, template: World, thickness: float) -> None:
        self.z0, self.z1 = template.floor_z, float(template.bounds_max[2])
        self.t = thickness
        self.boxes: list[Box] = []

    def rect(self, origin, heading: float, tau: tuple[float, float], lam: tuple[float, float]) -> None:
        d = np.array([math.cos(heading), math.sin(heading)])
        n = np.array([-d[1], d[0]])
        (t0, t1), (l0, l1) = sorted(tau), sorted(lam)
        mid = np.asarray(origin) + d * (t0 + t1) / 2 + n * (l0 + l1) / 2
        self.boxes.append(
            Box(
                [mid[0], mid[1], (self.z0 + self.z1) / 2],
                [(t1 - t0) / 2, (l1 - l0) / 2, (self.z1 - self.z0) / 2],
                heading,
            )
        )


def _polyline(walls: _Walls, points: np.ndarray, headings: np.ndarray, hw: float) -> bool:
    """Walls along the centre line ``points`` (n+1, 2); False when a leg is too short for its turns."""
    t = walls.t
    d = np.stack([np.cos(headings), np.sin(headings)], axis=1)
    n = np.stack([-d[:, 1], d[:, 0]], axis=1)
    legs = len(headings)
    for side in (1.0, -1.0):
        # The inner face's corner at each joint: the mitre of the two legs' offset lines.
        corner = [points[0] + side * hw * n[0]]
        for k in range(1, legs):
            corner.append(points[k] + side * hw * (n[k - 1] + n[k]) / (1.0 + n[k - 1] @ n[k]))
        corner.append(points[legs] + side * hw * n[legs - 1])
        for k in range(legs):
            length = float(np.linalg.norm(points[k + 1] - points[k]))
            t0 = float((corner[k] - points[k]) @ d[k])
            t1 = length + float((corner[k + 1] - points[k + 1]) @ d[k])
            if t1 - t0 < 0.5:
                return False
            # Past the ends, over the end walls; at a turn's outer side, over the gap at its corner.
            t0 -= t if k == 0 else _outer_extension(d[k - 1], d[k], side, t)
            t1 += t if k == legs - 1 else _outer_extension(d[k], d[k + 1], side, t)
            walls.rect(points[k], headings[k], (t0, t1), (side * hw, side * (hw + t)))
    walls.rect(points[0], headings[0], (-t, 0.0), (-hw - t, hw + t))
    walls.rect(points[legs], headings[-1], (0.0, t), (-hw - t, hw + t))
    return True


def _outer_extension(d_in: np.ndarray, d_out: np.ndarray, side: float, t: float) -> float:
    """How far a wall runs past the inner-face corner: ``t tan(turn / 2)`` on the turn's outer side."""
    cross = d_in[0] * d_out[1] - d_in[1] * d_out[0]  # > 0: a left turn, whose outer side is the right
    if cross * side >= 0:
        return 0.0
    turn = math.acos(float(np.clip(d_in @ d_out, -1.0, 1.0)))
    return t * math.tan(turn / 2)


def _route(cfg, rng, start: np.ndarray, yaw: float, hw: float) -> tuple[str, np.ndarray, np.ndarray]:
    """Draw a shape and its centre line: points (n+1, 2) from the back end wall, headings (n,)."""
    shape = cfg["shape"][int(rng.integers(len(cfg["shape"])))]
    back = start - cfg["end_gap"] * np.array([math.cos(yaw), math.sin(yaw)])
    if shape == "T":
        headings = np.array([yaw])
        lengths = [uniform(rng, cfg["legs"]) + cfg["end_gap"]]
    elif shape == "L":
        headings = np.array([yaw, yaw + rng.choice([-1.0, 1.0]) * math.radians(uniform(rng, cfg["turn"]))])
        lengths = [uniform(rng, cfg["legs"]) + cfg["end_gap"], uniform(rng, cfg["legs"])]
    else:
        m = integer(rng, cfg["zigzag_legs"])
        side = rng.choice([-1.0, 1.0])
        headings = np.full(m, yaw)
        for k in range(1, m, 2):  # the odd legs leave the axis, alternately to each side
            headings[k] += side * math.radians(uniform(rng, cfg["turn"]))
            side = -side
        lengths = [uniform(rng, cfg["legs"]) for _ in range(m)]
        lengths[0] += cfg["end_gap"]
    steps = np.array(lengths)[:, None] * np.stack([np.cos(headings), np.sin(headings)], axis=1)
    return shape, np.vstack([back, back + np.cumsum(steps, axis=0)]), headings


def _tee(walls: _Walls, cfg, rng, back: np.ndarray, yaw: float, stem: float, hw: float) -> np.ndarray:
    """A T junction at the end of a stem from ``back``: walls, and the goal's xy (end of one arm)."""
    t, gap = walls.t, cfg["end_gap"]
    left, right = uniform(rng, cfg["legs"]) + hw, uniform(rng, cfg["legs"]) + hw  # from the crossing's axis
    near, far = stem - hw, stem + hw  # the crossbar's walls, along the stem
    walls.rect(back, yaw, (-t, near), (hw, hw + t))  # the stem's walls, into the crossbar's near wall
    walls.rect(back, yaw, (-t, near), (-hw - t, -hw))
    walls.rect(back, yaw, (near - t, near), (hw, left + t))  # the crossbar's near wall, each side
    walls.rect(back, yaw, (near - t, near), (-right - t, -hw))
    walls.rect(back, yaw, (far, far + t), (-right - t, left + t))  # its far wall
    walls.rect(back, yaw, (near - t, far + t), (left, left + t))  # the arms' end walls
    walls.rect(back, yaw, (near - t, far + t), (-right - t, -right))
    walls.rect(back, yaw, (-t, 0.0), (-hw - t, hw + t))  # behind the start
    d = np.array([math.cos(yaw), math.sin(yaw)])
    n = np.array([-d[1], d[0]])
    arm = left - gap if rng.random() < 0.5 else -(right - gap)
    return back + stem * d + arm * n


def _apart(points: np.ndarray, headings: np.ndarray, hw: float, t: float) -> bool:
    """Legs that are not neighbours keep their walled strips apart."""
    strips = []
    for k, h in enumerate(headings):
        mid, length = (points[k] + points[k + 1]) / 2, float(np.linalg.norm(points[k + 1] - points[k]))
        half = np.array([length / 2 + hw + t, hw + t])
        strips.append(fp.Footprint("rect", mid, half, math.cos(h), math.sin(h)))
    return all(
        fp.footprint_distance(strips[i], strips[j]) > 0.0
        for i in range(len(strips))
        for j in range(i + 2, len(strips))
    )


def _inside(boxes: list[Box], template: World) -> bool:
    lo, hi = template.bounds_min[:2], template.bounds_max[:2]
    for b in boxes:
        blo, bhi = fp.extent(fp.box_footprint(b)[0])
        if np.any(blo < lo) or np.any(bhi > hi):
            return False
    return True


def draw(template: World, cfg: Mapping[str, Any], rng: np.random.Generator) -> World:
    """Draw a corridor (see the module docstring)."""
    start = template.start
    yaw = start.yaw
    hint = "shorten procedural.legs, narrow procedural.width or enlarge the bounds"
    for _ in Budget(cfg["max_attempts"], "a corridor inside the bounds", hint):
        hw = uniform(rng, cfg["width"]) / 2
        walls = _Walls(template, cfg["thickness"])
        shape, points, headings = _route(cfg, rng, start.position[:2], yaw, hw)
        if shape == "T":
            stem = float(np.linalg.norm(points[1] - points[0]))
            goal_xy = _tee(walls, cfg, rng, points[0], yaw, stem, hw)
        else:
            if not (_polyline(walls, points, headings, hw) and _apart(points, headings, hw, walls.t)):
                continue
            d = points[-1] - points[-2]
            goal_xy = points[-1] - cfg["end_gap"] * d / np.linalg.norm(d)
        if _inside(walls.boxes, template):
            break
    if rng.random() < cfg["ceiling"]:
        lo = np.min([fp.extent(fp.box_footprint(b)[0])[0] for b in walls.boxes], axis=0)
        hi = np.max([fp.extent(fp.box_footprint(b)[0])[1] for b in walls.boxes], axis=0)
        z0, z1 = template.floor_z + uniform(rng, cfg["ceiling_height"]), float(template.bounds_max[2])
        walls.boxes.append(Box([*(lo + hi) / 2, (z0 + z1) / 2], [*(hi - lo) / 2, (z1 - z0) / 2]))
    g = template.goal
    goal_z = g.position[2] if g is not None else start.position[2]
    goal = Goal([goal_xy[0], goal_xy[1], goal_z], g.radius if g is not None else 1.0)
    return concrete(template, walls.boxes, start=start, goal=goal)


register(
    "corridors",
    "a walled corridor with turns: L, T junction or zigzag",
    fields=FIELDS,
    defaults=DEFAULTS,
    draw=draw,
    check=check,
)

#: The family's frame: bounds (room for 45 m of zigzag turning either way), the start (the corridor's
#: entrance, heading +x) and a nominal goal (the corridor places the real one).
FRAME = (([-2, -17, 0], [45, 17, 3.2]), (0, 0), (8, 0), None)
register_world("corridors", family_preset("corridors", "corridors", *FRAME), "an L, a T junction or a zigzag")
register_world(
    "corridor-l", family_preset("corridor-l", "corridors", *FRAME, shape=["L"]), "an L: one turn, either way"
)
register_world(
    "corridor-t",
    family_preset("corridor-t", "corridors", *FRAME, shape=["T"]),
    "a T junction, the goal down one arm",
)
register_world(
    "corridor-zigzag",
    family_preset("corridor-zigzag", "corridors", *FRAME, shape=["zigzag"]),
    "a zigzag of 3-5 legs",
)
