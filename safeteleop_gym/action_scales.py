"""What an action means: the one conversion between ``[-1, 1]^4`` and a physical command.

The environment owns the scales (``env.unwrapped.action_scales``, from its ``max_speed`` and the
backend's ``command_limits``); shields, pilots and the flight recorder read them there. A command
crosses each seam once: the pilot's action and the shield's applied action are in ``[-1, 1]^4``;
the env turns the applied action into ``(vx, vy, vz, yaw_rate)`` in m/s and rad/s for the backend
(:meth:`ActionScales.command`). A shield that models the vehicle uses :meth:`ActionScales.flown`
for the command the vehicle will actually fly, and :meth:`ActionScales.action` to express its own
choice of velocity as an action.
"""

from __future__ import annotations

import math
from array import array
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from safeteleop_gym import validation
from safeteleop_gym.errors import ActionError
from safeteleop_gym.vehicle.params import QuadrotorParams

AXES = ("vx", "vy", "vz", "yaw_rate")
"""The four entries of an action and of a command, in order."""
DEFAULT_DT = 0.05
"""The env's default control period, s (20 Hz): how long one action holds."""


def check_action(action: Any) -> np.ndarray:
    """``action`` as a new float64 array (4,) clipped to ``[-1, 1]``, or :class:`ActionError`
    saying what is wrong.

    The one check of an action at the env's door (and the shield wrapper's): 4 finite numbers.
    """
    try:
        a = np.array(action, dtype=np.float64)
    except (TypeError, ValueError):
        raise ActionError(f"action: expected 4 numbers (vx, vy, vz, yaw_rate), got {action!r}") from None
    if a.shape != (4,):
        raise ActionError(f"action: expected shape (4,), got {a.shape}")
    # On Python floats: numpy's reductions cost more than the rest of the check on 4 numbers.
    values = a.tolist()
    if not all(map(math.isfinite, values)):
        bad = [i for i, x in enumerate(values) if not math.isfinite(x)]
        raise ActionError(f"action: must be finite, got {values} (index {bad})")
    if max(values) > 1.0 or min(values) < -1.0:
        np.clip(a, -1.0, 1.0, out=a)
    return a


def float32_rounded(values: list[float]) -> list[float]:
    """Python floats rounded to the nearest float32 (as ``np.float32``; finite values within
    float32's range), without a numpy call per value: the step's actions are 4 numbers."""
    return array("f", values).tolist()


class PilotCommand(NamedTuple):
    """A pilot's action as a shield reads it (:meth:`ActionScales.pilot`).

    Attributes
    ----------
    given : ndarray (4,)
        The action as given (float64; may hold the non-finite values of a fault).
    clipped : list of 4 floats
        Clipped into the box and rounded through float32 as the action space holds it (zeros
        for a fault).
    physical : (vx, vy, vz, yaw_rate)
        What the vehicle flies for ``clipped``: m/s, rad/s (see :meth:`ActionScales.flown`).
    fault : str or None
        Why the action became hover (non-finite entries), else None.
    """

    given: np.ndarray
    clipped: list[float]
    physical: tuple[float, float, float, float]
    fault: str | None


