"""The validators every configuration shares: one argument order, one message style.

Each takes the field path first (``"sensors.sonars[2].fov"``, ``"margin"``) and the value second,
returns the value converted (``float``, ``int``, a tuple), and raises
:class:`~safeteleop_gym.errors.ConfigError` with a one-line message that starts with the path:
``margin: must be a number >= 0, got -1``. Booleans are not numbers here.

Configuration objects are frozen dataclasses that call these in ``__post_init__``, so an invalid
object cannot be built (docs/architecture.md, "Configuration").

Whatever a user passes, these answer in bounded time with a bounded message: an integer too large
for a float (``10**400``) is "not finite", never an ``OverflowError``; :func:`show` prints any value
(a 5000-digit integer, a list that contains itself, a million nested lists) in at most
:data:`SHOW_LIMIT` characters.
"""

from __future__ import annotations

import math
import numbers
import reprlib
from collections.abc import Sequence
from typing import Any

from safeteleop_gym.errors import ConfigError

SHOW_LIMIT = 80
"""Most characters :func:`show` prints of a value."""


class _Repr(reprlib.Repr):
    """``reprlib`` (depth, length and self-reference safe) that also prints huge numbers briefly."""

    def __init__(self) -> None:
        super().__init__()
        self.maxlevel, self.maxlist, self.maxtuple, self.maxdict = 3, 6, 6, 4
        self.maxstring, self.maxother = 40, 40

    def repr_int(self, x: int, level: int) -> str:
        if abs(x) < 10**15:
            return repr(x)
        digits = int(x.bit_length() * math.log10(2)) + 1  # str(x) itself fails beyond 4300 digits
        return f"{'-' if x < 0 else ''}<an integer of about {digits} digits>"

    def repr_float(self, x: float, level: int) -> str:
        return f"{x:g}"

    # numpy scalars print as plain numbers, not as ``np.float64(1.5)``
    repr_float64 = repr_float32 = repr_float16 = repr_float

    def repr_int64(self, x: Any, level: int) -> str:
        return self.repr_int(int(x), level)

    repr_int32 = repr_int16 = repr_int8 = repr_uint64 = repr_uint32 = repr_uint16 = repr_uint8 = repr_int64


_REPR = _Repr()


def show(value: Any) -> str:
    """A short, safe text form of any value for an error message (never raises, never hangs)."""
    try:
        text = _REPR.repr(value)
    except Exception:  # noqa: BLE001  (a user object whose __repr__ fails)
        text = f"<{type(value).__name__}>"
    return text if len(text) <= SHOW_LIMIT else text[: SHOW_LIMIT - 3] + "..."


def real(value: Any) -> float | None:
    """``value`` as a float if it is a real number (not a bool), else None.

    An integer beyond the float range becomes ``inf`` with its sign (it is a number, just not a
    finite one), so callers report "must be finite" instead of raising ``OverflowError``.
    """
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        return None
    try:
        return float(value)
    except OverflowError:
        return math.inf if value > 0 else -math.inf
    except (TypeError, ValueError):  # a Real subclass that will not convert
        return None


def _number_or(path: str, value: Any, what: str) -> float:
    x = real(value)
    if x is None or not math.isfinite(x):
        raise ConfigError(f"{path}: must be {what}, got {show(value)}")
    return x


def number(path: str, value: Any) -> float:
    """``value`` as a finite float."""
    return _number_or(path, value, "a finite number")


def positive(path: str, value: Any) -> float:
    """``value`` as a finite float > 0."""
    x = _number_or(path, value, "a positive number")
    if not x > 0:
        raise ConfigError(f"{path}: must be a positive number, got {show(value)}")
    return x


def non_negative(path: str, value: Any) -> float:
    """``value`` as a finite float >= 0."""
    x = _number_or(path, value, "a number >= 0")
    if not x >= 0:
        raise ConfigError(f"{path}: must be a number >= 0, got {show(value)}")
    return x


def at_most(path: str, value: float, limit: float, unit: str = "") -> float:
    """``value`` (a float already checked) if it is at most ``limit``."""
    if not value <= limit:
        raise ConfigError(f"{path}: must be at most {limit:g}{' ' + unit if unit else ''}, got {show(value)}")
    return value


def in_range(path: str, value: Any, lo: float, hi: float, *, open_lo: bool = False) -> float:
    """``value`` as a float in ``[lo, hi]`` (``(lo, hi]`` with ``open_lo``)."""
    x = number(path, value)
    if not ((x > lo if open_lo else x >= lo) and x <= hi):
        interval = f"{'(' if open_lo else '['}{lo:g}, {hi:g}]"
        raise ConfigError(f"{path}: must be in {interval}, got {show(value)}")
    return x


def integer(path: str, value: Any, lo: int | None = None, hi: int | None = None) -> int:
    """``value`` as an int (a float with an integral value is accepted) within ``[lo, hi]``."""
    x = real(value)
    ok = x is not None and math.isfinite(x) and x.is_integer()
    if not ok or (lo is not None and value < lo) or (hi is not None and value > hi):
        bounds = "" if lo is None and hi is None else f" in [{lo}, {'inf' if hi is None else hi}]"
        raise ConfigError(f"{path}: must be an integer{bounds}, got {show(value)}")
    return int(value)


def vector3(path: str, value: Any, *, lo: float | None = None, strict: bool = False) -> tuple[float, ...]:
    """``value`` as 3 finite floats, each ``>= lo`` (``> lo`` with ``strict``) when ``lo`` is given."""
    if isinstance(value, str | bytes) or not isinstance(value, Sequence | _ndarray()) or len(value) != 3:
        raise ConfigError(f"{path}: must be 3 numbers, got {show(value)}")
    out = tuple(number(f"{path}[{i}]", v) for i, v in enumerate(value))
    if lo is not None and not all(v > lo if strict else v >= lo for v in out):
        raise ConfigError(f"{path}: every entry must be {'>' if strict else '>='} {lo:g}, got {list(out)}")
    return out


def one_of(path: str, value: Any, choices: Sequence[Any]) -> Any:
    """``value`` if it is one of ``choices``."""
    try:
        known = any(value == c and type(value) is type(c) for c in choices)
    except Exception:  # noqa: BLE001  (an array, or a value whose == raises)
        known = False
    if not known:
        raise ConfigError(f"{path}: must be one of {', '.join(map(repr, choices))}, got {show(value)}")
    return value


def _ndarray() -> type:
    import numpy as np

    return np.ndarray
