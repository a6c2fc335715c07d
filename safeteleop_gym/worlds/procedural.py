"""Procedural worlds: the generators by name, and what they share.

A world with a ``procedural`` field is a *template*; ``World.realize(seed)`` hands it to the
generator its ``generator`` names (:data:`~safeteleop_gym.worlds.registry.GENERATORS`), which
draws a concrete world from ``numpy.random.default_rng(seed)``. Same settings and seed, same world.

=============== ===================================================== ============================
generator       draws                                                 module
=============== ===================================================== ============================
``clutter``     yawed boxes and pillars standing on the floor         :mod:`.clutter`
``forest``      thin pillars (radius down to 0.1 m) at a minimum gap  :mod:`.forest`
``walls``       walls across the flight with doors and windows        :mod:`.walls`
``corridors``   a walled corridor with turns: L, T or zigzag          :mod:`.corridors`
``overhangs``   a hall with beams, shelves and low ceilings           :mod:`.overhangs`
=============== ===================================================== ============================

What every generator promises:

* **Validated settings.** Every field is checked when the world is loaded, with errors that
  name its path (``procedural.gap: ...``); the defaults are filled in, so the template's key
  covers them.
* **Reachable by construction.** Each module's docstring says why a vehicle of the stated
  diameter can fly from the start to the goal in every world it draws.
* **A bounded budget.** Rejection sampling draws at most ``max_attempts`` times per thing it
  places; a generator that runs out raises :class:`~safeteleop_gym.errors.WorldGenerationError`
  naming the settings to change (``clutter`` alone skips the obstacle instead, its counts being
  upper bounds). Spacing tests against placed obstacles share one budget per world
  (:class:`Placement`, :data:`MAX_WORK`), so that many obstacles with a large ``max_attempts``
  fail in about a second instead of running for minutes. Budgets count draws and tests, not
  seconds, so that a world stays a function of its seed on any machine.
* **Start and goal** are the template's, or drawn in ``start_region`` / ``goal_region`` (xy
  rectangles, the template's heights) where a generator takes them.

:func:`register` adds a generator with declarative settings
(:func:`~safeteleop_gym.worlds.registry.register_generator` one with its own ``normalize``); a
world file then names it like a built-in one.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from safeteleop_gym.errors import WorldGenerationError
from safeteleop_gym.worlds import _checks as ck
from safeteleop_gym.worlds import footprints as fp
from safeteleop_gym.worlds.registry import register_generator
from safeteleop_gym.worlds.settings import Field, Integer, Region, normalize
from safeteleop_gym.worlds.world import Box, Cylinder, Goal, Pose, World

#: Settings every generator that draws its own start and goal takes.
ENDPOINT_FIELDS: dict[str, Field] = {"start_region": Region(), "goal_region": Region()}
ENDPOINT_DEFAULTS: dict[str, Any] = {"start_region": None, "goal_region": None}
MAX_ATTEMPTS_FIELD = Integer(minimum=1, maximum=100_000)

Draw = Callable[[World, Mapping[str, Any], np.random.Generator], World]
Check = Callable[[dict[str, Any], str, World], None]


def register(
    name: str,
    summary: str,
    *,
    fields: Mapping[str, Field],
    defaults: Mapping[str, Any],
    draw: Draw,
    check: Check | None = None,
) -> None:
    """Register a generator whose settings are declared (:mod:`safeteleop_gym.worlds.settings`).

    Parameters
    ----------
    name : str
        What ``procedural.generator`` names.
    summary : str
        One line for listings.
    fields, defaults : mappings
        Its settings and the value of each when a world does not give it.
    draw : callable
        ``draw(template, settings, rng) -> World``, ``settings`` the template's normalised
        ``procedural`` mapping.
    check : callable, optional
        ``check(settings, path, template)``: constraints between fields, raising ConfigError.
    """

    def normalize_settings(value: Any, path: str, world: World) -> dict[str, Any]:
        out = normalize(value, path, fields, defaults, world)
        if check is not None:
            check(out, path, world)
        return out

    def realize(template: World, seed: int | np.random.Generator) -> World:
        return draw(template, template.procedural, rng_from(seed))

    register_generator(name, realize, normalize_settings, summary)


def rng_from(seed: int | np.random.Generator) -> np.random.Generator:
    """``seed`` as a Generator: a non-negative integer seeds ``default_rng``; a Generator is used."""
    if isinstance(seed, np.random.Generator):
        return seed
    if isinstance(seed, int | np.integer) and not isinstance(seed, bool) and seed >= 0:
        return np.random.default_rng(int(seed))
    raise ValueError(f"seed: must be a non-negative integer or a numpy Generator, got {seed!r}")


def family_preset(
    name: str,
    generator: str,
    bounds: tuple[list[float], list[float]],
    start: tuple[float, float],
    goal: tuple[float, float],
    region: tuple[float, float] | None,
    **settings: Any,
) -> dict[str, Any]:
    """A world family's preset: open ``bounds``, a nominal start and goal in xy (at 1.5 m, yaw 0),
    the rectangles of half sizes ``region`` around them where each world draws its own (None:
    the generator places them), and the generator's ``settings``."""
    procedural: dict[str, Any] = {"generator": generator, **settings}
    if region is not None:
        for key, (x, y) in (("start_region", start), ("goal_region", goal)):
            procedural[key] = {"min": [x - region[0], y - region[1]], "max": [x + region[0], y + region[1]]}
    return {
        "name": name,
        "bounds": {"min": list(bounds[0]), "max": list(bounds[1])},
        "start": {"position": [start[0], start[1], 1.5], "yaw": 0.0},
        "goal": {"position": [goal[0], goal[1], 1.5], "radius": 1.0},
        "procedural": procedural,
    }


