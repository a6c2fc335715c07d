"""Active perception (paper Fig. 3): turn a sonar toward unknown space the pilot wants to enter.

Along the pilot's desired direction ``u`` the volume check finds the first non-free cell. If it is
Unknown and no sonar is aligned with ``u``, the routine yaws the vehicle so that the sonar nearest
in azimuth faces ``u``, while the pilot's velocity is still applied (the classifier may limit it).
Mapping then turns the unknown cells ahead into Free or Occupied ones, so the vehicle never flies
into space no sensor has seen. Unknown cells within the threshold TH count as obstacles as well
(:meth:`VolumeHit.obstacle <shields.decision.volume_check.VolumeHit.obstacle>`), and active
perception still turns a sonar toward them: right after take-off every direction between the
cones is unknown, and without the turn the vehicle would be stuck facing a blind direction.

Only yaw is ours to command, so alignment is judged in azimuth, for the sonars that look sideways
(a horizontal component of at least ``cos(45 deg)``): the sonar ``i`` at body azimuth ``alpha_i``
covers ``u`` (azimuth ``psi_u``) when ``|wrap(psi_u - yaw - alpha_i)| <= f * fov_i / 2``, with
``f = cover_fraction`` (1 is the cone's edge; 0.5 asks for the boresight within a quarter cone).
The yaw rate is a proportional turn of the yaw error, ``r = e / T`` (``T`` the perception time
constant), clipped to the vehicle's ``max_yaw_rate``. Directions within 45 deg of vertical are left
to the up/down sonars: no yaw can help them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from safeteleop_gym.sensor_frame import SensorLayout

_MIN_HORIZONTAL = math.sqrt(0.5)


def wrap_angle(angle: float) -> float:
    """``angle`` wrapped to ``[-pi, pi)``, rad."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


@dataclass(frozen=True)
class SonarRing:
    """The sideways-looking sonars of a layout, as active perception sees them.

    Attributes
    ----------
    index : tuple of int
        Positions of these sonars in the layout.
    azimuth : tuple of float
        Body-frame azimuth of each boresight, rad (counter-clockwise from body +x).
    half_fov : tuple of float
        Half cone angle of each, rad.
    """

    index: tuple[int, ...]
    azimuth: tuple[float, ...]
    half_fov: tuple[float, ...]

    @classmethod
    def from_layout(cls, layout: SensorLayout) -> SonarRing:
        """Pick the sonars whose boresight has a horizontal component of at least cos(45 deg)."""
        idx, az, hf = [], [], []
        for i, (d, fov) in enumerate(zip(layout.directions, layout.fov, strict=True)):
            h = math.hypot(float(d[0]), float(d[1]))
            if h >= _MIN_HORIZONTAL:
                idx.append(i)
                az.append(math.atan2(float(d[1]), float(d[0])))
                hf.append(0.5 * float(fov))
        return cls(tuple(idx), tuple(az), tuple(hf))

    def nearest(self, yaw: float, azimuth: float) -> tuple[int, float]:
        """The ring entry nearest in azimuth to world ``azimuth`` at vehicle ``yaw``, and the error.

        Returns ``(j, e)`` with ``j`` an index into this ring (-1 if the ring is empty) and
        ``e = wrap(azimuth - yaw - alpha_j)`` the yaw change that makes sonar ``j`` face it, rad.
        """
        best, err = -1, math.inf
        for j, a in enumerate(self.azimuth):
            e = wrap_angle(azimuth - yaw - a)
            if abs(e) < abs(err):
                best, err = j, e
        return best, err


class Perception(NamedTuple):
    """Outcome of active perception for one step (a named tuple: built every step).

    Attributes
    ----------
    active : bool
        The routine is turning the vehicle (it sets the yaw rate).
    yaw_rate : float
        The yaw rate it commands, rad/s (0 when inactive).
    sonar : int
        Layout index of the sonar nearest the desired direction (-1: none can face it).
    yaw_error : float
        Yaw change that would make that sonar face the direction, rad (0 when not applicable).
    covered : bool
        A sonar already faces the direction (within the cover fraction of its half cone).
    """

    active: bool = False
    yaw_rate: float = 0.0
    sonar: int = -1
    yaw_error: float = 0.0
    covered: bool = False


INACTIVE = Perception()


def active_perception(
    ring: SonarRing,
    yaw: float,
    direction: tuple[float, float, float],
    first_unknown: bool,
    cover_fraction: float,
    time_constant: float,
    max_yaw_rate: float,
) -> Perception:
    """Fig. 3 for one step.

    Parameters
    ----------
    ring : SonarRing
        The sideways sonars.
    yaw : float
        Current yaw, rad.
    direction : (float, float, float)
        Unit desired direction of motion (world frame).
    first_unknown : bool
        The first non-free cell along ``direction`` is Unknown (from the volume check).
    cover_fraction : float
        ``f``: fraction of the half cone within which a sonar counts as facing the direction.
    time_constant : float
        ``T`` of the proportional turn, s.
    max_yaw_rate : float
        Clip of the commanded yaw rate, rad/s.

    Returns
    -------
    Perception
    """
    ux, uy, uz = direction
    h = math.hypot(ux, uy)
    if h < _MIN_HORIZONTAL or not ring.index:
        return INACTIVE
    j, err = ring.nearest(yaw, math.atan2(uy, ux))
    covered = abs(err) <= cover_fraction * ring.half_fov[j]
    sonar = ring.index[j]
    if covered or not first_unknown:
        return Perception(False, 0.0, sonar, err, covered)
    rate = max(-max_yaw_rate, min(max_yaw_rate, err / time_constant))
    return Perception(True, rate, sonar, err, False)
