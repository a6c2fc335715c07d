"""FastSLAM's input filter: sideways sonar echoes that the ground explains carry no obstacle.

A sonar reports the nearest echo in its cone. When the vehicle tilts (it pitches forward to
accelerate, up to ``max_tilt`` = 30 deg), the lower edge of a sideways cone dips under the horizon
and meets the floor, at ``h / sin(half_fov - elevation)`` for a sonar ``h`` above the ground whose
boresight is ``elevation`` above the horizon: from 1.5 m with a 15 deg half cone, at 5.6 m for a
level sonar tilted 0 deg, 2.5 m at 20 deg. An inverse sensor model that marks the cells at that
range across the whole cone then puts a phantom wall in the flight layer, in front of a vehicle
accelerating forward and behind one braking, exactly where the pilot is going.

With an altimeter the ground plane is known, so an echo at or beyond the range where the cone
meets the floor (less ``tolerance``) is ambiguous: the floor alone explains it. Such a reading is
turned into ``INVALID`` (no evidence: it neither marks nor clears), which is how the fastslam and
reactive shields see it. An echo clearly nearer than the floor is kept (a real obstacle), and so
is every reading of a vehicle without an altitude.
"""

from __future__ import annotations

import math

import numpy as np

from safeteleop_gym.geometry import world_z_row
from safeteleop_gym.sensor_frame import SensorFrame, SensorLayout, SonarStatus
from shields.fastslam._floor_kernels import floor_echoes

_VALID = int(SonarStatus.VALID)  # a Python int: compared with list items every step


class FloorEchoFilter:
    """Replace floor-explained sideways echoes by ``INVALID`` (see the module docstring).

    Parameters
    ----------
    layout : SensorLayout
        The sonars; those with a horizontal boresight component of at least cos(45 deg) are checked.
    tolerance : float
        Echoes within this of the floor range (or beyond it) count as the floor, m (0.3).
    """

    def __init__(self, layout: SensorLayout, tolerance: float = 0.3) -> None:
        if not (math.isfinite(tolerance) and tolerance >= 0):
            raise ValueError(f"tolerance: must be a finite number of metres >= 0, got {tolerance!r}")
        self.layout = layout
        self.tolerance = float(tolerance)
        d = np.asarray(layout.directions, dtype=np.float64)
        self._index = np.flatnonzero(np.hypot(d[:, 0], d[:, 1]) >= math.sqrt(0.5))
        self._dirs = d[self._index]
        self._pos = np.asarray(layout.positions, dtype=np.float64)[self._index]
        self._half = 0.5 * np.asarray(layout.fov, dtype=np.float64)[self._index]
        self._dirs_list = [tuple(v) for v in self._dirs.tolist()]
        self._pos_list = [tuple(v) for v in self._pos.tolist()]
        self._half_list = self._half.tolist()
        self._index_list = self._index.tolist()
        self.rejected = 0
        """Readings rejected since construction (a diagnostic)."""
        self.use_kernel = True
        """Judge the echoes in one kernel (:func:`._floor_kernels.floor_echoes`); False: the Python,
        its twin (a test holds them equal)."""
        self._half = np.ascontiguousarray(self._half)
        self._bad = np.zeros(len(self._index), dtype=np.int64)

    def floor_ranges(self, frame: SensorFrame, only=None) -> list[float]:
        """Range at which each checked sonar's cone first meets the floor, m (inf: never).

        ``only``: positions (into the checked sonars) to compute; the others read inf.
        """
        n = len(self._index)
        out = [math.inf] * n
        alt = float(frame.altitude)
        roll, pitch, _ = frame.attitude.tolist()
        if not (math.isfinite(alt) and alt >= 0 and math.isfinite(roll) and math.isfinite(pitch)):
            return out
        # Only the world z of body vectors matters: the third row of the body -> world rotation.
        r0, r1, r2 = world_z_row(roll, pitch)
        for m in range(n) if only is None else only:
            dx, dy, dz = self._dirs_list[m]
            px, py, pz = self._pos_list[m]
            elev = math.asin(max(-1.0, min(1.0, r0 * dx + r1 * dy + r2 * dz)))
            height = alt + r0 * px + r1 * py + r2 * pz
            dip = self._half_list[m] - elev  # angle of the lowest ray below the horizon
            if dip > 1e-6 and height > 0:
                out[m] = height / math.sin(min(dip, 0.5 * math.pi))
        return out

    def __call__(self, frame: SensorFrame) -> SensorFrame:
        """``frame`` with its floor-explained echoes made ``INVALID`` (the same frame if there are none)."""
        if self.use_kernel:
            n = floor_echoes(
                frame.sonar_status, frame.sonar_range, frame.attitude, float(frame.altitude),
                self._dirs, self._pos, self._half, self._index, self.tolerance, self._bad,
            )  # fmt: skip
            return frame if n == 0 else self._reject(frame, self._bad[:n].tolist())
        status = frame.sonar_status.tolist()
        echoes = [m for m, i in enumerate(self._index_list) if status[i] == _VALID]
        if not echoes:
            return frame
        floor = self.floor_ranges(frame, echoes)
        ranges = frame.sonar_range.tolist()
        bad = [
            self._index_list[m] for m in echoes if ranges[self._index_list[m]] >= floor[m] - self.tolerance
        ]
        if not bad:
            return frame
        return self._reject(frame, bad)

    def _reject(self, frame: SensorFrame, bad: list[int]) -> SensorFrame:
        new_status = frame.sonar_status.copy()
        new_range = frame.sonar_range.copy()
        new_status[bad] = SonarStatus.INVALID
        new_range[bad] = math.nan
        self.rejected += len(bad)
        return frame.with_sonars(new_range, new_status)
