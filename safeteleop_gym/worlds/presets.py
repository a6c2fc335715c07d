"""The preset worlds, as data in the world schema (see :mod:`safeteleop_gym.worlds.schema`).

Each is registered (:func:`~safeteleop_gym.worlds.registry.register_world`); ``load_world(name)``
validates and builds them like any user file. A new preset is one more entry here. Every preset
has a goal (for ``task="goal"``); floors are solid ground and, as everywhere, the other faces of
the bounds are not walls: rooms that have walls and ceilings carry them as boxes.

=================== ===========================================================================
``paper-wall``      Paper scenario 1 (Fig. 6-7): a wall across the path 20 m ahead, far beyond
                    sonar range. The goal is off the +x line, so a full-speed straight pilot hits
                    the wall rather than succeeding.
``paper-wall-follow`` Paper scenario 2 (Fig. 8-9): a 44 m wall parallel to x, 8.9 m to the left of
                    the start: approach it, follow it, separate and re-approach.
``room``            A 12 x 10 x 3 m room (walls and ceiling), four pillars, one on the diagonal
                    from the start to the goal in the far corner.
``warehouse``       30 x 20 x 5 m hall with walls and roof: four rows of 3.5 m shelves split by a
                    cross aisle with three columns; the goal lies in an aisle (the paper's
                    search-and-rescue target).
``corridor``        An L-shaped corridor 2.8 m wide and 3 m high: 22 m along +x, a left turn,
                    17 m along +y.
``clutter``         Procedural: 6-10 yawed boxes and 8-14 pillars in a 30 x 20 x 4 m open volume,
                    1.5 m apart, 3 m clear of start and goal (see :mod:`.clutter`).
=================== ===========================================================================
"""

from __future__ import annotations

from typing import Any

from safeteleop_gym.worlds.registry import register_world


def _r(x: float) -> float:
    return round(float(x), 6)


def _box(center, half_extents, yaw: float = 0.0) -> dict[str, Any]:
    return {"center": [_r(v) for v in center], "half_extents": [_r(v) for v in half_extents], "yaw": yaw}


def _pillar(x: float, y: float, radius: float, height: float) -> dict[str, Any]:
    return {"center": [_r(x), _r(y), _r(height / 2)], "radius": radius, "height": height}


def _shell(
    x0: float, x1: float, y0: float, y1: float, height: float, t: float = 0.2, ceiling: bool = True
) -> list[dict[str, Any]]:
    """Walls of thickness ``t`` outside the interior ``[x0, x1] x [y0, y1] x [0, height]``, and a ceiling."""
    cx, cy, hx, hy, hz = (x0 + x1) / 2, (y0 + y1) / 2, (x1 - x0) / 2, (y1 - y0) / 2, height / 2
    walls = [
        _box([x0 - t / 2, cy, hz], [t / 2, hy + t, hz]),  # west
        _box([x1 + t / 2, cy, hz], [t / 2, hy + t, hz]),  # east
        _box([cx, y0 - t / 2, hz], [hx + t, t / 2, hz]),  # south
        _box([cx, y1 + t / 2, hz], [hx + t, t / 2, hz]),  # north
    ]
    if ceiling:
        walls.append(_box([cx, cy, height + t / 2], [hx + t, hy + t, t / 2]))
    return walls


def _shelves() -> list[dict[str, Any]]:
    """Four rows along x (1.2 m deep, 3.5 m high) at y = 4, 8, 12, 16, each cut at x = 13.5..16.5."""
    rows = []
    for y in (4.0, 8.0, 12.0, 16.0):
        for x0, x1 in ((4.0, 13.5), (16.5, 26.0)):
            rows.append(_box([(x0 + x1) / 2, y, 1.75], [(x1 - x0) / 2, 0.6, 1.75]))
    return rows


