"""The validators every configuration shares: one argument order, one message style.

Each takes the field path first (``"sensors.sonars[2].fov"``, ``"margin"``) and the value second,
returns the value converted (``float``, ``int``, a tuple), and raises
:class:`~safeteleop_gym.errors.ConfigError` with a one-line message that starts with the path:
``margin: must be a number >= 0, got -1``. Booleans are not numbers here.

Configuration objects are frozen dataclasses that call these in ``__post_init__``, so an invalid
object cannot be built (docs/architecture.md, "Configuration").
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence
from typing import Any

from safeteleop_gym.errors import ConfigError


def _show(value: Any) -> str:
    return f"{value:g}" if isinstance(value, float) else repr(value)


def _number_or(path: str, value: Any, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(float(value)):
        raise ConfigError(f"{path}: must be {what}, got {_show(value)}")
    return float(value)


def number(path: str, value: Any) -> float:
    """``value`` as a finite float."""
    return _number_or(path, value, "a finite number")


def positive(path: str, value: Any) -> float:
    """``value`` as a finite float > 0."""
    x = _number_or(path, value, "a positive number")
    if not x > 0:
        raise ConfigError(f"{path}: must be a positive number, got {_show(value)}")
    return x


def non_negative(path: str, value: Any) -> float:
    """``value`` as a finite float >= 0."""
    x = _number_or(path, value, "a number >= 0")
    if not x >= 0:
        raise ConfigError(f"{path}: must be a number >= 0, got {_show(value)}")
    return x


def in_range(path: str, value: Any, lo: float, hi: float, *, open_lo: bool = False) -> float:
    """``value`` as a float in ``[lo, hi]`` (``(lo, hi]`` with ``open_lo``)."""
    x = number(path, value)
    if not ((x > lo if open_lo else x >= lo) and x <= hi):
        interval = f"{'(' if open_lo else '['}{lo:g}, {hi:g}]"
        raise ConfigError(f"{path}: must be in {interval}, got {_show(value)}")
    return x


def integer(path: str, value: Any, lo: int | None = None, hi: int | None = None) -> int:
    """``value`` as an int (a float with an integral value is accepted) within ``[lo, hi]``."""
    ok = not isinstance(value, bool) and isinstance(value, numbers.Real) and float(value).is_integer()
    if not ok or (lo is not None and value < lo) or (hi is not None and value > hi):
        bounds = "" if lo is None and hi is None else f" in [{lo}, {'inf' if hi is None else hi}]"
        raise ConfigError(f"{path}: must be an integer{bounds}, got {value!r}")
    return int(value)


def vector3(path: str, value: Any, *, lo: float | None = None, strict: bool = False) -> tuple[float, ...]:
    """``value`` as 3 finite floats, each ``>= lo`` (``> lo`` with ``strict``) when ``lo`` is given."""
    if isinstance(value, str | bytes) or not isinstance(value, Sequence | _ndarray()) or len(value) != 3:
        raise ConfigError(f"{path}: must be 3 numbers, got {value!r}")
    out = tuple(number(f"{path}[{i}]", v) for i, v in enumerate(value))
    if lo is not None and not all(v > lo if strict else v >= lo for v in out):
        raise ConfigError(f"{path}: every entry must be {'>' if strict else '>='} {lo:g}, got {list(out)}")
    return out


def one_of(path: str, value: Any, choices: Sequence[Any]) -> Any:
    """``value`` if it is one of ``choices``."""
    if value not in choices:
        raise ConfigError(f"{path}: must be one of {', '.join(map(repr, choices))}, got {value!r}")
    return value


def _ndarray() -> type:
    import numpy as np

    return np.ndarray
