"""Worlds: static obstacles in a flying volume, presets, seeded clutter and ground truth.

``load_world(spec)`` builds a validated :class:`World` from a preset name (:func:`world_names`;
add one with :func:`register_world`), a YAML/JSON file or a dict (schema in
:mod:`safeteleop_gym.worlds.schema`); ``World.realize(seed)`` draws a procedural world;
``World.occupancy_grid(resolution)`` and ``World.distance(points)`` give ground truth.
"""

from safeteleop_gym.worlds.registry import register_generator, register_world, world_names
from safeteleop_gym.worlds.schema import load_world
from safeteleop_gym.worlds.world import Box, Cylinder, Goal, Pose, World

__all__ = [
    "Box",
    "Cylinder",
    "Goal",
    "Pose",
    "World",
    "load_world",
    "register_generator",
    "register_world",
    "world_names",
]