@dataclass(frozen=True)
class ActionScales:
    """Conversion between actions in ``[-1, 1]^4`` and physical commands (m/s, rad/s).

    ``(vx, vy) = max_speed (ax, ay)``, which the vehicle clips by its norm to ``max_speed``;
    ``vz = max_vertical_speed az``; ``yaw_rate = max_yaw_rate ar``. The defaults are the simulated
    vehicle's limits (:class:`~safeteleop_gym.vehicle.params.QuadrotorParams`): 5 m/s, 2 m/s,
    1.75 rad/s, the env's defaults too.
    """

    max_speed: float = QuadrotorParams.max_speed
    max_vertical_speed: float = QuadrotorParams.max_vertical_speed
    max_yaw_rate: float = QuadrotorParams.max_yaw_rate

    vector: np.ndarray = field(init=False, repr=False, compare=False)
    """``(max_speed, max_speed, max_vertical_speed, max_yaw_rate)`` as a float64 array (derived)."""

    def __post_init__(self) -> None:
        for name in ("max_speed", "max_vertical_speed", "max_yaw_rate"):
            object.__setattr__(self, name, validation.positive(name, getattr(self, name)))
        vector = np.array([self.max_speed, self.max_speed, self.max_vertical_speed, self.max_yaw_rate])
        vector.setflags(write=False)
        object.__setattr__(self, "vector", vector)

    def command(self, action: np.ndarray) -> np.ndarray:
        """The set-point sent over the backend seam for a finite ``action`` already in the box.

        Component-wise ``action * vector``; the vehicle clips the horizontal norm itself.
        """
        return action * self.vector

    def flown(self, action: Any) -> np.ndarray:
        """The command the vehicle flies for ``action``: clipped into the box, then the horizontal
        part clipped by its norm to ``max_speed`` as the vehicle does; m/s and rad/s."""
        ax, ay, az, ar = np.asarray(action).tolist()
        # Clipped into the box (no generator: this runs every step).
        ax = 1.0 if ax > 1.0 else -1.0 if ax < -1.0 else ax
        ay = 1.0 if ay > 1.0 else -1.0 if ay < -1.0 else ay
        az = 1.0 if az > 1.0 else -1.0 if az < -1.0 else az
        ar = 1.0 if ar > 1.0 else -1.0 if ar < -1.0 else ar
        vx, vy = ax * self.max_speed, ay * self.max_speed
        h = math.hypot(vx, vy)
        if h > self.max_speed:
            vx, vy = vx * self.max_speed / h, vy * self.max_speed / h
        return np.array((vx, vy, az * self.max_vertical_speed, ar * self.max_yaw_rate))

    def pilot(self, action: Any) -> PilotCommand:
        """Read a pilot action (see :class:`PilotCommand`); a wrong shape raises ActionError."""
        try:
            given = np.array(action, dtype=np.float64)
        except (TypeError, ValueError):
            raise ActionError(f"pilot_action: expected 4 numbers, got {action!r}") from None
        if given.shape != (4,):
            raise ActionError(f"pilot_action: expected shape (4,), got {given.shape}")
        ax, ay, az, ar = given.tolist()
        isf = math.isfinite
        if not (isf(ax) and isf(ay) and isf(az) and isf(ar)):
            bad = [n for n, x in zip(AXES, (ax, ay, az, ar), strict=True) if not isf(x)]
            fault = f"pilot_action: non-finite {', '.join(bad)}; hovering"
            return PilotCommand(given, [0.0, 0.0, 0.0, 0.0], (0.0, 0.0, 0.0, 0.0), fault)
        # Rounded through float32 as the env's action space holds it.
        clipped = float32_rounded([1.0 if x > 1.0 else -1.0 if x < -1.0 else x for x in (ax, ay, az, ar)])
        ax, ay, az, ar = clipped
        vx, vy = ax * self.max_speed, ay * self.max_speed
        h = math.hypot(vx, vy)
        if h > self.max_speed:
            vx, vy = vx * self.max_speed / h, vy * self.max_speed / h
        physical = (vx, vy, az * self.max_vertical_speed, ar * self.max_yaw_rate)
        return PilotCommand(given, clipped, physical, None)

    def action(self, vx: float, vy: float, vz: float, yaw_rate: float) -> list[float]:
        """A physical command as an action in ``[-1, 1]^4`` (4 finite floats, float32-rounded)."""
        vals = (
            vx / self.max_speed,
            vy / self.max_speed,
            vz / self.max_vertical_speed,
            yaw_rate / self.max_yaw_rate,
        )
        return float32_rounded(
            [(1.0 if x > 1.0 else -1.0 if x < -1.0 else x) if math.isfinite(x) else 0.0 for x in vals]
        )

    def velocity_action(self, v: Any, yaw_rate: float = 0.0) -> np.ndarray:
        """A world-frame velocity (m/s) as an action, keeping its direction when it saturates.

        ``a = (vx / max_speed, vy / max_speed, vz / max_vertical_speed)``; if the horizontal part
        ``|(a_x, a_y)|`` or ``|a_z|`` exceeds 1, the whole vector is shrunk by the same factor, so
        the vehicle still flies along ``v`` (clipping components separately would bend the path).
        ``yaw_rate`` is already a fraction of ``max_yaw_rate``.
        """
        v = np.asarray(v, dtype=np.float64)
        a = np.array([v[0] / self.max_speed, v[1] / self.max_speed, v[2] / self.max_vertical_speed])
        excess = max(float(np.hypot(a[0], a[1])), abs(float(a[2])), 1.0)
        return np.append(a / excess, yaw_rate)


DEFAULT_SCALES = ActionScales()
"""The env's default scales: 5 m/s, 2 m/s, 1.75 rad/s."""
