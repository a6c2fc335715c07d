"""Declarative settings of the procedural generators: each field says what it accepts.

A generator lists its fields (``{"radius": Interval(positive=True), ...}``) and its defaults;
:func:`normalize` checks a user's ``procedural`` mapping against them, fills in every default and
returns plain JSON-able data, so a template's :attr:`~safeteleop_gym.worlds.World.key` covers the
settings in full. Errors are :class:`~safeteleop_gym.errors.ConfigError` starting with the field's
path (``procedural.door.width: min must not exceed max, got [2, 1]``).
"""

from __future__ import annotations

import copy
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from safeteleop_gym.errors import ConfigError
from safeteleop_gym.worlds import _checks as ck

if TYPE_CHECKING:
    from safeteleop_gym.worlds.world import World


class Field(Protocol):
    """One setting: ``check`` returns the normalised value or raises ConfigError naming ``path``."""

    def check(self, value: Any, path: str, world: World, default: Any) -> Any: ...


@dataclass(frozen=True)
class Number:
    """A finite number; ``positive`` (> 0) or ``nonnegative`` (>= 0); at most ``maximum``."""

    positive: bool = False
    nonnegative: bool = False
    maximum: float | None = None

    def check(self, value: Any, path: str, world: World, default: Any) -> float:
        x = ck.number(value, path, positive=self.positive, nonnegative=self.nonnegative)
        if self.maximum is not None and x > self.maximum:
            raise ConfigError(f"{path}: must be at most {ck.fmt(self.maximum)}, got {ck.fmt(x)}")
        return x


@dataclass(frozen=True)
class Probability:
    """A number in [0, 1]."""

    def check(self, value: Any, path: str, world: World, default: Any) -> float:
        x = ck.number(value, path)
        if not 0.0 <= x <= 1.0:
            raise ConfigError(f"{path}: must be a probability in [0, 1], got {ck.fmt(x)}")
        return x


@dataclass(frozen=True)
class Integer:
    """An integer in ``[minimum, maximum]``."""

    minimum: int = 0
    maximum: int | None = None

    def check(self, value: Any, path: str, world: World, default: Any) -> int:
        return ck.integer(value, path, minimum=self.minimum, maximum=self.maximum)


@dataclass(frozen=True)
class Interval:
    """``[min, max]`` drawn uniformly; a single number means ``[x, x]``.

    ``positive``/``nonnegative`` bound ``min``; ``limits`` (lo, hi) bound both ends.
    """

    positive: bool = False
    nonnegative: bool = False
    limits: tuple[float, float] | None = None

    def check(self, value: Any, path: str, world: World, default: Any) -> list[float]:
        if isinstance(value, int | float | np.integer | np.floating) and not isinstance(value, bool):
            value = [value, value]
        lo, hi = ck.interval(value, path, positive=self.positive, nonnegative=self.nonnegative)
        if self.limits is not None and (lo < self.limits[0] or hi > self.limits[1]):
            raise ConfigError(
                f"{path}: must lie in [{ck.fmt(self.limits[0])}, {ck.fmt(self.limits[1])}], "
                f"got {ck.fmt([lo, hi])}"
            )
        return [lo, hi]


@dataclass(frozen=True)
class IntRange:
    """An int ``n`` (meaning ``[n, n]``) or ``[min, max]`` ints, drawn uniformly (inclusive)."""

    minimum: int = 0
    maximum: int = 1000

    def check(self, value: Any, path: str, world: World, default: Any) -> list[int]:
        lo, hi = ck.int_range(value, path, maximum=self.maximum)
        if lo < self.minimum:
            raise ConfigError(f"{path}: must be at least {self.minimum}, got {ck.fmt([lo, hi])}")
        return [lo, hi]


@dataclass(frozen=True)
class VectorRange:
    """``{min: [...], max: [...]}`` of ``n`` positive numbers each, ``min <= max`` per axis."""

    n: int = 3

    def check(self, value: Any, path: str, world: World, default: Any) -> dict[str, list[float]]:
        d = ck.fields(value, path, ("min", "max"), required=("min", "max"))
        lo = ck.vector(d["min"], f"{path}.min", self.n, positive=True)
        hi = ck.vector(d["max"], f"{path}.max", self.n, positive=True)
        if not np.all(lo <= hi):
            raise ConfigError(f"{path}: min must not exceed max, got min {ck.fmt(lo)} max {ck.fmt(hi)}")
        return {"min": lo.tolist(), "max": hi.tolist()}


@dataclass(frozen=True)
class Region:
    """An xy rectangle ``{min: [x, y], max: [x, y]}`` inside the bounds' xy (``null``: the default)."""

    def check(self, value: Any, path: str, world: World, default: Any) -> dict[str, list[float]] | None:
        if value is None:
            return None
        r = ck.fields(value, path, ("min", "max"), required=("min", "max"))
        lo = ck.vector(r["min"], f"{path}.min", 2)
        hi = ck.vector(r["max"], f"{path}.max", 2)
        if not np.all(lo <= hi):
            raise ConfigError(
                f"{path}: min must not exceed max on either axis, got min {ck.fmt(lo)} max {ck.fmt(hi)}"
            )
        if np.any(lo < world.bounds_min[:2]) or np.any(hi > world.bounds_max[:2]):
            raise ConfigError(
                f"{path}: {ck.fmt(lo)}..{ck.fmt(hi)} lies outside the bounds' xy "
                f"{ck.fmt(world.bounds_min[:2])}..{ck.fmt(world.bounds_max[:2])}"
            )
        return {"min": lo.tolist(), "max": hi.tolist()}


@dataclass(frozen=True)
class Choices:
    """A non-empty list drawn from ``options`` (one name alone means a list of one)."""

    options: tuple[str, ...]

    def check(self, value: Any, path: str, world: World, default: Any) -> list[str]:
        items = [value] if isinstance(value, str) else value
        if isinstance(items, Mapping) or not isinstance(items, Sequence) or not items:
            choices = ", ".join(self.options)
            raise ConfigError(f"{path}: must be a non-empty list of {choices}, got {ck.fmt(value)}")
        out: list[str] = []
        for i, item in enumerate(items):
            if item not in self.options:
                choices = ", ".join(self.options)
                raise ConfigError(f"{path}[{i}]: unknown choice {ck.fmt(item)}; expected {choices}")
            if item not in out:
                out.append(item)
        return out


@dataclass(frozen=True)
class Section:
    """A nested mapping of fields; fields not given keep their defaults (``null``: all defaults)."""

    fields: Mapping[str, Field] = field(default_factory=dict)

    def check(self, value: Any, path: str, world: World, default: Any) -> dict[str, Any]:
        out = copy.deepcopy(dict(default))
        if value is None:
            return out
        given = ck.fields(value, path, tuple(self.fields))
        for key, val in given.items():
            out[key] = self.fields[key].check(val, ck.join(path, key), world, out.get(key))
        return out


def normalize(
    value: Any, path: str, fields: Mapping[str, Field], defaults: Mapping[str, Any], world: World
) -> dict[str, Any]:
    """Check a generator's settings ``value`` (with its ``generator`` key) and fill in the defaults.

    ``world`` is the template without its settings (its bounds bound regions).
    """
    given = ck.fields(value, path, ("generator", *fields), required=("generator",))
    out: dict[str, Any] = {"generator": given.pop("generator"), **copy.deepcopy(dict(defaults))}
    for key, val in given.items():
        out[key] = fields[key].check(val, ck.join(path, key), world, out.get(key))
    return out
