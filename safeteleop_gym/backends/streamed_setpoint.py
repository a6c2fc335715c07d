"""What the hardware backends share: a set-point streamed by a keep-alive thread, and a wall clock.

A real vehicle cannot be stepped: it flies on while the environment thinks. The env's
``send_command`` only replaces the set-point that the backend's keep-alive thread streams to the
vehicle, and ``read_frame`` sleeps to the end of the control period before reading the newest
sensor data.
"""

from __future__ import annotations

import threading
import time

import numpy as np

from safeteleop_gym.backends.base import VehicleBackend
from safeteleop_gym.sensor_frame import SensorFrame


class StreamedSetpoint(VehicleBackend):
    """The base of :class:`MavlinkBackend` and :class:`CrazyflieBackend`.

    The class using it owns ``dt`` (s), ``_lock`` (a ``threading.Lock``), ``_check_open()`` and
    ``_frame(now) -> SensorFrame``; it calls :meth:`_start_clock` (under the lock) when a flight
    starts. The keep-alive thread reads ``_command`` and its age ``now - _command_t``.
    """

    dt: float
    _lock: threading.Lock
    _command: np.ndarray
    _command_t: float
    _t0: float
    _next_tick: float

    def _start_clock(self) -> None:
        """Start the control clock and the set-point's age at now; call with ``_lock`` held."""
        self._command_t = self._t0 = time.monotonic()
        self._next_tick = self._t0 + self.dt

    def __deepcopy__(self, memo: dict) -> StreamedSetpoint:
        """A live link is one vehicle: deep copies (gymnasium copies the env's spec) share it."""
        return self

    def send_command(self, command: np.ndarray) -> None:
        """Set the streamed set-point ``(vx, vy, vz, yaw_rate)`` (world frame, m/s, rad/s)."""
        c = np.asarray(command, dtype=np.float64)
        if c.shape != (4,) or not np.all(np.isfinite(c)):
            raise ValueError(f"command: expected 4 finite numbers (vx, vy, vz, yaw_rate), got {command!r}")
        with self._lock:
            self._command = c.copy()
            self._command_t = time.monotonic()

    def read_frame(self) -> SensorFrame:
        """Sleep to the end of the control period and return the newest readings as a frame."""
        self._check_open()
        now = time.monotonic()
        with self._lock:
            tick = self._next_tick
            # Behind by more than a period (a slow step): restart the clock instead of racing.
            self._next_tick = tick + self.dt if now - tick < self.dt else now + self.dt
        if tick > now:
            time.sleep(tick - now)
        return self._frame(time.monotonic())

    def _check_open(self) -> None:  # pragma: no cover - provided by the backend
        raise NotImplementedError

    def _frame(self, now: float) -> SensorFrame:  # pragma: no cover - provided by the backend
        raise NotImplementedError
