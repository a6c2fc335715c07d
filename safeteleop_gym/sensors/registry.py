"""The sensor suites by name: :func:`register_sensors`, :func:`sensor_names`.

A suite is a dict of the sensor schema (:mod:`safeteleop_gym.sensors.presets`), or a function
returning one; ``sensors="name"`` and ``{"preset": "name", ...}`` start from it. The modules of
this package register theirs; the registry imports them before its first lookup.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

from safeteleop_gym.registry import Entry, Registry

SENSORS = Registry("sensor suite", packages=("safeteleop_gym.sensors",))
"""Suite name -> spec."""


def register_sensors(
    name: str, spec: Mapping[str, Any] | Callable[[], Mapping[str, Any]], summary: str = "", **kw: Any
) -> Entry:
    """Add a sensor suite: ``spec`` is a dict of the sensor schema, or a function returning one."""
    return SENSORS.register_spec(name, spec, summary, **kw)


def sensor_names() -> tuple[str, ...]:
    """The suite names ``sensors=`` accepts."""
    return SENSORS.names()


def sensor_spec(name: str, field_path: str = "sensors") -> dict[str, Any]:
    """A fresh copy of the suite ``name`` (ConfigError naming ``field_path`` if unknown)."""
    return SENSORS.spec(name, field_path)
