"""The world: static obstacles, a flying volume, a start pose and an optional goal.

All coordinates are in the world frame (z up, metres, yaw in radians). A world is plain data;
:func:`safeteleop_gym.worlds.load_world` builds one from a preset name, a YAML/JSON file or a dict,
validating every field.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass(frozen=True, eq=False)
class Box:
    """A box obstacle: ``center`` (3,) m, ``half_extents`` (3,) m, ``yaw`` rad about z."""

    center: np.ndarray
    half_extents: np.ndarray
    yaw: float = 0.0


@dataclass(frozen=True, eq=False)
class Cylinder:
    """A vertical cylinder: ``center`` (3,) m is the middle of its axis; ``radius``, ``height`` m."""

    center: np.ndarray
    radius: float
    height: float


@dataclass(frozen=True, eq=False)
class Pose:
    """A start pose: ``position`` (3,) m and ``yaw`` rad."""

    position: np.ndarray
    yaw: float = 0.0


@dataclass(frozen=True, eq=False)
class Goal:
    """A goal sphere: ``position`` (3,) m, reached within ``radius`` m."""

    position: np.ndarray
    radius: float = 1.0


@dataclass(frozen=True, eq=False)
class World:
    """A concrete world.

    ``bounds_min``/``bounds_max`` (3,) bound the flying volume; its min z is solid ground, its other
    faces are not walls (leaving the volume ends an episode). A world with ``procedural`` settings
    is a template: :meth:`realize` draws its obstacles from a seed.
    """

    name: str
    bounds_min: np.ndarray
    bounds_max: np.ndarray
    boxes: tuple[Box, ...] = ()
    cylinders: tuple[Cylinder, ...] = ()
    start: Pose = field(default_factory=lambda: Pose(np.array([0.0, 0.0, 1.5])))
    goal: Goal | None = None
    procedural: dict[str, Any] | None = None
