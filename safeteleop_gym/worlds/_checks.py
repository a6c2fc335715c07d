"""Field validators shared by the world schema and the procedural generators.

Each takes the raw value and its field path (``boxes[3].half_extents``) and raises
:class:`~safeteleop_gym.errors.ConfigError` with a message that starts with that path.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from safeteleop_gym import validation
from safeteleop_gym.errors import ConfigError

MAX_COORDINATE = 10_000.0
"""m: the largest magnitude of any coordinate of a world (bounds, obstacles, start, goal)."""
MAX_ANGLE = 4 * math.pi
"""Largest yaw, rad, in either direction."""
MIN_SIZE = 1e-3
"""m: the smallest half extent, radius or height of an obstacle (1 mm)."""
MAX_SIZE = 2 * MAX_COORDINATE
"""m: the largest half extent, radius or height of an obstacle."""


def join(path: str, key: str) -> str:
    """``path.key``, or ``key`` at the top level."""
    return f"{path}.{key}" if path else key


def fmt(values: Any) -> str:
    """A short human form of a number or a vector: ``[40, 0, 1.5]`` (any value, bounded length)."""
    if isinstance(values, np.ndarray | list | tuple) and len(values) <= 6:
        if all(_is_number(v) for v in values):
            return "[" + ", ".join(fmt(v) for v in values) + "]"
    if _is_number(values):
        x = validation.real(values)
        return f"{x:g}" if x is not None and abs(x) < 1e300 else validation.show(values)
    return validation.show(values)


def fields(value: Any, path: str, allowed: Sequence[str], required: Sequence[str] = ()) -> dict[str, Any]:
    """Check that ``value`` is a mapping with only ``allowed`` keys and every ``required`` one."""
    where = path or "world"
    if not isinstance(value, Mapping):
        raise ConfigError(
            f"{where}: must be a mapping with fields {', '.join(allowed)}, got {type(value).__name__}"
        )
    for key in value:
        if not isinstance(key, str) or key not in allowed:
            name = key if isinstance(key, str) and key.strip() else repr(key)  # '' must stay visible
            raise ConfigError(f"{join(path, name)}: unknown field; expected {', '.join(allowed)}")
    for key in required:
        if key not in value:
            raise ConfigError(f"{join(path, key)}: required field missing")
    return dict(value)


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float | np.integer | np.floating) and not isinstance(
        value, bool | np.bool_
    )


def _float(value: Any) -> float:
    """A number (see :func:`_is_number`) as a float; an int beyond the float range is +-inf."""
    x = validation.real(value)
    return math.nan if x is None else x


def _string_hint(value: Any) -> str:
    if isinstance(value, str):
        try:
            float(value)
        except ValueError:
            return ""
        return " (a string; YAML reads 1e-1 as text, write 1.0e-1)"
    return ""


def number(value: Any, path: str, *, positive: bool = False, nonnegative: bool = False) -> float:
    """A finite float (not a bool); ``positive`` means > 0, ``nonnegative`` >= 0."""
    kind = "a positive number" if positive else "a non-negative number" if nonnegative else "a number"
    if not _is_number(value):
        raise ConfigError(f"{path}: must be {kind}, got {fmt(value)}{_string_hint(value)}")
    x = _float(value)
    if not math.isfinite(x):
        raise ConfigError(f"{path}: must be finite, got {fmt(value)}")
    if (positive and not x > 0) or (nonnegative and not x >= 0):
        raise ConfigError(f"{path}: must be {kind}, got {fmt(x)}")
    return x


def integer(value: Any, path: str, *, minimum: int = 0, maximum: int | None = None) -> int:
    """An int in ``[minimum, maximum]`` (a float with an integral value is accepted)."""
    ok = _is_number(value) and math.isfinite(_float(value)) and _float(value) == int(value)
    if not ok or int(value) < minimum or (maximum is not None and int(value) > maximum):
        upper = f" and <= {maximum}" if maximum is not None else ""
        raise ConfigError(f"{path}: must be an integer >= {minimum}{upper}, got {fmt(value)}")
    return int(value)


def vector(value: Any, path: str, n: int = 3, *, positive: bool = False) -> np.ndarray:
    """``n`` finite numbers as a float64 array; ``positive`` means every one > 0."""
    kind = f"{n} positive numbers" if positive else f"{n} numbers"
    seq = value.tolist() if isinstance(value, np.ndarray) else value
    if isinstance(seq, str | bytes | Mapping) or not isinstance(seq, Sequence) or len(seq) != n:
        raise ConfigError(f"{path}: must be {kind}, got {fmt(value)}")
    if not all(_is_number(v) for v in seq):
        bad = next(v for v in seq if not _is_number(v))
        raise ConfigError(f"{path}: must be {kind}, got {fmt(value)}{_string_hint(bad)}")
    arr = np.array([_float(v) for v in seq], dtype=np.float64)
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"{path}: must be {n} finite numbers, got {fmt(list(seq))}")
    if positive and not np.all(arr > 0):
        raise ConfigError(f"{path}: must be {kind}, got {fmt(arr)}")
    return arr


def position(value: Any, path: str, n: int = 3) -> np.ndarray:
    """``n`` finite coordinates, m, each within +-:data:`MAX_COORDINATE`."""
    arr = vector(value, path, n)
    if np.any(np.abs(arr) > MAX_COORDINATE):
        raise ConfigError(
            f"{path}: coordinates must lie within +-{MAX_COORDINATE:g} m, got {fmt(arr.tolist())}"
        )
    return arr


def angle(value: Any, path: str) -> float:
    """A yaw, rad, within +-:data:`MAX_ANGLE` (a number beyond was most likely given in degrees)."""
    x = number(value, path)
    if not abs(x) <= MAX_ANGLE:
        raise ConfigError(
            f"{path}: must be an angle within +-{MAX_ANGLE:.4g} rad (two turns), got {fmt(x)}; in degrees?"
        )
    return x


def size(value: Any, path: str) -> float:
    """An obstacle's size (radius, height), m, in [:data:`MIN_SIZE`, :data:`MAX_SIZE`]."""
    x = number(value, path, positive=True)
    if not MIN_SIZE <= x <= MAX_SIZE:
        raise ConfigError(f"{path}: must be in [{MIN_SIZE:g}, {MAX_SIZE:g}] m, got {fmt(x)}")
    return x


