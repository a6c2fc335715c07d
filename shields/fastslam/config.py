"""FastSLAM parameters, their defaults and sources, validated in one place."""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, fields
from typing import Any

from safeteleop_gym import validation
from safeteleop_gym.errors import ConfigError

MOTION_MODELS = ("command", "random-walk")
CLEARING_RULES = ("any", "covered", "centre")

DEFAULT_VELOCITY_TIME_CONSTANT = 0.4
"""s. Time constant of the first-order model of the onboard velocity loop, used when the vehicle
model (``safeteleop_gym.vehicle.params.QuadrotorParams.velocity_time_constant``) is not available."""


def default_velocity_time_constant() -> float:
    """The simulated vehicle's velocity-loop time constant, else :data:`DEFAULT_VELOCITY_TIME_CONSTANT`."""
    try:
        from safeteleop_gym.vehicle.params import QuadrotorParams

        tau = float(QuadrotorParams().velocity_time_constant)
    except (ImportError, AttributeError, TypeError, ValueError):
        return DEFAULT_VELOCITY_TIME_CONSTANT
    return tau if math.isfinite(tau) and tau > 0 else DEFAULT_VELOCITY_TIME_CONSTANT


@dataclass(frozen=True)
class FastSLAMParams:
    """Everything that tunes :class:`shields.fastslam.FastSLAM` besides particles and resolution.

    Validated on construction: an out-of-range field raises :class:`ConfigError` naming it.

    Attributes
    ----------
    motion_model : {"command", "random-walk"}
        ``"command"``: the commanded velocity through a first-order model of the onboard velocity
        controller, plus noise. ``"random-walk"``: the paper's predict step without a motion model
        (eq. 7-8).
    velocity_time_constant : float or None
        s, time constant ``tau`` of the command model; None takes the vehicle model's.
    velocity_noise : 3 floats
        m/s/sqrt(s), white-noise density on each velocity axis (command model). The default suits
        the simulated quadrotor, whose velocity loop follows the first-order lag closely under
        smooth commands (integrating the commands drifts about 7 cm in a 60 s flight in ``room``);
        raise it for a real vehicle, wind, or a poorly known time constant.
    position_noise : 3 floats
        m/sqrt(s), white-noise density on each position axis (command model).
    sigma_x, sigma_y, sigma_z : float
        m per update, the random walk's ``Q_t`` (eq. 8). Paper (real-world test): 0.3, 0.3, 0.
    sigma_dist : float
        m, standard deviation of the sonar likelihood (eq. 2). Paper: 2.
    sigma_alt : float
        m, standard deviation of the altimeter likelihood (eq. 3). Paper: 2.
    log_odds_hit, log_odds_miss : float
        Log-odds added to an echo cell (> 0) and to a cell seen free (< 0). OctoMap: 0.85, -0.4.
    log_odds_min, log_odds_max : float
        Clamping bounds of a cell's log-odds (min < 0 < max). OctoMap: -2, 3.5.
    echo_margin : float
        m, range uncertainty of an echo in the inverse sensor model: a reading ``z`` frees the cells a
        ray leaves before ``z - echo_margin`` and marks the cell holding the point ``echo_margin``
        beyond ``z``. About twice the sonar's range noise (2 cm in simulation).
    map_size : 3 floats
        m, extent of each particle's map, centred on the reset position. Cells outside are unknown,
        never written; readings taken from outside are not mapped.
    cone_rings : int
        Rays per sonar cone: the boresight plus ``cone_rings`` rings of ``6 j`` rays at
        ``j / cone_rings`` of the half-angle (0 -> 1 ray, 1 -> 7, 2 -> 19).
    resample_threshold : float
        Resample when ``N_eff < resample_threshold * N`` (GMapping: 0.5); in (0, 1].
    ground_z : float or None
        m, height of the ground plane in the map frame for the altimeter (eq. 3). None: taken at
        the first altitude reading as the best particle's z minus that altitude.
    grid_offset : 3 floats
        m, where the cell faces lie in the map frame: on ``grid_offset + k * resolution``. The paper's
        grid has its faces through the start pose (0, 0, 0); a sonar whose boresight runs along a
        face marks and frees the cells on either side of it by the last bit of its direction.
    clear_occupied : {"any", "covered", "centre"}
        Which misses lower a cell that holds a surface (positive log-odds). ``"any"``: every ray
        that crosses it before the reading (the inverse sensor model as written). ``"covered"``:
        only a cone that covers the whole cell (its half diagonal) before the free range ends; a
        ray grazing the cell, or a no-echo reading through the space beside it, says nothing of
        the part of the cell the cone did not see (:func:`._kernels.covers`). ``"centre"``: only a
        cone that holds the cell's centre before the free range ends (and within
        ``detection_range``): the cell's centre stands for the cell, as its class does. Unknown and
        free cells are freed by any ray either way.
    detection_range : float or None
        m, the range within which a sonar surely echoes the thinnest obstacle the map must hold.
        A miss of a cell whose centre lies farther lowers it at most to ``log_odds_miss`` (it reads
        free; one echo makes it occupied again). None (the paper's model): every miss counts fully.
        A cone sampled by rays a few degrees apart lets a 0.15 m pillar slip between them beyond
        a couple of metres, and a no-echo reading then frees the pillar's cells at full weight.
    echo_consistency : float or None
        m: with a number, an echo is given only to rays whose point at an earlier echo, taken a
        cell or more away, this reading confirms within this much, once it refutes some ray's by
        more (:mod:`shields.fastslam.echo_history`): the boresight's cell in front of a wall met
        obliquely or flown along takes no echo. None (the paper's attribution): every ray competes.
    no_echo_core : float or None
        Share of a cone's half-angle within which a no-echo reading is full evidence of free space:
        the rays of the rings farther out (ring ``j`` lies at ``j / cone_rings`` of the half-angle)
        leave a cell of positive log-odds as it is and lower any other at most to
        ``log_odds_miss``, unless a ray within the core crosses it too. A sonar's lobe is weakest
        at its rim, and a surface met there is met obliquely, where it reflects the pulse away
        (specular loss) and returns no echo: such a reading does not show the surface absent.
        None (the paper's model): every ray of a no-echo reading frees at full weight.
    """

    motion_model: str = "command"
    velocity_time_constant: float | None = None
    velocity_noise: tuple[float, float, float] = (0.05, 0.05, 0.05)
    position_noise: tuple[float, float, float] = (0.005, 0.005, 0.005)
    sigma_x: float = 0.3
    sigma_y: float = 0.3
    sigma_z: float = 0.0
    sigma_dist: float = 2.0
    sigma_alt: float = 2.0
    log_odds_hit: float = 0.85
    log_odds_miss: float = -0.4
    log_odds_min: float = -2.0
    log_odds_max: float = 3.5
    echo_margin: float = 0.05
    map_size: tuple[float, float, float] = (64.0, 64.0, 16.0)
    cone_rings: int = 1
    resample_threshold: float = 0.5
    ground_z: float | None = None
    clear_occupied: str = "any"
    grid_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    detection_range: float | None = None
    echo_consistency: float | None = None
    no_echo_core: float | None = None

    def __post_init__(self) -> None:
        """Validate every field; the first bad one raises :class:`ConfigError` naming it."""
        v = validation
        v.one_of("motion_model", self.motion_model, MOTION_MODELS)
        v.one_of("clear_occupied", self.clear_occupied, CLEARING_RULES)
        if self.velocity_time_constant is not None:
            v.positive("velocity_time_constant", self.velocity_time_constant)
        for name in ("velocity_noise", "position_noise"):
            v.vector3(name, getattr(self, name), lo=0.0)
        for name in ("sigma_x", "sigma_y", "sigma_z", "echo_margin"):
            v.non_negative(name, getattr(self, name))
        for name in ("sigma_dist", "sigma_alt", "log_odds_hit", "log_odds_max"):
            v.positive(name, getattr(self, name))
        for name in ("log_odds_miss", "log_odds_min"):
            if not v.number(name, getattr(self, name)) < 0:
                raise ConfigError(f"{name}: must be < 0, got {getattr(self, name)}")
        v.vector3("map_size", self.map_size, lo=0.0, strict=True)
        v.vector3("grid_offset", self.grid_offset)
        v.integer("cone_rings", self.cone_rings, 0, 6)
        v.in_range("resample_threshold", self.resample_threshold, 0.0, 1.0, open_lo=True)
        if self.ground_z is not None:
            v.number("ground_z", self.ground_z)
        if self.detection_range is not None:
            v.positive("detection_range", self.detection_range)
        if self.echo_consistency is not None:
            v.non_negative("echo_consistency", self.echo_consistency)
        if self.no_echo_core is not None:
            v.in_range("no_echo_core", self.no_echo_core, 0.0, 1.0)

    @classmethod
    def from_kwargs(cls, **kwargs: Any) -> FastSLAMParams:
        """Build from keyword arguments, converting numbers and 3-vectors (a single number for a
        3-vector repeats it); an unknown name or a bad value raises :class:`ConfigError`."""
        names = {f.name for f in fields(cls)}
        for key in kwargs:
            if key not in names:
                raise ConfigError(f"{key}: unknown FastSLAM parameter (known: {', '.join(sorted(names))})")
        return cls(**{key: _coerce(key, value) for key, value in kwargs.items()})

    @property
    def tau(self) -> float:
        """The command model's time constant, s (the vehicle's when not given)."""
        return self.velocity_time_constant or default_velocity_time_constant()


def _coerce(name: str, value: Any) -> Any:
    if name in ("velocity_noise", "position_noise", "map_size", "grid_offset"):
        try:
            if isinstance(value, numbers.Real) and not isinstance(value, bool):
                return (float(value),) * 3
            items = tuple(float(v) for v in value)
        except (TypeError, ValueError):
            raise ConfigError(f"{name}: must be a number or 3 numbers, got {value!r}") from None
        if len(items) != 3:
            raise ConfigError(f"{name}: must be a number or 3 numbers, got {len(items)} values")
        return items
    if name in ("motion_model", "clear_occupied"):
        return value
    if name == "cone_rings":
        if isinstance(value, bool) or not isinstance(value, numbers.Real) or not float(value).is_integer():
            raise ConfigError(f"cone_rings: must be an integer in [0, 6], got {value!r}")
        return int(value)
    if value is None and name in (
        "velocity_time_constant",
        "ground_z",
        "detection_range",
        "echo_consistency",
        "no_echo_core",
    ):
        return None
    if isinstance(value, bool):
        raise ConfigError(f"{name}: must be a number, got {value!r}")
    try:
        return float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{name}: must be a number, got {value!r}") from None
