"""The sensor data every backend produces and every shield consumes.

Frames of reference: the world frame is z up, metres, yaw in radians (about z, counter-clockwise
from +x). The body frame is x forward, y left, z up (FLU). A sonar direction ``d`` in the body
frame points along ``R(roll, pitch, yaw) @ d`` in the world frame, with ``R = Rz(yaw) Ry(pitch) Rx(roll)``.
"""

from __future__ import annotations

import pickle
from dataclasses import dataclass, field, fields
from enum import IntEnum

import numpy as np


class SonarStatus(IntEnum):
    """What one sonar reading means."""

    VALID = 0
    """An echo: ``sonar_range`` holds the distance to the nearest surface in the cone."""
    NO_ECHO = 1
    """Nothing within ``max_range``: evidence that the cone is free up to ``max_range``."""
    INVALID = 2
    """No data (dropout, stale, not yet sampled): no evidence at all."""


def _frozen_array(value, shape: tuple[int, ...] | None, name: str, dtype=np.float64) -> np.ndarray:
    arr = np.array(value, dtype=dtype)
    if shape is not None and arr.shape != shape:
        raise ValueError(f"{name}: expected shape {shape}, got {arr.shape}")
    arr.setflags(write=False)
    return arr


_LAYOUT_ARRAYS = ("directions", "positions", "fov", "min_range", "max_range", "rate_hz")
_FRAME_ARRAYS = ("sonar_range", "sonar_status", "attitude", "velocity")


def _arrays_equal(a, b) -> bool:
    return bool(np.array_equal(a, b, equal_nan=True))


@dataclass(frozen=True, eq=False)
class SensorLayout:
    """Where the range sensors sit on the vehicle and what they can see.

    Attributes
    ----------
    directions : ndarray, shape (n, 3)
        Unit boresight of each sonar in the body frame (x forward, y left, z up).
    positions : ndarray, shape (n, 3)
        Mounting point of each sonar in the body frame, metres from the centre of mass.
    fov : ndarray, shape (n,)
        Full cone angle of each sonar, radians.
    min_range, max_range : ndarray, shape (n,)
        Range limits, metres. Nothing closer than ``min_range`` is reported; nothing within
        ``max_range`` reads ``NO_ECHO``.
    rate_hz : ndarray, shape (n,)
        Update rate of each sonar, Hz. Between updates the last reading is repeated.
    names : tuple of str
        A label for each sonar (``"front"``, ``"down"``, ...).
    has_altimeter : bool
        Whether frames carry an altitude (otherwise ``altitude`` is NaN).
    """

    directions: np.ndarray
    positions: np.ndarray
    fov: np.ndarray
    min_range: np.ndarray
    max_range: np.ndarray
    rate_hz: np.ndarray
    names: tuple[str, ...] = field(default=())
    has_altimeter: bool = True

    def __post_init__(self) -> None:
        d = np.asarray(self.directions, dtype=np.float64)
        if d.ndim != 2 or d.shape[1] != 3:
            raise ValueError(f"directions: expected shape (n, 3), got {d.shape}")
        n = d.shape[0]
        norms = np.linalg.norm(d, axis=1)
        if not np.all(norms > 0):
            raise ValueError("directions: every sonar direction must be a non-zero vector")
        object.__setattr__(self, "directions", _frozen_array(d / norms[:, None], (n, 3), "directions"))
        object.__setattr__(self, "positions", _frozen_array(self.positions, (n, 3), "positions"))
        for name in ("fov", "min_range", "max_range", "rate_hz"):
            values = np.broadcast_to(getattr(self, name), (n,))
            object.__setattr__(self, name, _frozen_array(values, (n,), name))
        if not np.all((self.fov > 0) & (self.fov < np.pi)):
            raise ValueError("fov: every cone angle must be in (0, pi) radians")
        if not np.all((self.min_range >= 0) & (self.max_range > self.min_range)):
            raise ValueError("max_range: must exceed min_range >= 0 for every sonar")
        if not np.all(self.rate_hz > 0):
            raise ValueError("rate_hz: every sonar rate must be positive")
        names = tuple(self.names) if self.names else tuple(f"sonar{i}" for i in range(n))
        if len(names) != n:
            raise ValueError(f"names: expected {n} names, got {len(names)}")
        object.__setattr__(self, "names", names)

    @property
    def n(self) -> int:
        """Number of sonars."""
        return self.directions.shape[0]

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, SensorLayout):
            return NotImplemented
        return (
            self.names == other.names
            and self.has_altimeter == other.has_altimeter
            and all(_arrays_equal(getattr(self, f), getattr(other, f)) for f in _LAYOUT_ARRAYS)
        )

    __hash__ = None  # mutable-free but array-valued: compare with ==, do not hash

    def __reduce__(self):
        # A layout crosses a vector env's pipe inside every frame: pickle it as bytes computed once,
        # and unpickle equal bytes to one shared (immutable) layout per process.
        state = self.__dict__.get("_pickled")
        if state is None:
            values = {f.name: getattr(self, f.name) for f in fields(self)}
            state = pickle.dumps(values, protocol=pickle.HIGHEST_PROTOCOL)
            object.__setattr__(self, "_pickled", state)
        return (_layout_from_pickle, (state,))


_LAYOUTS: dict[bytes, SensorLayout] = {}
_LAYOUTS_KEPT = 64


