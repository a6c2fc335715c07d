"""What every shield is and what it decides: the :class:`Shield` protocol and :class:`Decision`.

A shield sits between the pilot and the vehicle. Each control period it gets the newest
:class:`~safeteleop_gym.SensorFrame` and the pilot's action, and returns a :class:`Decision`
holding the action to apply. Actions live in the env's action space: ``[-1, 1]^4``, the
world-frame velocity ``(vx, vy, vz)`` scaled by ``max_speed`` (horizontal) and
``max_vertical_speed``, and the yaw rate scaled by ``max_yaw_rate`` (last).

A shield sees only sensor frames, never ground truth. The one exception is the ``oracle``
upper bound: a shield with ``uses_ground_truth = True`` has its :meth:`observe_truth` called by
the :class:`~shields.ShieldWrapper` with the simulator's :class:`~safeteleop_gym.backends.base.GroundTruth`
before every :meth:`Shield.reset` and :meth:`Shield.step`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np

from safeteleop_gym.action_scales import ActionScales
from safeteleop_gym.sensor_frame import SensorFrame, SensorLayout

if TYPE_CHECKING:
    from safeteleop_gym.backends.base import GroundTruth
    from shields.decision.config import DecisionConfig

_NAN3 = (math.nan, math.nan, math.nan)


@dataclass(frozen=True, eq=False)
class Decision:
    """One step of a shield: what the pilot asked, what is applied, and why.

    The first nine fields are ``info["shield"]`` of the public contract.

    Attributes
    ----------
    level : str
        Threat level of Fig. 5: ``"none"``, ``"slow"``, ``"stop"`` or ``"evasive"``.
    overridden : bool
        The applied action differs from the pilot's (after clipping it into the action box).
    ttc : float
        Time to collision with the nearest threat along the checked motions, s; ``inf`` when
        nothing threatens.
    distance : float
        Distance from the vehicle's centre to the first non-free cell along the motion (the
        pilot's commanded direction, or the current velocity when the pilot asks to hover), m;
        ``inf`` when all is free up to the visibility bound or nothing is known.
    cell : str
        Class of that cell: ``"F"`` (nothing non-free in range), ``"U"`` or ``"O"``.
    pilot_action : ndarray (4,)
        The pilot's action as given (float64, may hold the non-finite values of a fault).
    applied_action : ndarray (4,) float32
        The action sent to the vehicle; finite and in ``[-1, 1]``.
    active_perception : bool
        Active perception (Fig. 3) set the yaw rate.
    fault : str or None
        Why the shield fell back to hover (non-finite pilot action or estimate), else None.
    shield : str
        Name of the shield that decided.
    level_current, level_command : str
        The level found for the current velocity, and for the pilot's command (speed governor).
    ttc_current, ttc_command : float
        TTC of each, s.
    speed_limit : float
        Largest speed allowed along the pilot's direction, m/s (``inf``: unlimited).
    position, velocity : ndarray (3,)
        The shield's estimate of the vehicle's position (its map frame) and velocity, m and m/s;
        NaN where the shield has none.
    yaw_error : float
        Active perception: the turn that would make the nearest sonar face the motion, rad.
    """

    level: str = "none"
    overridden: bool = False
    ttc: float = math.inf
    distance: float = math.inf
    cell: str = "U"
    pilot_action: np.ndarray = field(default_factory=lambda: np.zeros(4))
    applied_action: np.ndarray = field(default_factory=lambda: np.zeros(4, dtype=np.float32))
    active_perception: bool = False
    fault: str | None = None
    shield: str = ""
    level_current: str = "none"
    level_command: str = "none"
    ttc_current: float = math.inf
    ttc_command: float = math.inf
    speed_limit: float = math.inf
    position: np.ndarray = field(default_factory=lambda: np.array(_NAN3))
    velocity: np.ndarray = field(default_factory=lambda: np.array(_NAN3))
    yaw_error: float = 0.0

    @classmethod
    def of(cls, **fields: Any) -> Decision:
        """A decision from every one of its fields by name, as a shield builds one each step.

        The same object as ``Decision(**fields)``, built in one ``__dict__`` update: the frozen
        dataclass's ``__init__`` sets its 18 fields one ``object.__setattr__`` at a time, about a
        tenth of the decision block's Python per step. Raises TypeError unless exactly the
        fields are given.
        """
        if fields.keys() != _FIELD_NAMES:
            missing, extra = _FIELD_NAMES - fields.keys(), fields.keys() - _FIELD_NAMES
            raise TypeError(f"Decision.of: missing {sorted(missing)}, unknown {sorted(extra)}")
        decision = object.__new__(cls)
        decision.__dict__.update(fields)
        return decision

    def as_info(self) -> dict[str, Any]:
        """The decision as the ``info["shield"]`` dict (plain Python scalars, copied arrays)."""
        return {
            "level": self.level,
            "overridden": bool(self.overridden),
            "ttc": float(self.ttc),
            "distance": float(self.distance),
            "cell": self.cell,
            "pilot_action": np.array(self.pilot_action, dtype=np.float64),
            "applied_action": np.array(self.applied_action, dtype=np.float32),
            "active_perception": bool(self.active_perception),
            "fault": self.fault,
            "shield": self.shield,
            "level_current": self.level_current,
            "level_command": self.level_command,
            "ttc_current": float(self.ttc_current),
            "ttc_command": float(self.ttc_command),
            "speed_limit": float(self.speed_limit),
            "position": np.array(self.position, dtype=np.float64),
            "velocity": np.array(self.velocity, dtype=np.float64),
            "yaw_error": float(self.yaw_error),
        }


_FIELD_NAMES = frozenset(f.name for f in fields(Decision))


@runtime_checkable
class Shield(Protocol):
    """A safety shield: the pilot's action in, the action to apply out.

    Optional members a shield may define (the wrapper uses them when present):

    * ``uses_ground_truth: bool`` and ``observe_truth(truth: GroundTruth) -> None`` — called
      with the simulator's ground truth before each ``reset``/``step`` (the oracle);
    * ``seed(seed: int | None) -> None`` — called by the wrapper's ``reset(seed=...)``;
    * ``observe_world(world: World) -> None`` — called after each env reset with the episode's world;
    * ``view_map()``, ``view_pose()``, ``view_bins()`` — what :mod:`shields.live_view` draws.
    """

    name: str

    def reset(self, frame: SensorFrame) -> None:
        """Start a new episode at the pose of ``frame`` (forget maps and state)."""
        ...

    def step(self, frame: SensorFrame, pilot_action: np.ndarray) -> Decision:
        """Decide the action to apply given the newest frame and the pilot's action."""
        ...


