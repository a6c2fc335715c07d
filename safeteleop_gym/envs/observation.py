"""The flat observation vector: its layout, bounds and how a SensorFrame fills it.

``env.unwrapped.obs_layout`` maps each name to its slice of the vector, in the order of
:data:`OBS_FIELDS`; the table of names, sizes, bounds and units is the env's manual
(:class:`~safeteleop_gym.envs.quadrotor.QuadrotorEnv`, "Observation Space"). The layout depends
only on the number of sonars ``n`` (size ``2 n + 14``), so a pilot that sees only the vector finds
it with :func:`obs_layout_for_size`. Every entry is finite and inside the bounds of
:attr:`ObservationLayout.space`.
"""

from __future__ import annotations

import math

import numpy as np
from gymnasium import spaces

from safeteleop_gym.envs import _kernels
from safeteleop_gym.sensor_frame import SensorFrame, SensorLayout, SonarStatus

OBS_FIELDS: tuple[tuple[str, int | None], ...] = (
    ("sonar_range", None),
    ("sonar_status", None),
    ("altitude", 1),
    ("attitude", 3),
    ("velocity", 3),
    ("goal", 3),
    ("last_action", 4),
)
"""``(name, size)`` in order; ``None``: one entry per sonar."""
OBS_NAMES = tuple(name for name, _ in OBS_FIELDS)
_FIXED = sum(size for _, size in OBS_FIELDS if size is not None)
GOAL_LIMIT = 100.0
"""Bound on each component of the ``goal`` entry, m."""
VELOCITY_LIMIT = 20.0
"""Bound on each component of the ``velocity`` entry, m/s (four times the top speed)."""


def obs_layout(n_sonars: int) -> dict[str, slice]:
    """The observation layout (name -> slice) for ``n_sonars`` sonars."""
    slices: dict[str, slice] = {}
    start = 0
    for name, size in OBS_FIELDS:
        size = n_sonars if size is None else size
        slices[name] = slice(start, start + size)
        start += size
    return slices


def obs_layout_for_size(size: int) -> dict[str, slice] | None:
    """The layout of an observation of ``size`` entries, or None if no sonar count gives that size."""
    n, odd = divmod(size - _FIXED, 2)
    return obs_layout(n) if n >= 0 and not odd else None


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
        self.slices: dict[str, slice] = obs_layout(n)
        self.size = start = self.slices[OBS_NAMES[-1]].stop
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
            frame.sonar_range,
            frame.sonar_status,
            self._max_range,
            frame.altitude,
            frame.attitude,
            frame.velocity,
            goal_delta,
            last_action,
            self._low64,
            self._high64,
            out,
        )
