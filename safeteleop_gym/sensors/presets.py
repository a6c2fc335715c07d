"""Sensor suites as data: the dict schema, its validation, and the presets.

A suite is a dict (or YAML/JSON of the same shape) that :func:`load_sensors` turns into the
:class:`~safeteleop_gym.SensorLayout` a shield sees and the :class:`SensorConfig` the simulator's
sensor models need. Body frame: x forward, y left, z up; metres, seconds, degrees::

    preset: paper-sim          # optional: start from a preset; the fields below replace its own
    defaults:                  # optional: fields every sonar takes unless it sets them itself
      fov_deg: 30              # full cone angle, deg, in (0, 180)
      min_range: 0.2           # m; closer echoes read min_range
      max_range: 5.0           # m; nothing within it reads NO_ECHO
      rate_hz: 20              # readings per second; the last one is held in between
      noise_std: 0.02          # Gaussian range noise, m
      dropout: 0.0             # probability that a reading is lost (INVALID), in [0, 1]
      specular_deg: null       # no echo from a surface hit at more than this incidence, deg
      rays: 13                 # rays sampling the cone: 1, 7, 13 or 19 (see sonar.cone_pattern)
    sonars:                    # one entry per sonar, at least one
      - {name: front, direction: [1, 0, 0], position: [0.2, 0, 0.05]}
    altimeter:                 # optional (null: none); a range finder along body -z
      {position: [0, 0, -0.05], min_range: 0.05, max_range: 10, noise_std: 0.02, rate_hz: 20, dropout: 0}
    imu: {attitude_noise_deg: [0.2, 0.2, 0.5]}   # roll, pitch, yaw noise std, deg
    flow: null                 # optional optical-flow velocity: {noise_std: 0.05, max_height: 4.0}

With ``preset`` set, a top-level field given replaces the preset's (``sonars`` as a whole list),
except ``defaults``, ``imu`` and ``altimeter``/``flow`` mappings, which update the preset's field
by field; give ``altimeter: null`` to remove one. Errors are
:class:`~safeteleop_gym.errors.ConfigError` naming the field: ``sensors.sonars[2].fov_deg: ...``.

Presets (the paper's two vehicles, and the Crazyflie deck the hardware backends will fly):

``paper-sim``
    Mendes & Ventura, Sec. I and III: four sideways sonars, one up and one down, 30 deg FoV, 5 m;
    altimeter; IMU attitude. The paper's vehicle is a "+" frame with a sonar above each rotor; our
    X-frame quadrotor carries them at the same radius (0.2 m) on the body axes, so that, as in
    the paper, one sonar looks along each body axis (front, left, back, right). Range limits and
    noise of a MaxBotix-class sonar (20 cm blind zone, 2 cm noise in simulation), 20 Hz.
``paper-real``
    Sec. IV: only the four sideways sonars, 30 deg FoV, 3 m, no altimeter. Real sonars fire in
    turn to avoid cross-talk, so each reads at 10 Hz; 3 cm noise, 2 % dropouts, and no echo from
    a smooth surface met at more than 45 deg incidence (specular reflection).
``multiranger``
    Bitcraze Multi-ranger deck: five VL53L1x time-of-flight rangers (front, back, left, right,
    up), 27 deg FoV, 4 m, on the deck at the centre; the Flow deck v2 adds a down range (the
    altimeter, 4 m) and an optical-flow velocity.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from safeteleop_gym.errors import ConfigError
from safeteleop_gym.sensor_frame import SensorLayout
from safeteleop_gym.sensors.registry import register_sensors, sensor_spec

RAY_COUNTS = (1, 7, 13, 19)
"""Rays per sonar cone that :func:`safeteleop_gym.sensors.sonar.cone_pattern` can lay out."""

TOP_FIELDS = ("preset", "defaults", "sonars", "altimeter", "imu", "flow")
SONAR_FIELDS = (
    "name",
    "direction",
    "position",
    "fov_deg",
    "min_range",
    "max_range",
    "rate_hz",
    "noise_std",
    "dropout",
    "specular_deg",
    "rays",
)
DEFAULT_FIELDS = SONAR_FIELDS[3:]
ALTIMETER_FIELDS = ("position", "min_range", "max_range", "noise_std", "rate_hz", "dropout")
IMU_FIELDS = ("attitude_noise_deg",)
FLOW_FIELDS = ("noise_std", "max_height")

# Used where neither the sonar nor ``defaults`` set a field.
BASE_SONAR = {
    "fov_deg": 30.0,
    "min_range": 0.2,
    "max_range": 5.0,
    "rate_hz": 20.0,
    "noise_std": 0.02,
    "dropout": 0.0,
    "specular_deg": None,
    "rays": 13,
}
BASE_ALTIMETER = {
    "position": [0.0, 0.0, -0.05],
    "min_range": 0.05,
    "max_range": 10.0,
    "noise_std": 0.02,
    "rate_hz": 20.0,
    "dropout": 0.0,
}
BASE_IMU = {"attitude_noise_deg": [0.2, 0.2, 0.5]}
BASE_FLOW = {"noise_std": 0.05, "max_height": 4.0}


def _ring(radius: float, z: float) -> list[dict[str, Any]]:
    """Front, left, back, right sonars at ``radius`` m from the centre, ``z`` m up."""
    return [
        {"name": "front", "direction": [1, 0, 0], "position": [radius, 0.0, z]},
        {"name": "left", "direction": [0, 1, 0], "position": [0.0, radius, z]},
        {"name": "back", "direction": [-1, 0, 0], "position": [-radius, 0.0, z]},
        {"name": "right", "direction": [0, -1, 0], "position": [0.0, -radius, z]},
    ]


_PRESETS: dict[str, dict[str, Any]] = {
    "paper-sim": {
        "defaults": {"fov_deg": 30.0, "min_range": 0.2, "max_range": 5.0, "rate_hz": 20.0, "noise_std": 0.02},
        "sonars": _ring(0.2, 0.05)
        + [
            {"name": "up", "direction": [0, 0, 1], "position": [0.0, 0.0, 0.08]},
            {"name": "down", "direction": [0, 0, -1], "position": [0.0, 0.0, -0.06]},
        ],
        "altimeter": {"max_range": 10.0, "noise_std": 0.02, "rate_hz": 20.0},
        "imu": {"attitude_noise_deg": [0.2, 0.2, 0.5]},
        "flow": None,
    },
    "paper-real": {
        "defaults": {
            "fov_deg": 30.0,
            "min_range": 0.2,
            "max_range": 3.0,
            "rate_hz": 10.0,
            "noise_std": 0.03,
            "dropout": 0.02,
            "specular_deg": 45.0,
        },
        "sonars": _ring(0.2, 0.05),
        "altimeter": None,
        "imu": {"attitude_noise_deg": [1.0, 1.0, 2.0]},
        "flow": None,
    },
    "multiranger": {
        "defaults": {
            "fov_deg": 27.0,
            "min_range": 0.04,
            "max_range": 4.0,
            "rate_hz": 20.0,
            "noise_std": 0.01,
            "dropout": 0.01,
            "rays": 7,
        },
        "sonars": _ring(0.03, 0.06) + [{"name": "up", "direction": [0, 0, 1], "position": [0.0, 0.0, 0.07]}],
        "altimeter": {"position": [0.0, 0.0, -0.03], "min_range": 0.04, "max_range": 4.0, "noise_std": 0.01},
        "imu": {"attitude_noise_deg": [0.5, 0.5, 1.5]},
        "flow": {"noise_std": 0.05, "max_height": 4.0},
    },
}
for _name, _spec in _PRESETS.items():
    register_sensors(_name, _spec)


@dataclass(frozen=True)
class AltimeterConfig:
    """A down-looking range finder reporting height above what lies below (tilt-compensated).

    Attributes: ``position`` (3,) body frame, m; ``min_range``, ``max_range`` m; ``noise_std`` m;
    ``rate_hz``; ``dropout`` probability in [0, 1].
    """

    position: tuple[float, float, float]
    min_range: float
    max_range: float
    noise_std: float
    rate_hz: float
    dropout: float


@dataclass(frozen=True)
class FlowConfig:
    """An optical-flow velocity sensor: world velocity plus Gaussian noise ``noise_std`` (m/s),
    with no reading (NaN) higher than ``max_height`` m above the floor."""

    noise_std: float
    max_height: float


@dataclass(frozen=True, eq=False)
class SensorConfig:
    """What the sensor models need beyond the :class:`SensorLayout` (arrays are per sonar).

    Attributes
    ----------
    noise_std : ndarray (n,)
        Gaussian range noise, m.
    dropout : ndarray (n,)
        Probability that a reading is lost (INVALID).
    specular_cos : ndarray (n,)
        Cosine of the largest incidence angle that still returns an echo; -1 where every
        incidence echoes (no specular loss).
    rays : ndarray of int (n,)
        Rays sampling each cone.
    altimeter : AltimeterConfig or None
    attitude_noise : ndarray (3,)
        IMU roll, pitch, yaw noise std, rad.
    flow : FlowConfig or None
    spec : dict
        The validated suite in the schema of this module (``load_sensors(spec)`` rebuilds it).
    """

    noise_std: np.ndarray
    dropout: np.ndarray
    specular_cos: np.ndarray
    rays: np.ndarray
    altimeter: AltimeterConfig | None
    attitude_noise: np.ndarray
    flow: FlowConfig | None
    spec: dict[str, Any]


# --- validators ---------------------------------------------------------------------------------


def _fmt(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _mapping(value: Any, path: str, allowed: Sequence[str]) -> dict[str, Any]:
    if not isinstance(value, Mapping):
        raise ConfigError(
            f"{path}: must be a mapping with fields {', '.join(allowed)}, got {type(value).__name__}"
        )
    for key in value:
        if key not in allowed:
            raise ConfigError(f"{path}.{key}: unknown field; expected one of {', '.join(allowed)}")
    return dict(value)


def _number(
    value: Any, path: str, lo: float | None = None, hi: float | None = None, *, open_lo=False
) -> float:
    ok = isinstance(value, int | float | np.integer | np.floating) and not isinstance(value, bool | np.bool_)
    x = float(value) if ok else math.nan
    if not (ok and math.isfinite(x)):
        raise ConfigError(f"{path}: must be a finite number, got {_fmt(value)}")
    if lo is not None and (x < lo or (open_lo and x == lo)):
        raise ConfigError(f"{path}: must be {'>' if open_lo else '>='} {lo:g}, got {x:g}")
    if hi is not None and x > hi:
        raise ConfigError(f"{path}: must be <= {hi:g}, got {x:g}")
    return x


def _vector(value: Any, path: str, *, nonzero: bool = False) -> tuple[float, float, float]:
    if isinstance(value, str | bytes) or not isinstance(value, Sequence | np.ndarray) or len(value) != 3:
        raise ConfigError(f"{path}: must be 3 numbers, got {_fmt(value)}")
    vec = tuple(_number(v, f"{path}[{i}]") for i, v in enumerate(value))
    if nonzero and not any(vec):
        raise ConfigError(f"{path}: must not be the zero vector")
    return vec  # type: ignore[return-value]


def _sonar_fields(d: Mapping[str, Any], path: str) -> dict[str, Any]:
    """Validate the per-sonar fields present in ``d`` (all optional here), each under ``path``."""
    out: dict[str, Any] = {}
    for key, value in d.items():
        where = f"{path}.{key}"
        if key == "name":
            if not isinstance(value, str) or not value:
                raise ConfigError(f"{where}: must be a non-empty string, got {_fmt(value)}")
            out[key] = value
        elif key == "direction":
            out[key] = list(_vector(value, where, nonzero=True))
        elif key == "position":
            out[key] = list(_vector(value, where))
        elif key == "fov_deg":
            out[key] = _number(value, where, 0.0, 179.0, open_lo=True)
        elif key in ("min_range", "noise_std"):
            out[key] = _number(value, where, 0.0)
        elif key in ("max_range", "rate_hz"):
            out[key] = _number(value, where, 0.0, open_lo=True)
        elif key == "dropout":
            out[key] = _number(value, where, 0.0, 1.0)
        elif key == "specular_deg":
            out[key] = None if value is None else _number(value, where, 0.0, 90.0, open_lo=True)
        elif key == "rays":
            ok = (
                isinstance(value, int | np.integer)
                and not isinstance(value, bool)
                and int(value) in RAY_COUNTS
            )
            if not ok:
                raise ConfigError(
                    f"{where}: must be one of {', '.join(map(str, RAY_COUNTS))}, got {_fmt(value)}"
                )
            out[key] = int(value)
    return out


def _sonar(raw: Any, defaults: Mapping[str, Any], path: str, index: int) -> dict[str, Any]:
    """One sonar: its own fields over the (validated) ``defaults`` over :data:`BASE_SONAR`."""
    d = _sonar_fields(_mapping(raw, path, SONAR_FIELDS), path)
    for key in ("direction", "position"):
        if key not in d:
            raise ConfigError(f"{path}.{key}: required field missing")
    out: dict[str, Any] = {"name": f"sonar{index}", **BASE_SONAR, **defaults, **d}
    if not out["max_range"] > out["min_range"]:
        raise ConfigError(
            f"{path}.max_range: must exceed min_range={out['min_range']:g}, got {out['max_range']:g}"
        )
    return {key: out[key] for key in SONAR_FIELDS}


def _altimeter(raw: Any, path: str) -> dict[str, Any]:
    d = {**BASE_ALTIMETER, **_mapping(raw, path, ALTIMETER_FIELDS)}
    out = {
        "position": list(_vector(d["position"], f"{path}.position")),
        "min_range": _number(d["min_range"], f"{path}.min_range", 0.0),
        "max_range": _number(d["max_range"], f"{path}.max_range", 0.0, open_lo=True),
        "noise_std": _number(d["noise_std"], f"{path}.noise_std", 0.0),
        "rate_hz": _number(d["rate_hz"], f"{path}.rate_hz", 0.0, open_lo=True),
        "dropout": _number(d["dropout"], f"{path}.dropout", 0.0, 1.0),
    }
    if not out["max_range"] > out["min_range"]:
        raise ConfigError(
            f"{path}.max_range: must exceed min_range={out['min_range']:g}, got {out['max_range']:g}"
        )
    return out


def _merge(spec: Mapping[str, Any]) -> dict[str, Any]:
    """Apply ``preset`` (if any) under the given fields."""
    if "preset" not in spec:
        return dict(spec)
    merged = sensor_spec(spec["preset"], "sensors.preset")
    for key, value in spec.items():
        if key == "preset":
            continue
        base = merged.get(key)
        if (
            key in ("defaults", "imu", "altimeter", "flow")
            and isinstance(value, Mapping)
            and isinstance(base, Mapping)
        ):
            merged[key] = {**base, **value}
        else:
            merged[key] = copy.deepcopy(value)
    return merged


def validate_sensors(spec: str | Mapping[str, Any]) -> dict[str, Any]:
    """The suite ``spec`` (a preset name or a dict of the module's schema), validated and complete.

    Returns a new dict with every field filled in (no ``preset``, no ``defaults``), which
    :func:`load_sensors` accepts and rebuilds identically.

    Raises
    ------
    ConfigError
        Naming the bad field, e.g. ``sensors.sonars[2].fov_deg: must be <= 179, got 200``.
    """
    if isinstance(spec, str):
        sensor_spec(spec)  # an unknown name: the error lists the suites
        spec = {"preset": spec}
    d = _merge(_mapping(spec, "sensors", TOP_FIELDS))
    defaults = _sonar_fields(
        _mapping(d.get("defaults") or {}, "sensors.defaults", DEFAULT_FIELDS), "sensors.defaults"
    )
    sonars = d.get("sonars")
    if isinstance(sonars, str | bytes | Mapping) or not isinstance(sonars, Sequence) or len(sonars) == 0:
        raise ConfigError(f"sensors.sonars: must be a non-empty list of sonars, got {_fmt(sonars)}")
    out: dict[str, Any] = {
        "sonars": [_sonar(s, defaults, f"sensors.sonars[{i}]", i) for i, s in enumerate(sonars)]
    }
    names = [s["name"] for s in out["sonars"]]
    for i, name in enumerate(names):
        if name in names[:i]:
            raise ConfigError(f"sensors.sonars[{i}].name: duplicate name {name!r}")
    alt = d.get("altimeter")
    out["altimeter"] = None if alt is None else _altimeter(alt, "sensors.altimeter")
    imu = {**BASE_IMU, **_mapping(d.get("imu") or {}, "sensors.imu", IMU_FIELDS)}
    noise = _vector(imu["attitude_noise_deg"], "sensors.imu.attitude_noise_deg")
    for i, v in enumerate(noise):
        if v < 0:
            raise ConfigError(f"sensors.imu.attitude_noise_deg[{i}]: must be >= 0, got {v:g}")
    out["imu"] = {"attitude_noise_deg": list(noise)}
    flow = d.get("flow")
    if flow is None:
        out["flow"] = None
    else:
        f = {**BASE_FLOW, **_mapping(flow, "sensors.flow", FLOW_FIELDS)}
        out["flow"] = {
            "noise_std": _number(f["noise_std"], "sensors.flow.noise_std", 0.0),
            "max_height": _number(f["max_height"], "sensors.flow.max_height", 0.0, open_lo=True),
        }
    return out


def load_sensors(spec: str | Mapping[str, Any]) -> tuple[SensorLayout, SensorConfig]:
    """The :class:`SensorLayout` and :class:`SensorConfig` of a preset name or a suite dict.

    Parameters
    ----------
    spec : str or dict
        ``"paper-sim"``, ``"paper-real"``, ``"multiranger"``, or a dict of the module's schema.

    Raises
    ------
    ConfigError
        Naming the bad field (see :func:`validate_sensors`).
    """
    s = validate_sensors(spec)
    sonars = s["sonars"]

    def col(key: str) -> np.ndarray:
        return np.array([x[key] for x in sonars], dtype=np.float64)

    layout = SensorLayout(
        directions=np.array([x["direction"] for x in sonars], dtype=np.float64),
        positions=np.array([x["position"] for x in sonars], dtype=np.float64),
        fov=np.radians(col("fov_deg")),
        min_range=col("min_range"),
        max_range=col("max_range"),
        rate_hz=col("rate_hz"),
        names=tuple(x["name"] for x in sonars),
        has_altimeter=s["altimeter"] is not None,
    )
    spec_deg = np.array([np.nan if x["specular_deg"] is None else x["specular_deg"] for x in sonars])
    alt = s["altimeter"]
    config = SensorConfig(
        noise_std=col("noise_std"),
        dropout=col("dropout"),
        specular_cos=np.where(np.isnan(spec_deg), -1.0, np.cos(np.radians(np.nan_to_num(spec_deg)))),
        rays=np.array([x["rays"] for x in sonars], dtype=np.int64),
        altimeter=None if alt is None else AltimeterConfig(**{**alt, "position": tuple(alt["position"])}),
        attitude_noise=np.radians(np.array(s["imu"]["attitude_noise_deg"], dtype=np.float64)),
        flow=None if s["flow"] is None else FlowConfig(**s["flow"]),
        spec=s,
    )
    for arr in (config.noise_std, config.dropout, config.specular_cos, config.rays, config.attitude_noise):
        arr.setflags(write=False)
    return layout, config
