"""The world: static obstacles, a flying volume, a start pose and an optional goal.

All coordinates are in the world frame (z up, metres, yaw in radians). A world is plain data;
:func:`safeteleop_gym.worlds.load_world` builds one from a preset name, a YAML/JSON file or a dict,
validating every field. Constructing these classes directly converts arrays to read-only float64
but does not validate; go through ``load_world`` for checked input.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from safeteleop_gym.occupancy_grid import OccupancyGrid


def _frozen_vec(value: Any) -> np.ndarray:
    arr = np.array(value, dtype=np.float64).reshape(3)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class Box:
    """A box obstacle: ``center`` (3,) m, ``half_extents`` (3,) m, ``yaw`` rad about z."""

    center: np.ndarray
    half_extents: np.ndarray
    yaw: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", _frozen_vec(self.center))
        object.__setattr__(self, "half_extents", _frozen_vec(self.half_extents))
        object.__setattr__(self, "yaw", float(self.yaw))

    def to_dict(self) -> dict[str, Any]:
        return {"center": self.center.tolist(), "half_extents": self.half_extents.tolist(), "yaw": self.yaw}


@dataclass(frozen=True, eq=False)
class Cylinder:
    """A vertical cylinder: ``center`` (3,) m is the middle of its axis; ``radius``, ``height`` m."""

    center: np.ndarray
    radius: float
    height: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", _frozen_vec(self.center))
        object.__setattr__(self, "radius", float(self.radius))
        object.__setattr__(self, "height", float(self.height))

    def to_dict(self) -> dict[str, Any]:
        return {"center": self.center.tolist(), "radius": self.radius, "height": self.height}


@dataclass(frozen=True, eq=False)
class Pose:
    """A start pose: ``position`` (3,) m and ``yaw`` rad."""

    position: np.ndarray
    yaw: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "position", _frozen_vec(self.position))
        object.__setattr__(self, "yaw", float(self.yaw))

    def to_dict(self) -> dict[str, Any]:
        return {"position": self.position.tolist(), "yaw": self.yaw}


@dataclass(frozen=True, eq=False)
class Goal:
    """A goal sphere: ``position`` (3,) m, reached within ``radius`` m."""

    position: np.ndarray
    radius: float = 1.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "position", _frozen_vec(self.position))
        object.__setattr__(self, "radius", float(self.radius))

    def to_dict(self) -> dict[str, Any]:
        return {"position": self.position.tolist(), "radius": self.radius}


def _digest(obj: Any) -> str:
    text = json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha1(text.encode()).hexdigest()[:16]


@dataclass(frozen=True, eq=False)
class World:
    """A concrete world.

    ``bounds_min``/``bounds_max`` (3,) bound the flying volume; its min z is solid ground, its other
    faces are not walls (leaving the volume ends an episode). A world with ``procedural`` settings
    is a template: :meth:`realize` draws its obstacles from a seed.

    Worlds are immutable (arrays are read-only), so the derived values below are computed once.
    """

    name: str
    bounds_min: np.ndarray
    bounds_max: np.ndarray
    boxes: tuple[Box, ...] = ()
    cylinders: tuple[Cylinder, ...] = ()
    start: Pose = field(default_factory=lambda: Pose(np.array([0.0, 0.0, 1.5])))
    goal: Goal | None = None
    procedural: dict[str, Any] | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "name", str(self.name))
        object.__setattr__(self, "bounds_min", _frozen_vec(self.bounds_min))
        object.__setattr__(self, "bounds_max", _frozen_vec(self.bounds_max))
        object.__setattr__(self, "boxes", tuple(self.boxes))
        object.__setattr__(self, "cylinders", tuple(self.cylinders))

    # --- identity and serialisation -------------------------------------------------------------

    def to_dict(self) -> dict[str, Any]:
        """The world in the world schema (:mod:`safeteleop_gym.worlds.schema`; plain Python types).

        ``load_world(world.to_dict())`` rebuilds an identical world (same :attr:`key`).
        """
        out: dict[str, Any] = {
            "name": self.name,
            "bounds": {"min": self.bounds_min.tolist(), "max": self.bounds_max.tolist()},
            "boxes": [b.to_dict() for b in self.boxes],
            "cylinders": [c.to_dict() for c in self.cylinders],
            "start": self.start.to_dict(),
        }
        if self.goal is not None:
            out["goal"] = self.goal.to_dict()
        if self.procedural is not None:
            out["procedural"] = json.loads(json.dumps(self.procedural))
        return out

    @cached_property
    def key(self) -> str:
        """A short hash of everything but the name: equal keys mean the same world."""
        d = self.to_dict()
        d.pop("name")
        return _digest(d)

    @cached_property
    def geometry_key(self) -> str:
        """A short hash of the bounds and obstacles only: what a simulator's static bodies depend on.

        Two worlds that differ only in start, goal or name share it, so the bodies can be kept.
        """
        d = self.to_dict()
        return _digest({k: d[k] for k in ("bounds", "boxes", "cylinders", "procedural") if k in d})

    # --- procedural worlds ----------------------------------------------------------------------

    @property
    def is_procedural(self) -> bool:
        """Whether this world is a template whose obstacles :meth:`realize` draws."""
        return self.procedural is not None

    def realize(self, seed: int | np.random.Generator) -> World:
        """The concrete world drawn from ``np.random.default_rng(seed)``; ``self`` if not procedural.

        Same seed, identical world (equal :attr:`key`); see :mod:`safeteleop_gym.worlds.procedural`
        for the generators, what each draws and why its worlds are reachable.
        """
        if self.procedural is None:
            return self
        from safeteleop_gym.worlds.registry import GENERATORS

        return GENERATORS.resolve(self.procedural["generator"])(self, seed)

    # --- ground truth ---------------------------------------------------------------------------

    @property
    def floor_z(self) -> float:
        """Height of the solid ground, m (``bounds_min[2]``)."""
        return float(self.bounds_min[2])

    def in_bounds(self, points: np.ndarray) -> np.ndarray:
        """Whether points (..., 3) lie in the closed flying volume."""
        p = np.asarray(points, dtype=np.float64)
        return np.all((p >= self.bounds_min) & (p <= self.bounds_max), axis=-1)

    def distance(self, points: np.ndarray) -> np.ndarray:
        """Euclidean distance (m) from points (..., 3) to the nearest obstacle or the floor; 0 inside.

        See :func:`safeteleop_gym.worlds.ground_truth.distance`.
        """
        from safeteleop_gym.worlds.ground_truth import distance

        return distance(self, points)

    def occupancy_grid(
        self,
        resolution: float,
        *,
        origin: np.ndarray | None = None,
        shape: tuple[int, int, int] | None = None,
    ) -> OccupancyGrid:
        """Ground-truth boolean occupancy at ``resolution`` m.

        See :func:`safeteleop_gym.worlds.ground_truth.occupancy_grid` for the cell rule and the
        default extent (the bounds plus one layer of ground cells below the floor).
        """
        from safeteleop_gym.worlds.ground_truth import occupancy_grid

        return occupancy_grid(self, resolution, origin=origin, shape=shape)

    @cached_property
    def packed(self) -> tuple[np.ndarray, np.ndarray]:
        """Obstacles as arrays for kernels.

        Returns
        -------
        boxes : ndarray (nb, 8)
            ``cx, cy, cz, ex, ey, ez, cos(yaw), sin(yaw)`` (m, m, m, half extents m, -, -).
        cylinders : ndarray (nc, 5)
            ``cx, cy, cz, radius, half height`` (m).
        """
        boxes = np.zeros((len(self.boxes), 8))
        for i, b in enumerate(self.boxes):
            boxes[i, :3] = b.center
            boxes[i, 3:6] = b.half_extents
            boxes[i, 6] = np.cos(b.yaw)
            boxes[i, 7] = np.sin(b.yaw)
        cylinders = np.zeros((len(self.cylinders), 5))
        for i, c in enumerate(self.cylinders):
            cylinders[i, :3] = c.center
            cylinders[i, 3] = c.radius
            cylinders[i, 4] = 0.5 * c.height
        boxes.setflags(write=False)
        cylinders.setflags(write=False)
        return boxes, cylinders

    def __repr__(self) -> str:
        kind = ", procedural" if self.procedural is not None else ""
        return (
            f"World(name={self.name!r}, bounds={self.bounds_min.tolist()}..{self.bounds_max.tolist()}, "
            f"{len(self.boxes)} boxes, {len(self.cylinders)} cylinders{kind})"
        )