# --- shared by the generators --------------------------------------------------------------------


class Budget:
    """Counts draws of one thing a generator places; raises once ``limit`` draws are spent.

    Parameters
    ----------
    limit : int
        Draws allowed (the settings' ``max_attempts``).
    what : str
        What is being placed, for the error (``"pillar 12 of 30"``).
    hint : str
        Which settings to change, for the error.
    """

    def __init__(self, limit: int, what: str, hint: str) -> None:
        self.limit, self.what, self.hint = int(limit), what, hint

    def __iter__(self):
        yield from range(self.limit)
        raise WorldGenerationError(
            f"procedural: no room for {self.what} after {self.limit} draws (max_attempts); {self.hint}"
        )


MAX_WORK = 200_000
"""Work one world's spacing tests may take: a bounding-circle test costs 1, an exact footprint
distance :data:`EXACT_COST` (about 1 and 50-200 us of CPU): 2000 exact tests or 200 000 cheap
ones, a second or two. The presets take at most 8100 (over seeds 0-99)."""
EXACT_COST = 100


class Placement:
    """The footprints placed so far, and the work spent testing new ones against them.

    Parameters
    ----------
    placed : list of (Footprint, (z_lo, z_hi) or None)
        What is already there (the template's obstacles); ``None``: every height.
    hint : str
        Which settings to change, for the error once :data:`MAX_WORK` is spent.
    """

    def __init__(self, placed: list[tuple[fp.Footprint, tuple[float, float] | None]], hint: str) -> None:
        self.placed = [(f, zr, fp.bounding_radius(f)) for f, zr in placed]
        self.hint = hint
        self.work = 0

    def clear(self, f: fp.Footprint, gap: float, zr: tuple[float, float] | None = None) -> bool:
        """Whether ``f`` is at least ``gap`` from every placed footprint whose heights overlap ``zr``."""
        radius = fp.bounding_radius(f)
        cx, cy = float(f.center[0]), float(f.center[1])
        for other, ozr, oradius in self.placed:
            if zr is not None and ozr is not None and not (zr[0] < ozr[1] and ozr[0] < zr[1]):
                continue
            self._spend(1)
            if math.hypot(cx - float(other.center[0]), cy - float(other.center[1])) - radius - oradius >= gap:
                continue  # the bounding circles are far enough apart: no exact test
            self._spend(EXACT_COST)
            if fp.footprint_distance(f, other) < gap:
                return False
        return True

    def add(self, f: fp.Footprint, zr: tuple[float, float] | None = None) -> None:
        """Place ``f``."""
        self.placed.append((f, zr, fp.bounding_radius(f)))

    def _spend(self, cost: int) -> None:
        self.work += cost
        if self.work > MAX_WORK:
            raise WorldGenerationError(
                f"procedural: {len(self.placed)} obstacles placed, and the spacing tests ran out of "
                f"their budget ({MAX_WORK} units); {self.hint}"
            )


