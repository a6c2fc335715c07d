"""The worlds by name, and the generators of procedural worlds.

:func:`register_world` adds a preset: a name for a world spec (a dict of the world schema, or a
function returning one), built by ``load_world(name)`` like any file. :func:`register_generator`
adds a procedural generator (the ``procedural.generator`` field of a world): ``normalize(settings,
path, world) -> dict`` validates its settings, ``realize(template, seed) -> World`` draws a world.
Modules of this package register what they define; both registries import them before the first
lookup, so a new preset or a new family of procedural worlds is one module.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

from safeteleop_gym.registry import Entry, Registry

WORLDS = Registry("world", packages=("safeteleop_gym.worlds",))
"""Preset name -> world spec."""
GENERATORS = Registry("generator", packages=("safeteleop_gym.worlds",))
"""Procedural generator name -> ``realize`` (its ``normalize`` in the entry's meta)."""


def register_world(
    name: str, spec: Mapping[str, Any] | Callable[[], Mapping[str, Any]], summary: str = "", **kw: Any
) -> Entry:
    """Add a preset world: ``spec`` is a dict of the world schema, or a function returning one."""
    return WORLDS.register_spec(name, spec, summary, **kw)


def world_names() -> tuple[str, ...]:
    """The preset names ``load_world`` (and ``gym.make(..., world=...)``) accepts."""
    return WORLDS.names()


def world_spec(name: str) -> dict[str, Any]:
    """A fresh copy of the world dict of preset ``name`` (ConfigError listing the presets if unknown)."""
    return WORLDS.spec(name, "world")


def register_generator(
    name: str,
    realize: Callable[..., Any],
    normalize: Callable[[Any, str, Any], dict[str, Any]],
    summary: str = "",
    *,
    overwrite: bool = False,
) -> Entry:
    """Add a procedural generator: ``normalize(settings, path, world)``, ``realize(template, seed)``."""
    return GENERATORS.register(name, realize, summary, overwrite=overwrite, normalize=normalize)
