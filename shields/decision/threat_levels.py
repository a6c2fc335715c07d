"""Threat levels of the classifier (paper Fig. 5) and the time-to-collision thresholds behind them.

The classifier maps the time to collision ``TTC = d / v`` (``d``: distance from the vehicle's
centre to the first obstacle cell along the motion, m; ``v``: speed along it, m/s) to one of four
levels, each with its contingency action:

============ ======================== =========================================================
level        TTC                      action
============ ======================== =========================================================
No action    ``TTC >= T_slow(v)``     the pilot's command passes
Slow         ``T_stop <= TTC < T_slow`` ``v_command = k(TTC) v_current``, ``k`` in [0, 1]
Stop         ``T_evasive <= TTC < T_stop`` hover (zero velocity)
Evasive      ``TTC < T_evasive(v)``   a brief reverse command
============ ======================== =========================================================

Derivation of the thresholds
----------------------------
The paper defines Evasive as "if the vehicle is ordered to hover the distance travelled before
stopping is superior to the distance to the object". So the thresholds come from the distance
the vehicle needs to stop from speed ``v`` after a hover command,

    D(v) = v L + B(v),

with ``L`` the decision latency (the command chosen now holds for one control period ``dt``
before the next decision can change it) and ``B(v)`` the braking distance of the vehicle's own
velocity loop under a zero command (:meth:`QuadrotorParams.braking_distance
<safeteleop_gym.vehicle.params.QuadrotorParams.braking_distance>`): the speed holds for the
attitude/rate/motor ``response_delay`` (0.23 s), then falls at the tilt-limited deceleration
``g tan(max_tilt)`` plus drag, then exponentially with the velocity time constant. For the
default vehicle ``B(5 m/s) = 3.65 m`` (the simulated vehicle needs 2.93 m, so the model errs long)
and ``D(5 m/s) = 3.90 m`` with ``L = 0.05 s``.

The hull (a sphere of radius ``r``) touches the obstacle when the centre is ``r`` from it, and
the shield keeps a further clearance ``m`` (``margin``). Hence, with TTC = d / v:

* Evasive: hovering now still ends in contact, ``d < r + D(v)``, i.e.
  ``T_evasive(v) = (r + D(v)) / v``;
* Stop: hovering now is needed to keep the clearance, ``d < r + m + D(v)``, i.e.
  ``T_stop(v) = (r + m + D(v)) / v``;
* Slow: within a horizon ``H`` (``slow_horizon``) of the Stop bound,
  ``T_slow(v) = T_stop(v) + H``, and ``k(TTC) = (TTC - T_stop) / H``, which is 0 at the Stop
  bound and 1 at the No-action bound, so the command is continuous across the levels.

For the defaults (``r = 0.38 m``, the simulated hull; ``m = 0.5 m``; ``L = 0.05 s``; ``H = 0.5 s``)
at 5 m/s: ``T_evasive = 0.86 s``, ``T_stop = 0.96 s``, ``T_slow = 1.46 s``; at 1 m/s: 1.12, 1.62 and
2.12 s (``tests/shields/decision/test_decision_threat.py`` holds these figures, and the simulated
vehicle within ``D(v)``).
The thresholds depend on ``v`` because braking does: a single fixed TTC is either too late at full
speed or needlessly early when creeping. They rise as ``v -> 0`` (the hull and clearance are
constant distances), which is what lets a slow vehicle come close, but not into, an obstacle.

The same bound limits commands. The largest speed from which the vehicle can still stop with the
clearance kept, ``v_allow(d) = max {v : r + m + D(v) <= d}`` (:meth:`ThreatClassifier.allowed_speed`),
caps every velocity the shield sends toward an obstacle at distance ``d``; a command within it has
``TTC >= T_stop(v)`` by construction. ``D`` is increasing, so ``v_allow`` is increasing in ``d``: a
closer obstacle is never treated more leniently.

Every comparison is made on distances (``d < v T(v)``), never on ``d / v``, so ``v = 0`` and
``d = inf`` need no special care: TTC is reported as ``inf`` when nothing threatens.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from safeteleop_gym.shield_info import ThreatLevel

_TABLE_POINTS = 2049


@dataclass(frozen=True, eq=False)
class StoppingModel:
    """The distance needed to stop from speed ``v`` after a hover command, ``D(v) = v L + B(v)``.

    Parameters
    ----------
    braking_distance : callable
        ``B(v)``: braking distance of the vehicle under a zero command from speed ``v`` (m/s), m;
        non-decreasing. Usually :meth:`QuadrotorParams.braking_distance`.
    latency : float
        ``L``, s: how long a command holds before the next decision can change it (the control
        period), plus any sensing delay.
    top_speed : float
        Largest speed the inverse :meth:`max_speed` must cover, m/s (e.g. ``2 * max_speed``).
    """

    braking_distance: Callable[[float], float]
    latency: float
    top_speed: float
    _speeds: list = field(init=False, repr=False)
    _distances: list = field(init=False, repr=False)
    _dv: float = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.latency) and self.latency >= 0):
            raise ValueError(f"latency: must be a finite number of seconds >= 0, got {self.latency!r}")
        if not (math.isfinite(self.top_speed) and self.top_speed > 0):
            raise ValueError(f"top_speed: must be a positive number of m/s, got {self.top_speed!r}")
        v = np.linspace(0.0, self.top_speed, _TABLE_POINTS)
        d = np.array([self.exact_distance(x) for x in v])
        if not np.all(np.isfinite(d)) or np.any(np.diff(d) < -1e-12):
            raise ValueError("braking_distance: must be finite and non-decreasing in the speed")
        # Tabulated so that a threshold costs an index and the inverse a bisection, not a call of
        # the braking model (logarithms) or a root search, per step.
        object.__setattr__(self, "_speeds", v.tolist())
        object.__setattr__(self, "_distances", np.maximum.accumulate(d).tolist())
        object.__setattr__(self, "_dv", float(v[1] - v[0]))

    def exact_distance(self, speed: float) -> float:
        """``D(v) = v L + B(v)`` from the braking model itself, m."""
        v = abs(float(speed))
        return v * self.latency + float(self.braking_distance(v))

    def distance(self, speed: float) -> float:
        """``D(v)``: distance travelled from speed ``v`` (m/s) until at rest after a hover command, m.

        Linear interpolation of the tabulated :meth:`exact_distance` (the exact model beyond
        ``top_speed``). ``D`` is convex, so the chord lies above it: never shorter than the model.
        """
        v = abs(speed)
        x = v / self._dv
        i = int(x)
        if i >= _TABLE_POINTS - 1:
            return self.exact_distance(v)
        d = self._distances
        return d[i] + (d[i + 1] - d[i]) * (x - i)

    def max_speed(self, distance: float) -> float:
        """The inverse of :meth:`distance`: the largest ``v`` with ``D(v) <= distance``, m/s.

        Linear interpolation of the tabulated inverse, on the chords of :meth:`distance`, which lie
        above the convex ``D``: the result never exceeds the true bound. 0 for a non-positive
        distance; ``top_speed`` beyond ``D(top_speed)``.
        """
        if not distance > 0.0:  # also catches NaN
            return 0.0
        ds = self._distances
        if distance >= ds[-1]:
            return self.top_speed
        i = bisect.bisect_right(ds, distance)  # ds[i-1] <= distance < ds[i]
        d0, d1 = ds[i - 1], ds[i]
        v0, v1 = self._speeds[i - 1], self._speeds[i]
        v = v0 + (v1 - v0) * (distance - d0) / (d1 - d0) if d1 > d0 else v0
        # On the same chords as distance(), so D(v) = distance up to rounding: step just inside.
        return max(0.0, v - 1e-9)


@dataclass(frozen=True, eq=False)
class ThreatClassifier:
    """The classifier of Fig. 5 with thresholds derived from braking (see the module docstring).

    Parameters
    ----------
    stopping : StoppingModel
        ``D(v)``.
    hull_radius : float
        ``r``: radius of the vehicle's hull, m.
    margin : float
        ``m``: clearance kept beyond the hull along the motion, m.
    slow_horizon : float
        ``H = T_slow - T_stop``, s (> 0).
    """

    stopping: StoppingModel
    hull_radius: float
    margin: float
    slow_horizon: float

    def __post_init__(self) -> None:
        for name in ("hull_radius", "margin"):
            x = getattr(self, name)
            if not (math.isfinite(x) and x >= 0):
                raise ValueError(f"{name}: must be a finite number of metres >= 0, got {x!r}")
        if not (math.isfinite(self.slow_horizon) and self.slow_horizon > 0):
            raise ValueError(f"slow_horizon: must be a positive number of seconds, got {self.slow_horizon!r}")

    def stop_distance(self, speed: float) -> float:
        """``r + m + D(v)``: below this distance a hover command is needed now, m."""
        return self.hull_radius + self.margin + self.stopping.distance(speed)

    def evasive_distance(self, speed: float) -> float:
        """``r + D(v)``: below this distance hovering can no longer avoid contact, m."""
        return self.hull_radius + self.stopping.distance(speed)

    def thresholds(self, speed: float) -> tuple[float, float, float]:
        """``(T_evasive, T_stop, T_slow)`` at ``speed`` (m/s, > 0), s."""
        v = abs(float(speed))
        if not v > 0:
            return math.inf, math.inf, math.inf
        t_stop = self.stop_distance(v) / v
        return self.evasive_distance(v) / v, t_stop, t_stop + self.slow_horizon

    def allowed_speed(self, distance: float) -> float:
        """``v_allow(d)``: the largest speed toward an obstacle ``d`` m away that still stops short.

        The largest ``v`` with ``r + m + D(v) <= d``, m/s; 0 within ``r + m``; ``inf`` for an
        infinite distance (nothing in the way).
        """
        if distance == math.inf:
            return math.inf
        return self.stopping.max_speed(distance - self.hull_radius - self.margin)

    def classify(self, distance: float, speed: float) -> tuple[ThreatLevel, float, float]:
        """Threat level, slow factor ``k`` and TTC for an obstacle ``distance`` m ahead at ``speed``.

        Parameters
        ----------
        distance : float
            Distance to the first obstacle along the motion, m (``inf``: none).
        speed : float
            Speed along the motion, m/s (>= 0).

        Returns
        -------
        level : ThreatLevel
        k : float
            The Slow factor in [0, 1]: 1 at No action, 0 at Stop and Evasive.
        ttc : float
            ``distance / speed``, s; ``inf`` when nothing threatens (no obstacle, or at rest).
        """
        v = float(speed)
        d = float(distance)
        if not (v > 0.0) or d == math.inf:
            return ThreatLevel.NONE, 1.0, math.inf
        ttc = d / v
        braking = self.stopping.distance(v)  # D(v), once for both thresholds
        if d < self.hull_radius + braking:  # evasive_distance(v)
            return ThreatLevel.EVASIVE, 0.0, ttc
        d_stop = self.hull_radius + self.margin + braking  # stop_distance(v), the same sums
        if d < d_stop:
            return ThreatLevel.STOP, 0.0, ttc
        # TTC - T_stop = (d - d_stop) / v, so the comparisons stay in distances.
        excess = d - d_stop
        band = v * self.slow_horizon
        if excess < band:
            return ThreatLevel.SLOW, excess / band, ttc
        return ThreatLevel.NONE, 1.0, ttc