def sizes(value: Any, path: str) -> np.ndarray:
    """3 sizes (half extents), m, each in [:data:`MIN_SIZE`, :data:`MAX_SIZE`]."""
    arr = vector(value, path, positive=True)
    if np.any(arr < MIN_SIZE) or np.any(arr > MAX_SIZE):
        raise ConfigError(
            f"{path}: every entry must be in [{MIN_SIZE:g}, {MAX_SIZE:g}] m, got {fmt(arr.tolist())}"
        )
    return arr


def interval(value: Any, path: str, *, positive: bool = False, nonnegative: bool = False) -> list[float]:
    """``[lo, hi]`` with ``lo <= hi``, both finite (and > 0 / >= 0 if asked)."""
    lo, hi = vector(value, path, 2)
    if positive and not lo > 0:
        raise ConfigError(f"{path}: must be [min, max] of positive numbers, got {fmt([lo, hi])}")
    if nonnegative and not lo >= 0:
        raise ConfigError(f"{path}: must be [min, max] of non-negative numbers, got {fmt([lo, hi])}")
    if lo > hi:
        raise ConfigError(f"{path}: min must not exceed max, got {fmt([lo, hi])}")
    return [float(lo), float(hi)]


def int_range(value: Any, path: str, *, maximum: int) -> list[int]:
    """An int ``n`` (meaning ``[n, n]``) or ``[lo, hi]`` ints with ``0 <= lo <= hi <= maximum``."""
    if _is_number(value):
        n = integer(value, path, maximum=maximum)
        return [n, n]
    if isinstance(value, str | bytes | Mapping) or not isinstance(value, Sequence) or len(value) != 2:
        raise ConfigError(f"{path}: must be an integer or [min, max] integers, got {fmt(value)}")
    lo = integer(value[0], f"{path}[0]", maximum=maximum)
    hi = integer(value[1], f"{path}[1]", maximum=maximum)
    if lo > hi:
        raise ConfigError(f"{path}: min must not exceed max, got {fmt([lo, hi])}")
    return [lo, hi]


def sequence(value: Any, path: str) -> list[Any]:
    """A list (``None`` meaning empty)."""
    if value is None:
        return []
    if isinstance(value, str | bytes | Mapping) or not isinstance(value, Sequence):
        raise ConfigError(f"{path}: must be a list, got {type(value).__name__}")
    return list(value)
