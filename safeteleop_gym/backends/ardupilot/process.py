"""An :class:`ArduCopterSitl` in a process of its own, its ground truth shared with the caller.

The bridge answers the autopilot 800 times a second; in the env's process it would compete for the
interpreter lock with the shield and the MAVLink threads, and a stalled bridge stalls the
autopilot's clock (lock-step) until the env declares the link lost. :class:`SitlProcess` runs the
launcher in a child process (``spawn``) and publishes the physics' ground truth every 10 ms in a
small shared array; :meth:`SitlProcess.ground_truth` reads it, with contact and the smallest
clearance accumulated since the previous read.
"""

from __future__ import annotations

import math
import multiprocessing as mp
import queue
import time
from typing import Any

import numpy as np

from safeteleop_gym.backends.base import GroundTruth
from safeteleop_gym.errors import BackendError

_POS, _VEL, _ATT, _CONTACT, _CLEARANCE, _OOB, _VALID = 0, 3, 6, 9, 10, 11, 12
_SIZE = 13
PUBLISH_PERIOD = 0.01
"""Seconds between ground-truth updates in the shared array."""


def _serve(kwargs: dict, shared, stop, events) -> None:
    """The child: start the SITL, report readiness, publish ground truth until ``stop``."""
    from safeteleop_gym.backends.ardupilot.launcher import ArduCopterSitl, die_with_parent

    die_with_parent()  # a killed env takes its autopilot along (the autopilot dies with this child)

    sitl = None
    try:
        sitl = ArduCopterSitl(**kwargs)
        sitl.start()
        events.put(("ready", sitl.wait_ready()))
        while not stop.wait(PUBLISH_PERIOD):
            truth = sitl.bridge.ground_truth()
            with shared.get_lock():
                shared[_POS : _POS + 3] = truth.position.tolist()
                shared[_VEL : _VEL + 3] = truth.velocity.tolist()
                shared[_ATT : _ATT + 3] = truth.attitude.tolist()
                shared[_CONTACT] = max(shared[_CONTACT], float(truth.collision))
                shared[_CLEARANCE] = min(shared[_CLEARANCE], truth.min_clearance)
                shared[_OOB] = float(truth.out_of_bounds)
                shared[_VALID] = 1.0
            if sitl.process is not None and sitl.process.poll() is not None:
                raise BackendError(f"arducopter exited: {sitl.console_tail()}")
    except Exception as e:  # noqa: BLE001 - reported to the parent, which raises it
        events.put(("error", f"{type(e).__name__}: {e}"))
    finally:
        if sitl is not None:
            summary = sitl.stop()
            sitl.close()
            events.put(("summary", summary))


class SitlProcess:
    """Run ``ArduCopterSitl(**kwargs)`` in a child process (module docstring).

    Parameters
    ----------
    **kwargs
        Arguments of :class:`~safeteleop_gym.backends.ardupilot.launcher.ArduCopterSitl`
        (picklable: a world given as a name, a path or a dict).
    """

    def __init__(self, **kwargs: Any) -> None:
        ctx = mp.get_context("spawn")
        self._shared = ctx.Array("d", _SIZE)
        self._shared[_CLEARANCE] = math.inf
        self._stop = ctx.Event()
        self._events = ctx.Queue()
        self._proc = ctx.Process(
            target=_serve,
            args=(kwargs, self._shared, self._stop, self._events),
            name="ardupilot-sitl",
            daemon=True,
        )
        self.summary: dict[str, Any] | None = None
        """The child's ground-truth summary (with the logs), once stopped."""
        self._proc.start()

    def wait_ready(self, timeout: float) -> float:
        """Block until the autopilot can arm; returns its simulated boot time, s.

        Raises
        ------
        BackendError
            If the child reports an error, dies, or is not ready within ``timeout`` s.
        """
        deadline = time.monotonic() + timeout
        while True:
            try:
                kind, value = self._events.get(timeout=min(1.0, max(deadline - time.monotonic(), 0.01)))
            except queue.Empty:
                if not self._proc.is_alive():
                    raise BackendError("the ArduPilot SITL process died while booting") from None
                if time.monotonic() > deadline:
                    raise BackendError(f"ArduPilot SITL not ready within {timeout:g} s") from None
                continue
            if kind == "ready":
                return float(value)
            if kind == "error":
                raise BackendError(f"ArduPilot SITL: {value}")

    def ground_truth(self) -> GroundTruth | None:
        """The newest true state, with contact and min clearance since the previous call."""
        s = self._shared
        with s.get_lock():
            if not s[_VALID]:
                return None
            values = np.array(s[:], dtype=np.float64)
            s[_CONTACT] = 0.0
            s[_CLEARANCE] = math.inf
        return GroundTruth(
            position=values[_POS : _POS + 3],
            velocity=values[_VEL : _VEL + 3],
            attitude=values[_ATT : _ATT + 3],
            collision=bool(values[_CONTACT]),
            min_clearance=float(values[_CLEARANCE]),
            out_of_bounds=bool(values[_OOB]),
        )

    def stop(self, timeout: float = 20.0) -> dict[str, Any] | None:
        """Stop the autopilot and the child; returns the summary. Idempotent."""
        if self._proc is None:
            return self.summary
        self._stop.set()
        deadline = time.monotonic() + timeout
        while self.summary is None and time.monotonic() < deadline:
            try:
                kind, value = self._events.get(timeout=0.5)
            except queue.Empty:
                if not self._proc.is_alive():
                    break
                continue
            if kind == "summary":
                self.summary = value
        self._proc.join(timeout=5.0)
        if self._proc.is_alive():
            self._proc.kill()
            self._proc.join(timeout=5.0)
        self._proc = None
        return self.summary