_PRESETS: dict[str, dict[str, Any]] = {
    "paper-wall": {
        "name": "paper-wall",
        "bounds": {"min": [-2.0, -10.0, 0.0], "max": [30.0, 10.0, 4.0]},
        "boxes": [_box([20.0, 0.0, 2.0], [0.1, 10.0, 2.0])],
        "cylinders": [],
        "start": {"position": [0.0, 0.0, 1.5], "yaw": 0.0},
        "goal": {"position": [14.0, -7.0, 1.5], "radius": 1.0},
    },
    "paper-wall-follow": {
        "name": "paper-wall-follow",
        "bounds": {"min": [-5.0, -6.0, 0.0], "max": [45.0, 12.0, 4.0]},
        "boxes": [_box([20.0, 9.0, 2.0], [22.0, 0.1, 2.0])],
        "cylinders": [],
        "start": {"position": [0.0, 0.0, 1.5], "yaw": 0.0},
        "goal": {"position": [36.0, 6.0, 1.5], "radius": 1.0},
    },
    "room": {
        "name": "room",
        "bounds": {"min": [-0.5, -0.5, 0.0], "max": [12.5, 10.5, 3.5]},
        "boxes": _shell(0.0, 12.0, 0.0, 10.0, 3.0),
        "cylinders": [
            _pillar(6.0, 5.0, 0.3, 3.0),
            _pillar(3.5, 6.5, 0.3, 3.0),
            _pillar(8.5, 3.0, 0.3, 3.0),
            _pillar(9.5, 6.0, 0.3, 3.0),
        ],
        "start": {"position": [1.5, 1.5, 1.5], "yaw": 0.0},
        "goal": {"position": [10.5, 8.5, 1.5], "radius": 1.0},
    },
    "warehouse": {
        "name": "warehouse",
        "bounds": {"min": [-0.5, -0.5, 0.0], "max": [30.5, 20.5, 5.5]},
        "boxes": _shell(0.0, 30.0, 0.0, 20.0, 5.0) + _shelves(),
        "cylinders": [_pillar(15.0, y, 0.25, 5.0) for y in (6.0, 10.0, 14.0)],
        "start": {"position": [2.0, 2.0, 1.5], "yaw": 0.0},
        "goal": {"position": [24.0, 14.0, 1.5], "radius": 1.0},
    },
    "corridor": {
        "name": "corridor",
        "bounds": {"min": [-2.5, -2.0, 0.0], "max": [20.5, 16.5, 3.5]},
        # Interior: x -2..20 at |y| < 1.4, then x 17.2..20 up to y = 16; walls 0.2 m, ceiling at 3 m.
        "boxes": [
            _box([9.0, -1.5, 1.5], [11.2, 0.1, 1.5]),  # south wall of the first leg
            _box([7.5, 1.5, 1.5], [9.7, 0.1, 1.5]),  # north wall of the first leg, up to the turn
            _box([-2.1, 0.0, 1.5], [0.1, 1.6, 1.5]),  # end cap behind the start
            _box([20.1, 7.3, 1.5], [0.1, 8.9, 1.5]),  # outer wall of the turn and east wall of the second leg
            _box([17.1, 8.8, 1.5], [0.1, 7.4, 1.5]),  # west wall of the second leg
            _box([18.6, 16.1, 1.5], [1.6, 0.1, 1.5]),  # end cap beyond the goal
            _box([9.0, 7.3, 3.1], [11.2, 8.9, 0.1]),  # ceiling
        ],
        "cylinders": [],
        "start": {"position": [0.0, 0.0, 1.5], "yaw": 0.0},
        "goal": {"position": [18.6, 14.0, 1.5], "radius": 1.0},
    },
    "clutter": {
        "name": "clutter",
        "bounds": {"min": [0.0, -10.0, 0.0], "max": [30.0, 10.0, 4.0]},
        "boxes": [],
        "cylinders": [],
        "start": {"position": [2.0, 0.0, 1.5], "yaw": 0.0},
        "goal": {"position": [28.0, 0.0, 1.5], "radius": 1.0},
        "procedural": {
            "generator": "clutter",
            "boxes": {
                "count": [6, 10],
                "half_extents": {"min": [0.3, 0.3, 1.0], "max": [1.5, 1.5, 2.0]},
                "yaw": [0.0, 3.141592653589793],
            },
            "cylinders": {"count": [8, 14], "radius": [0.15, 0.5], "height": [2.5, 4.0]},
            "min_gap": 1.5,
            "clear_radius": 3.0,
        },
    },
}
for _name, _spec in _PRESETS.items():
    register_world(_name, _spec)