def uses_ground_truth(shield: Any) -> bool:
    """Whether ``shield`` asks for ground truth (``uses_ground_truth = True`` and ``observe_truth``)."""
    return bool(getattr(shield, "uses_ground_truth", False)) and callable(
        getattr(shield, "observe_truth", None)
    )


def observe_truth(shield: Any, truth: GroundTruth | None) -> None:
    """Hand ``truth`` to ``shield`` if it asks for it (see :class:`Shield`)."""
    if uses_ground_truth(shield):
        shield.observe_truth(truth)


class ShieldBase:
    """Shared plumbing of the shields in this package (not part of the protocol).

    Holds the :class:`~shields.decision.config.DecisionConfig`, its action scales
    (:class:`~safeteleop_gym.action_scales.ActionScales`, the env's when the wrapper builds the
    shield), the control period and the last frame and decision (what :mod:`shields.live_view`
    draws, with :meth:`view_map` and :meth:`view_pose`).
    """

    name = ""
    uses_ground_truth = False
    knows = ""
    """What the shield knows of the world, in a phrase (the comparison in ``docs/shield.md``)."""

    def __init__(self, layout: SensorLayout, config: DecisionConfig) -> None:
        if not isinstance(layout, SensorLayout):
            raise TypeError(f"layout: expected SensorLayout, got {type(layout).__name__}")
        self.layout = layout
        self.config = config
        self.scales: ActionScales = config.action_scales
        self.dt = float(config.dt)
        self.last_frame: SensorFrame | None = None
        self.last_decision: Decision | None = None

    def seed(self, seed: int | None) -> None:
        """Reseed the shield's randomness (the default shield has none)."""

    @property
    def hull_clearance(self) -> float | None:
        """m: the clearance this shield keeps between the hull and an obstacle along the motion.

        The decision block's ``margin`` (``m`` of ``r + m + D(v)``) for every shield built on it;
        a shield with another rule states its own, in the same terms, so that baselines are
        compared at equal margins; None for a shield that keeps none.
        """
        return float(self.config.margin)

    def _remember(self, frame: SensorFrame, decision: Decision) -> Decision:
        self.last_frame = frame
        self.last_decision = decision
        return decision

    def view_map(self):
        """The map slice the live view shows, as ``(OccupancyGrid, outside class)`` or None."""
        return None

    def view_pose(self) -> tuple[np.ndarray, float]:
        """The position (its own frame) and yaw the live view centres on."""
        d = self.last_decision
        f = self.last_frame
        pos = d.position if d is not None else np.full(3, math.nan)
        yaw = float(f.attitude[2]) if f is not None else 0.0
        return pos, yaw