def uniform(rng: np.random.Generator, interval: list[float]) -> float:
    """One draw from ``U[lo, hi]`` (``lo`` itself when the interval is a point)."""
    lo, hi = interval
    return float(rng.uniform(lo, hi)) if hi > lo else float(lo)


def integer(rng: np.random.Generator, interval: list[int]) -> int:
    """One draw from the integers ``lo ... hi``."""
    return int(rng.integers(interval[0], interval[1] + 1))


def draw_endpoints(
    template: World, cfg: Mapping[str, Any], rng: np.random.Generator, free: Callable[[np.ndarray], bool]
) -> tuple[Pose, Goal | None]:
    """The start and goal: the template's, or drawn in ``start_region`` / ``goal_region``.

    A drawn point keeps the template's height and must satisfy ``free(xyz)``; each takes at most
    ``max_attempts`` draws.
    """
    start, goal = template.start, template.goal
    if cfg.get("start_region") is not None:
        start = Pose(_draw_point(start.position, "start", cfg, rng, free), start.yaw)
    if goal is not None and cfg.get("goal_region") is not None:
        goal = Goal(_draw_point(goal.position, "goal", cfg, rng, free), goal.radius)
    return start, goal


def _draw_point(nominal: np.ndarray, which: str, cfg: Mapping[str, Any], rng, free) -> np.ndarray:
    region = cfg[f"{which}_region"]
    lo, hi = np.array(region["min"]), np.array(region["max"])
    for _ in Budget(cfg["max_attempts"], f"the {which}", f"move or widen procedural.{which}_region"):
        p = np.array([*rng.uniform(lo, hi), nominal[2]])
        if free(p):
            return p
    raise AssertionError("unreachable")  # pragma: no cover - Budget raises when spent


def concrete(
    template: World,
    boxes: list[Box] | tuple[Box, ...] = (),
    cylinders: list[Cylinder] | tuple[Cylinder, ...] = (),
    start: Pose | None = None,
    goal: Goal | None = None,
) -> World:
    """The realised world: the template's own obstacles plus the drawn ones, no settings.

    Raises WorldGenerationError if the start or the goal ends up inside an obstacle (settings
    that put them where the generator builds, e.g. a start outside a hall's walls).
    """
    from safeteleop_gym.worlds.schema import obstacle_containing

    world = World(
        name=template.name,
        bounds_min=template.bounds_min,
        bounds_max=template.bounds_max,
        boxes=template.boxes + tuple(boxes),
        cylinders=template.cylinders + tuple(cylinders),
        start=template.start if start is None else start,
        goal=template.goal if goal is None else goal,
        procedural=None,
    )
    points = [("start", world.start.position)] + ([("goal", world.goal.position)] if world.goal else [])
    for which, p in points:
        hit = obstacle_containing(world, p)
        if hit is not None:
            raise WorldGenerationError(
                f"procedural: the {which} {ck.fmt(p)} lies inside the generated {hit}; move {which} "
                f"(or procedural.{which}_region) to where the {template.procedural['generator']} "
                "generator leaves room"
            )
    return world
