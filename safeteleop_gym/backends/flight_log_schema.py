"""The fields of each line of a flight log, checked as it is read.

A flight log is data from anyone (a file someone sends, a recording cut short, a flipped bit on a
card). Each check here takes the decoded JSON object of one line and either returns the typed
value it describes or raises :class:`ValueError` whose message starts with the field's path
(``frame.sonar_range[3]: must be a number, "inf", "-inf" or null, got 'x'``); the reader adds the
file and the line. The format itself is described in :mod:`safeteleop_gym.backends.flight_log`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from safeteleop_gym.backends.base import GroundTruth
from safeteleop_gym.sensor_frame import SensorFrame, SensorLayout
from safeteleop_gym.validation import real, show

MAX_SONARS = 256
"""Most sonars a logged layout may declare."""

_NON_FINITE = {"inf": math.inf, "-inf": -math.inf}
_ACTION = 4


def mapping(path: str, value: Any) -> Mapping[str, Any]:
    """``value`` if it is a JSON object."""
    if not isinstance(value, Mapping):
        raise ValueError(f"{path}: must be an object, got {show(value)}")
    return value


def field(path: str, record: Mapping[str, Any], key: str) -> Any:
    """``record[key]``, or a ValueError naming the missing field."""
    if key not in record:
        raise ValueError(f"{path}{key}: missing")
    return record[key]


def logged_number(path: str, value: Any) -> float:
    """A number as the log writes it: finite, or ``null`` (NaN), ``"inf"``, ``"-inf"``."""
    if value is None:
        return math.nan
    if isinstance(value, str) and value in _NON_FINITE:
        return _NON_FINITE[value]
    x = real(value)
    if x is None:
        raise ValueError(f'{path}: must be a number, "inf", "-inf" or null, got {show(value)}')
    return x


def finite(path: str, value: Any) -> float:
    """A finite logged number."""
    x = real(value)
    if x is None or not math.isfinite(x):
        raise ValueError(f"{path}: must be a finite number, got {show(value)}")
    return x


def numbers(path: str, value: Any, n: int) -> np.ndarray:
    """``n`` logged numbers as a float64 array."""
    if not isinstance(value, list) or len(value) != n:
        raise ValueError(f"{path}: must be a list of {n} numbers, got {show(value)}")
    return np.array([logged_number(f"{path}[{i}]", v) for i, v in enumerate(value)], dtype=np.float64)


def flag(path: str, value: Any) -> bool:
    """A JSON boolean."""
    if not isinstance(value, bool):
        raise ValueError(f"{path}: must be true or false, got {show(value)}")
    return value


def count(path: str, value: Any) -> int:
    """A non-negative JSON integer."""
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise ValueError(f"{path}: must be an integer >= 0, got {show(value)}")
    return value


def seed(path: str, value: Any) -> int | None:
    """A reset seed: an integer or null."""
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int):
        raise ValueError(f"{path}: must be an integer or null, got {show(value)}")
    return value


def layout(value: Any) -> SensorLayout:
    """The header's ``layout``."""
    d = mapping("layout", value)
    names = field("layout.", d, "names")
    if not isinstance(names, list) or not all(isinstance(x, str) for x in names):
        raise ValueError(f"layout.names: must be a list of strings, got {show(names)}")
    n = len(names)
    if not 0 < n <= MAX_SONARS:
        raise ValueError(f"layout.names: must name 1 to {MAX_SONARS} sonars, got {n}")

    def rows(key: str) -> np.ndarray:
        value = field("layout.", d, key)
        if not isinstance(value, list) or len(value) != n:
            raise ValueError(f"layout.{key}: must be a list of {n} 3-lists, got {show(value)}")
        return np.stack([numbers(f"layout.{key}[{i}]", v, 3) for i, v in enumerate(value)])

    def per_sonar(key: str) -> np.ndarray:
        return numbers(f"layout.{key}", field("layout.", d, key), n)

    try:
        return SensorLayout(
            directions=rows("directions"),
            positions=rows("positions"),
            fov=per_sonar("fov"),
            min_range=per_sonar("min_range"),
            max_range=per_sonar("max_range"),
            rate_hz=per_sonar("rate_hz"),
            names=tuple(names),
            has_altimeter=flag("layout.has_altimeter", field("layout.", d, "has_altimeter")),
        )
    except ValueError as e:
        message = str(e)
        raise ValueError(message if message.startswith("layout.") else f"layout.{message}") from None


def frame(value: Any, layout: SensorLayout) -> SensorFrame:
    """A line's ``frame``, on the header's layout."""
    d = mapping("frame", value)
    n = len(layout.names)
    status = field("frame.", d, "sonar_status")
    if not isinstance(status, list) or len(status) != n:
        raise ValueError(f"frame.sonar_status: must be a list of {n} integers in 0..2, got {show(status)}")
    for i, s in enumerate(status):
        if isinstance(s, bool) or s not in (0, 1, 2):
            raise ValueError(f"frame.sonar_status[{i}]: must be 0, 1 or 2, got {show(s)}")
    return SensorFrame(
        t=logged_number("frame.t", field("frame.", d, "t")),
        sonar_range=numbers("frame.sonar_range", field("frame.", d, "sonar_range"), n),
        sonar_status=np.array(status, dtype=np.int8),
        altitude=logged_number("frame.altitude", field("frame.", d, "altitude")),
        attitude=numbers("frame.attitude", field("frame.", d, "attitude"), 3),
        velocity=numbers("frame.velocity", field("frame.", d, "velocity"), 3),
        layout=layout,
    )


def truth(value: Any) -> GroundTruth | None:
    """A line's ``truth``: null on hardware, else the known fields (missing ones unknown)."""
    if value is None:
        return None
    d = mapping("truth", value)
    nan3 = [None, None, None]
    return GroundTruth(
        position=numbers("truth.position", d.get("position", nan3), 3),
        velocity=numbers("truth.velocity", d.get("velocity", nan3), 3),
        attitude=numbers("truth.attitude", d.get("attitude", nan3), 3),
        collision=flag("truth.collision", d.get("collision", False)),
        min_clearance=logged_number("truth.min_clearance", d.get("min_clearance")),
        out_of_bounds=flag("truth.out_of_bounds", d.get("out_of_bounds", False)),
    )


def action(path: str, value: Any) -> np.ndarray:
    """A logged action: 4 numbers."""
    return numbers(path, value, _ACTION)


def shield(value: Any) -> dict[str, Any] | None:
    """A line's ``shield`` decision: null, or an object with a string ``level``."""
    if value is None:
        return None
    d = dict(mapping("shield", value))
    if not isinstance(d.get("level"), str):
        raise ValueError(f"shield.level: must be a string, got {show(d.get('level'))}")
    return d
