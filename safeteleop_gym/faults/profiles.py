"""Fault settings: the :class:`FaultConfig` dataclass, the named profiles and :func:`resolve_faults`.

A fault configuration says how the sensor data a shield sees is corrupted on its way from the
vehicle (:class:`~safeteleop_gym.faults.injector.FaultInjector` applies it). Every field and
its valid range (a value outside raises :class:`~safeteleop_gym.errors.ConfigError` naming the
field, e.g. ``faults.sonar_dropout: must be a probability in [0, 1], got 1.5``):

==================  ============  ===============================================================
field               valid range   meaning
==================  ============  ===============================================================
``sonar_dropout``   [0, 1]        probability that a sonar reading is lost (``INVALID``, NaN),
                                  per sonar and frame
``noise_scale``     >= 0          extra Gaussian range noise on echoes, std ``noise_scale`` times
                                  the sonar's own ``noise_std`` (total std ``sqrt(1 + s^2)``
                                  times it)
``spurious_echo``   [0, 1]        probability that a sonar reports a false short echo, per sonar
                                  and frame
``spurious_range``  0 <= lo <= hi range of a false echo, m: uniform in ``[lo, hi]`` (clipped to the
                                  sonar's ``[min_range, max_range]``)
``stuck_sonar``     index or None a sonar that freezes: from ``stuck_from`` on it repeats the
                                  reading it had then, whatever it sees
``stuck_from``      >= 0          when the sonar sticks, s since the episode started
``latency``         0 to 10       sensor latency, s: the shield and the observation get the frame
                                  measured ``latency`` ago (a whole number of control periods)
``yaw_bias``        abs <= pi     added to the IMU yaw, rad (the map is built rotated)
``velocity_bias``   finite        added to the velocity estimate, m/s (3 numbers, or one for all
                                  axes); a backend without an estimate (NaN) keeps NaN
==================  ============  ===============================================================

Named profiles (:data:`PROFILES`): ``none`` (no fault), ``mild`` (a well-behaved cheap sensor
suite) and ``harsh`` (hard, but a map-keeping shield should still survive it: see
``docs/benchmark.md``, Faults).
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import numbers
import operator
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from safeteleop_gym.errors import ConfigError
from safeteleop_gym.validation import real, show

_PREFIX = "faults"
MAX_LATENCY_S = 10.0
"""Longest sensor latency, s (the frames in flight are buffered: 200 at the default 20 Hz)."""


def _number(name: str, value: Any) -> float:
    x = real(value)
    if x is None:
        raise ConfigError(f"{_PREFIX}.{name}: expected a number, got {show(value)}")
    if not math.isfinite(x):
        raise ConfigError(f"{_PREFIX}.{name}: must be finite, got {show(value)}")
    return x


def _probability(name: str, value: Any) -> float:
    p = _number(name, value)
    if not 0.0 <= p <= 1.0:
        raise ConfigError(f"{_PREFIX}.{name}: must be a probability in [0, 1], got {show(value)}")
    return p


def _non_negative(name: str, value: Any, unit: str) -> float:
    x = _number(name, value)
    if x < 0.0:
        raise ConfigError(f"{_PREFIX}.{name}: must be >= 0{unit}, got {show(value)}")
    return x


def _sequence(name: str, value: Any, n: int, what: str) -> list:
    if isinstance(value, str | bytes) or not isinstance(value, Sequence | np.ndarray):
        raise ConfigError(f"{_PREFIX}.{name}: expected {what}, got {show(value)}")
    if len(value) != n:
        raise ConfigError(f"{_PREFIX}.{name}: expected {what}, got {len(value)} values")
    items = list(value)
    if len(items) != n:
        raise ConfigError(f"{_PREFIX}.{name}: expected {what}, got {len(items)} values")
    return items


@dataclass(frozen=True)
class FaultConfig:
    """How the sensor data is corrupted; see the module docstring for every field's range.

    All fields default to "no fault". Values are validated and normalised on construction
    (``velocity_bias`` becomes a tuple of 3 floats, ``spurious_range`` a tuple of 2).

    Examples
    --------
    >>> FaultConfig(sonar_dropout=0.1).active
    True
    >>> FaultConfig(sonar_dropout=1.5)
    Traceback (most recent call last):
    ...
    safeteleop_gym.errors.ConfigError: faults.sonar_dropout: must be a probability in [0, 1], got 1.5
    """

    sonar_dropout: float = 0.0
    """Probability that a sonar reading is lost (INVALID), per sonar and frame."""
    noise_scale: float = 0.0
    """Extra range noise std, in units of each sonar's own ``noise_std``."""
    spurious_echo: float = 0.0
    """Probability of a false short echo, per sonar and frame."""
    spurious_range: tuple[float, float] = (0.2, 1.0)
    """Range of a false echo, m (uniform)."""
    stuck_sonar: int | None = None
    """Index (into the layout's sonars) of a sonar that freezes, or None."""
    stuck_from: float = 0.0
    """Time from which ``stuck_sonar`` repeats its reading, s."""
    latency: float = 0.0
    """Sensor latency, s (a whole number of control periods)."""
    yaw_bias: float = 0.0
    """Bias added to the IMU yaw, rad."""
    velocity_bias: tuple[float, float, float] = field(default=(0.0, 0.0, 0.0))
    """Bias added to the velocity estimate (world frame), m/s."""

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "sonar_dropout", _probability("sonar_dropout", self.sonar_dropout))
        set_(self, "noise_scale", _non_negative("noise_scale", self.noise_scale, " (a multiplier)"))
        set_(self, "spurious_echo", _probability("spurious_echo", self.spurious_echo))
        lo, hi = _sequence("spurious_range", self.spurious_range, 2, "two numbers [lo, hi] in m")
        lo = _number("spurious_range", lo)
        hi = _number("spurious_range", hi)
        if not 0.0 <= lo <= hi:
            raise ConfigError(
                f"{_PREFIX}.spurious_range: must be [lo, hi] m with 0 <= lo <= hi, got [{lo}, {hi}]"
            )
        set_(self, "spurious_range", (lo, hi))
        s = self.stuck_sonar
        if s is not None:
            bad = ConfigError(
                f"{_PREFIX}.stuck_sonar: expected a sonar index (int >= 0) or None, got {show(s)}"
            )
            if isinstance(s, bool):
                raise bad
            try:
                s = operator.index(s)
            except TypeError:
                raise bad from None
            if s < 0:
                raise bad
            set_(self, "stuck_sonar", s)
        set_(self, "stuck_from", _non_negative("stuck_from", self.stuck_from, " s"))
        set_(self, "latency", _non_negative("latency", self.latency, " s"))
        if self.latency > MAX_LATENCY_S:
            raise ConfigError(
                f"{_PREFIX}.latency: must be at most {MAX_LATENCY_S:g} s, got {show(self.latency)}"
            )
        b = _number("yaw_bias", self.yaw_bias)
        if abs(b) > math.pi:
            raise ConfigError(f"{_PREFIX}.yaw_bias: must be in [-pi, pi] rad, got {show(self.yaw_bias)}")
        set_(self, "yaw_bias", b)
        v = self.velocity_bias
        if isinstance(v, numbers.Real) or getattr(v, "shape", None) == ():
            v = (v, v, v)  # one number for every axis
        items = _sequence("velocity_bias", v, 3, "3 numbers (m/s) or one for every axis")
        set_(self, "velocity_bias", tuple(_number("velocity_bias", x) for x in items))

    @property
    def active(self) -> bool:
        """Whether any fault is switched on (``False``: frames pass through untouched)."""
        return bool(
            self.sonar_dropout > 0
            or self.noise_scale > 0
            or self.spurious_echo > 0
            or self.stuck_sonar is not None
            or self.latency > 0
            or self.yaw_bias != 0
            or any(x != 0 for x in self.velocity_bias)
        )

    def latency_steps(self, dt: float) -> int:
        """The latency in control periods of ``dt`` s.

        Raises
        ------
        ConfigError
            If ``latency`` is not a whole number of periods.
        """
        k = round(self.latency / dt)
        if abs(k * dt - self.latency) > 1e-9 * max(1.0, self.latency):
            raise ConfigError(
                f"{_PREFIX}.latency: must be a whole number of control periods (dt = {dt:g} s), "
                f"got {self.latency:g} s = {self.latency / dt:.3g} periods"
            )
        return int(k)

    def to_dict(self) -> dict[str, Any]:
        """The fields as plain JSON-ready values (``FaultConfig(**d)`` rebuilds it)."""
        d = dataclasses.asdict(self)
        d["spurious_range"] = list(self.spurious_range)
        d["velocity_bias"] = list(self.velocity_bias)
        return d