def _layout_from_pickle(state: bytes) -> SensorLayout:
    """The layout pickled as ``state``: the same object for equal bytes (see ``SensorLayout.__reduce__``)."""
    layout = _LAYOUTS.get(state)
    if layout is None:
        layout = SensorLayout(**pickle.loads(state))
        if len(_LAYOUTS) >= _LAYOUTS_KEPT:
            _LAYOUTS.pop(next(iter(_LAYOUTS)))
        _LAYOUTS[state] = layout
    return layout


@dataclass(frozen=True, eq=False)
class SensorFrame:
    """One reading of every onboard sensor, as a shield sees it.

    Attributes
    ----------
    t : float
        Time of the frame, seconds since the episode started.
    sonar_range : ndarray, shape (n,)
        Range of each sonar, metres. Meaningful only where ``sonar_status`` is ``VALID``;
        ``max_range`` for ``NO_ECHO``; NaN for ``INVALID``.
    sonar_status : ndarray of int8, shape (n,)
        A :class:`SonarStatus` per sonar.
    altitude : float
        Height above the ground below the vehicle, metres; NaN without an altimeter or reading.
    attitude : ndarray, shape (3,)
        Roll, pitch, yaw in radians (IMU estimate, world frame, z up).
    velocity : ndarray, shape (3,)
        Velocity estimate in the world frame, m/s; NaN where the backend has none.
    layout : SensorLayout
        The sonar geometry these readings come from.
    """

    t: float
    sonar_range: np.ndarray
    sonar_status: np.ndarray
    altitude: float
    attitude: np.ndarray
    velocity: np.ndarray
    layout: SensorLayout

    def __post_init__(self) -> None:
        n = self.layout.n
        object.__setattr__(self, "t", float(self.t))
        object.__setattr__(self, "altitude", float(self.altitude))
        object.__setattr__(self, "sonar_range", _frozen_array(self.sonar_range, (n,), "sonar_range"))
        status = _frozen_array(self.sonar_status, (n,), "sonar_status", dtype=np.int8)
        # As unsigned bytes a negative int8 reads >= 128: one max() checks 0 <= s <= 2 (cheaper
        # than two numpy reductions on a handful of values; frames are built every step).
        if n and max(status.tobytes()) > 2:
            raise ValueError("sonar_status: values must be SonarStatus members (0, 1, 2)")
        object.__setattr__(self, "sonar_status", status)
        object.__setattr__(self, "attitude", _frozen_array(self.attitude, (3,), "attitude"))
        object.__setattr__(self, "velocity", _frozen_array(self.velocity, (3,), "velocity"))

    def __eq__(self, other: object) -> bool:
        # Value equality (NaN equal to NaN), so that identical episodes give equal infos.
        if not isinstance(other, SensorFrame):
            return NotImplemented
        return (
            _arrays_equal(self.t, other.t)
            and _arrays_equal(self.altitude, other.altitude)
            and all(_arrays_equal(getattr(self, f), getattr(other, f)) for f in _FRAME_ARRAYS)
            and (self.layout is other.layout or self.layout == other.layout)
        )

    __hash__ = None

    def __reduce__(self):
        # Lean across process boundaries (a frame is in every step's info): raw bytes, no re-validation.
        return (
            _frame_from_pickle,
            (
                self.t,
                self.altitude,
                self.sonar_range.tobytes(),
                self.sonar_status.tobytes(),
                self.attitude.tobytes(),
                self.velocity.tobytes(),
                self.layout,
            ),
        )

    @property
    def valid(self) -> np.ndarray:
        """Boolean mask of sonars with an echo."""
        return self.sonar_status == SonarStatus.VALID

    def with_sonars(self, sonar_range: np.ndarray, sonar_status: np.ndarray) -> SensorFrame:
        """This frame with other sonar readings, everything else shared.

        For filters that edit a frame's readings every step: ``sonar_range`` (float64) and
        ``sonar_status`` (int8 :class:`SonarStatus` values) must have this frame's shape and dtypes;
        they are taken as they are (made read-only, not copied), the rest is not validated again.
        """
        n = self.layout.n
        if sonar_range.shape != (n,) or sonar_range.dtype != np.float64:
            raise ValueError(
                f"sonar_range: expected float64 of shape ({n},), got {sonar_range.dtype} {sonar_range.shape}"
            )
        if sonar_status.shape != (n,) or sonar_status.dtype != np.int8:
            raise ValueError(
                f"sonar_status: expected int8 of shape ({n},), got {sonar_status.dtype} {sonar_status.shape}"
            )
        if n and max(sonar_status.tobytes()) > 2:
            raise ValueError("sonar_status: values must be SonarStatus members (0, 1, 2)")
        sonar_range.setflags(write=False)
        sonar_status.setflags(write=False)
        frame = object.__new__(SensorFrame)
        frame.__dict__.update(self.__dict__, sonar_range=sonar_range, sonar_status=sonar_status)
        return frame


def _frame_from_pickle(t, altitude, sonar_range, sonar_status, attitude, velocity, layout) -> SensorFrame:
    """Rebuild a pickled, already validated frame; ``frombuffer`` arrays of bytes are read-only."""
    frame = object.__new__(SensorFrame)
    frame.__dict__.update(
        t=t,
        sonar_range=np.frombuffer(sonar_range, dtype=np.float64),
        sonar_status=np.frombuffer(sonar_status, dtype=np.int8),
        altitude=altitude,
        attitude=np.frombuffer(attitude, dtype=np.float64),
        velocity=np.frombuffer(velocity, dtype=np.float64),
        layout=layout,
    )
    return frame
