"""Project exceptions, all under one base class.

Invalid user input is also a :class:`ValueError` (or :class:`TypeError`) so that ordinary
``except ValueError`` handling works; messages name the offending field.
"""

from __future__ import annotations


class SafeTeleopError(Exception):
    """Base class of every exception this project raises on purpose."""


class ConfigError(SafeTeleopError, ValueError):
    """A world, sensor, fault or parameter specification is invalid.

    The message starts with the path of the bad field, e.g. ``boxes[3].half_extents: ...``.
    """


class WorldGenerationError(ConfigError):
    """A procedural world's settings leave no room for what they ask, within the draw budget.

    Raised when a world is realised (at ``reset``), naming the settings to change.
    """


class ActionError(SafeTeleopError, ValueError):
    """An action has the wrong shape or holds non-finite values."""


class BackendError(SafeTeleopError, RuntimeError):
    """A vehicle backend failed (link lost, vehicle not responding, log unreadable)."""


class FlightLogError(BackendError):
    """A flight log cannot be read or written.

    The message names the file, the line and the field, e.g.
    ``flight log 'f.jsonl' line 7: frame.sonar_range: must be 6 numbers, got 5``.
    """


class DependencyNotInstalled(SafeTeleopError, ImportError):
    """An optional dependency is missing; the message says which extra installs it."""
