"""The flat observation vector: its layout, bounds and how a SensorFrame fills it.

``env.unwrapped.obs_layout`` maps each name to its slice of the vector, in this order:

=============== ====== ============================================================= =========
name            size   content                                                       unit
=============== ====== ============================================================= =========
``sonar_range``  n     range of each sonar; ``NO_ECHO`` and ``INVALID`` read            m
                       ``max_range`` (in ``[0, max_range]``)
``sonar_status`` n     the :class:`~safeteleop_gym.SonarStatus` of each sonar as a      --
                       float: 0 VALID, 1 NO_ECHO, 2 INVALID
``altitude``     1     altimeter height above what lies below; 0 without a reading      m
``attitude``     3     IMU roll, pitch, yaw (in ``[-pi, pi]``)                        rad
``velocity``     3     velocity estimate, world frame; 0 where the sensors give none,  m/s
                       clipped to ``+-VELOCITY_LIMIT``
``goal``         3     goal minus position, world frame, clipped to ``+-GOAL_LIMIT``;     m
                       zeros for ``task="free"``
``last_action``  4     the previous action after clipping to ``[-1, 1]`` (zeros after    --
                       reset)
=============== ====== ============================================================= =========

Every entry is finite and inside the bounds of :attr:`ObservationLayout.space`.
"""

from __future__ import annotations

import math

import numpy as np
from gymnasium import spaces

from safeteleop_gym.envs import _kernels
from safeteleop_gym.sensor_frame import SensorFrame, SensorLayout, SonarStatus

OBS_NAMES = ("sonar_range", "sonar_status", "altitude", "attitude", "velocity", "goal", "last_action")
GOAL_LIMIT = 100.0
"""Bound on each component of the ``goal`` entry, m."""
VELOCITY_LIMIT = 20.0
"""Bound on each component of the ``velocity`` entry, m/s (four times the top speed)."""


class ObservationLayout:
    """Builds observation vectors for one sensor layout.

    Parameters
    ----------
    layout : SensorLayout
        The sonars (their number and ``max_range`` set the sizes and bounds).
    altitude_max : float
        Upper bound of the ``altitude`` entry, m (the altimeter's ``max_range``; any positive
        number without an altimeter, whose entry is then always 0).

    Attributes
    ----------
    slices : dict of str to slice
        The layout: name -> slice of the vector (:data:`OBS_NAMES` order).
    space : gymnasium.spaces.Box
        The float32 observation space.
    """

    def __init__(self, layout: SensorLayout, altitude_max: float) -> None:
        n = layout.n
        sizes = {"sonar_range": n, "sonar_status": n, "altitude": 1, "attitude": 3, "velocity": 3, "goal": 3,
                 "last_action": 4}  # fmt: skip
        self.slices: dict[str, slice] = {}
        start = 0
        for name in OBS_NAMES:
            self.slices[name] = slice(start, start + sizes[name])
            start += sizes[name]
        self.size = start
        low = np.empty(start, dtype=np.float32)
        high = np.empty(start, dtype=np.float32)
        bounds = {
            "sonar_range": (0.0, layout.max_range),
            "sonar_status": (0.0, float(max(SonarStatus))),
            "altitude": (0.0, altitude_max),
            "attitude": (-math.pi, math.pi),
            "velocity": (-VELOCITY_LIMIT, VELOCITY_LIMIT),
            "goal": (-GOAL_LIMIT, GOAL_LIMIT),
            "last_action": (-1.0, 1.0),
        }
        for name, (lo, hi) in bounds.items():
            low[self.slices[name]] = lo
            high[self.slices[name]] = hi
        self.low, self.high = low, high
        # float32 bounds widened to float64, so that clipping in float64 then rounding stays inside.
        self._low64 = low.astype(np.float64)
        self._high64 = high.astype(np.float64)
        self.space = spaces.Box(low=low, high=high, dtype=np.float32)
        self._max_range = np.asarray(layout.max_range, dtype=np.float64)
        self._altitude_max = float(altitude_max)
        self._n = n

    def build(self, frame: SensorFrame, goal_delta: np.ndarray, last_action: np.ndarray) -> np.ndarray:
        """The observation (float32, shape ``(size,)``) of one frame.

        Parameters
        ----------
        frame : SensorFrame
        goal_delta : ndarray (3,)
            Goal position minus vehicle position, world frame, m (zeros for no goal).
        last_action : ndarray (4,)
            The previous clipped action.
        """
        out = np.empty(self.size, dtype=np.float32)
        return _kernels.build_observation(
            frame.sonar_range, frame.sonar_status, self._max_range, frame.altitude, frame.attitude,
            frame.velocity, goal_delta, last_action, self._low64, self._high64, out,
        )  # fmt: skip
