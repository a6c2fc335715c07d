"""The seam between the environment and a vehicle: simulated, real, or replayed.

The environment never touches PyBullet, MAVLink or a log file directly; it talks to a
:class:`VehicleBackend`. One control period of the environment is::

    backend.send_command(command)   # (vx, vy, vz, yaw_rate): world frame, m/s and rad/s
    frame = backend.read_frame()    # blocks until the period ends; the newest SensorFrame
    truth = backend.ground_truth()  # None on hardware

A simulator advances its physics by ``dt`` inside ``read_frame``; a hardware backend streams the
set-point from a keep-alive thread and waits for the wall clock.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from safeteleop_gym.sensor_frame import SensorFrame, SensorLayout


@dataclass(frozen=True, eq=False)
class GroundTruth:
    """What only a simulator (or a motion-capture log) knows.

    Attributes
    ----------
    position : ndarray (3,)
        Centre of mass in the world frame, m.
    velocity : ndarray (3,)
        World-frame velocity, m/s.
    attitude : ndarray (3,)
        True roll, pitch, yaw, rad.
    collision : bool
        The hull touched an obstacle (or the floor) during the last control period.
    min_clearance : float
        Smallest distance hull-to-obstacle over the last control period, m (0 in contact).
    out_of_bounds : bool
        The centre of mass left the world's flying volume.
    """

    position: np.ndarray
    velocity: np.ndarray
    attitude: np.ndarray
    collision: bool
    min_clearance: float
    out_of_bounds: bool


@runtime_checkable
class VehicleBackend(Protocol):
    """A vehicle the environment can fly. See the module docstring for one control period."""

    layout: SensorLayout
    """Geometry of the vehicle's range sensors."""
    dt: float
    """Control period, s."""

    def reset(self, seed: int | None = None) -> SensorFrame:
        """Bring the vehicle to its start pose (or take over where it is) and return a first frame."""
        ...

    def send_command(self, command: np.ndarray) -> None:
        """Set the velocity set-point ``(vx, vy, vz, yaw_rate)`` (world frame, m/s, rad/s); finite."""
        ...

    def read_frame(self) -> SensorFrame:
        """Wait for the end of the current control period and return the newest sensor frame."""
        ...

    def ground_truth(self) -> GroundTruth | None:
        """The true state after the last period, or None where the backend cannot know it."""
        ...

    def close(self) -> None:
        """Release the simulator, link or file. Calling it twice is harmless."""
        ...