FIELDS: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(FaultConfig))

#: The named profiles. ``mild``: a cheap but healthy sensor suite (5 % dropouts, one period of
#: latency, a 1.7 deg yaw bias). ``harsh`` is designed to be hard but survivable for a shield that
#: keeps a map: the left sonar stuck from 2 s, 30 % of the readings lost, 20 cm of extra range
#: noise, 3 % false short echoes, 0.15 s of latency, an 8.6 deg yaw bias and 0.3 m/s of velocity
#: bias. It is not survivable for everything: a stuck *front* sonar (``stuck_sonar=0``) blinds
#: the paper's vehicle in the direction it flies (see docs/benchmark.md, Faults).
PROFILES: dict[str, FaultConfig] = {
    "none": FaultConfig(),
    "mild": FaultConfig(
        sonar_dropout=0.05,
        noise_scale=2.0,
        spurious_echo=0.005,
        spurious_range=(0.2, 1.0),
        latency=0.05,
        yaw_bias=0.03,
        velocity_bias=(0.05, 0.05, 0.0),
    ),
    "harsh": FaultConfig(
        sonar_dropout=0.3,
        noise_scale=10.0,
        spurious_echo=0.03,
        spurious_range=(0.2, 1.5),
        stuck_sonar=1,
        stuck_from=2.0,
        latency=0.15,
        yaw_bias=0.15,
        velocity_bias=(0.3, -0.3, 0.0),
    ),
}


