"""Parameters of the decision block, validated once, with the defaults derived from the vehicle.

Every shield takes these as keyword parameters (``make_shield("fastslam", layout, margin=0.3)``).
Distances in metres, times in seconds, speeds in m/s, angles in radians.

Derived defaults (for the default vehicle, :class:`~safeteleop_gym.vehicle.params.QuadrotorParams`):

* ``square_side`` ``b = 2 (hull_radius + lateral_margin)`` = 0.86 m;
* ``unknown_threshold`` TH ``= r + m + D(max_speed)`` = 4.78 m: the distance a hover command
  from full speed needs, clearance included. An unknown cell farther than this cannot be reached
  before the vehicle could still stop; a nearer one is treated as an obstacle (Table I, pos. 3).
  A smaller TH flies faster into unmapped space at the risk of meeting a wall that no sonar saw;
* ``visibility`` ``a = TH + max_speed * slow_horizon`` = 7.28 m: the volume reaches the far end of
  the Slow band at full speed, so the classifier sees every level it might need.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any

from safeteleop_gym import validation
from safeteleop_gym.action_scales import ActionScales
from safeteleop_gym.errors import ConfigError
from shields.decision.threat_levels import StoppingModel, ThreatClassifier

VOLUMES = ("square", "hull")


def _default_vehicle():
    from safeteleop_gym.vehicle.params import QuadrotorParams

    return QuadrotorParams()


@dataclass(frozen=True, eq=False)
class DecisionConfig:
    """All parameters of the decision block (paper Fig. 2-5).

    Attributes
    ----------
    max_speed, max_vertical_speed, max_yaw_rate : float
        Scales of the action space: an action of 1 means this many m/s (horizontal norm,
        vertical) and rad/s. The env's values (5, 2, 1.75 by default).
    dt : float
        Control period, s (0.05).
    hull_radius : float
        ``r``, m: the vehicle's collision sphere (the vehicle's ``hull_radius``, 0.38).
    margin : float
        ``m``, m: clearance kept beyond the hull along the motion (0.5). It absorbs the map's
        localisation error; with 1 m cells, whose faces lie up to a cell before a surface, the
        vehicle comes to rest 0.8-1.8 m from a wall.
    lateral_margin : float
        Clearance beyond the hull across the motion, m (0.05): sets ``square_side``.
    latency : float
        ``L``, s: added to the vehicle's own response delay in ``D(v) = v L + B(v)``; the control
        period by default (a command holds for one period).
    slow_horizon : float
        ``H = T_slow - T_stop``, s (0.5).
    evasive_speed : float
        Speed of the Evasive reverse command, m/s (1.0).
    unknown_threshold : float
        TH, m; derived (module docstring) when None.
    visibility : float
        ``a``, m; derived when None.
    square_side : float
        ``b``, m; derived when None.
    cover_fraction : float
        Fraction of a sonar's half cone within which it faces a direction (0.5).
    perception_time_constant : float
        Time constant of the active-perception turn, s (0.3).
    check_step : float or None
        Slide step of the volume check, m; a quarter cell when None.
    vehicle : QuadrotorParams
        Braking model source (``braking_distance``); the default vehicle when omitted.
    volume : {"square", "hull"} or None
        Shape of the volume check (None: the shield's own choice, the square for the paper's
        shields): ``"square"``, the paper's square of side ``b`` sampled on a
        lattice (Fig. 4, :func:`~shields.decision._kernels.sweep`); ``"hull"``, the ball of
        radius ``b / 2`` swept against each cell's box (:func:`~shields.decision._kernels.sweep_hull`).
    """

    max_speed: float = 5.0
    max_vertical_speed: float = 2.0
    max_yaw_rate: float | None = None
    dt: float = 0.05
    hull_radius: float | None = None
    margin: float = 0.5
    lateral_margin: float = 0.05
    latency: float | None = None
    slow_horizon: float = 0.5
    evasive_speed: float = 1.0
    unknown_threshold: float | None = None
    visibility: float | None = None
    square_side: float | None = None
    cover_fraction: float = 0.5
    perception_time_constant: float = 0.3
    check_step: float | None = None
    vehicle: Any = None
    volume: str | None = None
    classifier: ThreatClassifier = field(init=False, repr=False)
    action_scales: ActionScales = field(init=False, repr=False)
    """The action scales as :class:`~safeteleop_gym.action_scales.ActionScales` (derived)."""

    def __post_init__(self) -> None:
        vehicle = _default_vehicle() if self.vehicle is None else self.vehicle
        if not callable(getattr(vehicle, "braking_distance", None)):
            raise ConfigError(f"vehicle: expected QuadrotorParams (with braking_distance), got {vehicle!r}")
        set_ = object.__setattr__
        set_(self, "vehicle", vehicle)
        if self.max_yaw_rate is None:
            set_(self, "max_yaw_rate", float(vehicle.max_yaw_rate))
        if self.hull_radius is None:
            set_(self, "hull_radius", float(vehicle.hull_radius))
        positive = (
            "max_speed",
            "max_vertical_speed",
            "max_yaw_rate",
            "dt",
            "slow_horizon",
            "evasive_speed",
            "perception_time_constant",
        )
        for name in positive:
            validation.positive(name, getattr(self, name))
        for name in ("hull_radius", "margin", "lateral_margin"):
            validation.non_negative(name, getattr(self, name))
        if self.latency is None:
            set_(self, "latency", float(self.dt))
        validation.non_negative("latency", self.latency)
        validation.in_range("cover_fraction", self.cover_fraction, 0.0, 1.0, open_lo=True)
        for name in ("unknown_threshold", "visibility", "check_step"):
            if getattr(self, name) is not None:
                validation.positive(name, getattr(self, name))
        if self.square_side is not None:
            validation.non_negative("square_side", self.square_side)
        if self.volume is not None:
            validation.one_of("volume", self.volume, VOLUMES)
        top = 2.0 * max(self.max_speed, self.max_vertical_speed)
        stopping = StoppingModel(vehicle.braking_distance, self.latency, top)
        classifier = ThreatClassifier(stopping, self.hull_radius, self.margin, self.slow_horizon)
        set_(self, "classifier", classifier)
        if self.square_side is None:
            set_(self, "square_side", 2.0 * (self.hull_radius + self.lateral_margin))
        if self.unknown_threshold is None:
            set_(self, "unknown_threshold", classifier.stop_distance(self.max_speed))
        if self.visibility is None:
            set_(self, "visibility", self.unknown_threshold + self.max_speed * self.slow_horizon)
        set_(self, "action_scales", ActionScales(self.max_speed, self.max_vertical_speed, self.max_yaw_rate))

    @classmethod
    def names(cls) -> tuple[str, ...]:
        """The parameter names the constructor takes (and :meth:`split` picks out)."""
        return tuple(f.name for f in fields(cls) if f.init)

    @classmethod
    def split(cls, params: dict[str, Any]) -> tuple[DecisionConfig, dict[str, Any]]:
        """Build a config from the decision-block keys of ``params``; return it and the other keys."""
        mine = {k: v for k, v in params.items() if k in cls.names()}
        rest = {k: v for k, v in params.items() if k not in mine}
        return cls(**mine), rest

    def as_dict(self) -> dict[str, Any]:
        """The parameters as plain values (the vehicle left out)."""
        return {name: getattr(self, name) for name in self.names() if name != "vehicle"}