def resolve_faults(spec: None | str | Mapping[str, Any] | FaultConfig) -> FaultConfig:
    """The :class:`FaultConfig` that ``spec`` describes.

    Parameters
    ----------
    spec : None, str, dict or FaultConfig
        ``None`` or ``"none"``: no faults. A profile name (:data:`PROFILES`). A dict of fields;
        with the extra key ``profile`` it starts from that profile and replaces the fields
        given (``{"profile": "mild", "latency": 0.1}``). A FaultConfig is returned as is.

    Raises
    ------
    ConfigError
        For an unknown profile, unknown keys (naming them), or a field out of range.
    """
    if spec is None:
        return PROFILES["none"]
    if isinstance(spec, FaultConfig):
        return spec
    if isinstance(spec, str):
        key = spec.strip().lower()
        if key in PROFILES:
            return PROFILES[key]
        close = difflib.get_close_matches(key, list(PROFILES), n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise ConfigError(
            f"{_PREFIX}: unknown profile {show(spec)}{hint}; profiles are {', '.join(PROFILES)} "
            "(or give a dict)"
        )
    if isinstance(spec, Mapping):
        unknown = [str(k) for k in spec if k not in FIELDS and k != "profile"]
        if unknown:
            raise ConfigError(
                f"{_PREFIX}: unknown field{'s' if len(unknown) > 1 else ''} {', '.join(unknown)}; "
                f"fields are {', '.join(FIELDS)} (and profile)"
            )
        fields = dict(spec)
        base = fields.pop("profile", "none")
        if not isinstance(base, str):
            raise ConfigError(f"{_PREFIX}.profile: expected a profile name, got {show(base)}")
        if base not in PROFILES:
            raise ConfigError(
                f"{_PREFIX}.profile: unknown profile {show(base)}; profiles are {', '.join(PROFILES)}"
            )
        return dataclasses.replace(PROFILES[base], **fields)
    raise ConfigError(
        f"{_PREFIX}: expected None, a profile name ({', '.join(PROFILES)}), a dict or a FaultConfig, "
        f"got {type(spec).__name__}"
    )
