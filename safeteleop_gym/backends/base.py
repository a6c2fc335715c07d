"""The seam between the environment and a vehicle: simulated, real, or replayed.

The environment never touches PyBullet, MAVLink or a log file directly; it talks to a
:class:`VehicleBackend`. One control period of the environment is::

    backend.send_command(command)   # (vx, vy, vz, yaw_rate): world frame, m/s and rad/s
    frame = backend.read_frame()    # blocks until the period ends; the newest SensorFrame
    truth = backend.ground_truth()  # None on hardware

A simulator advances its physics by ``dt`` inside ``read_frame``; a hardware backend streams the
set-point from a keep-alive thread and waits for the wall clock. Backends are registered by name in
:mod:`safeteleop_gym.backends.registry`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from safeteleop_gym.sensor_frame import SensorFrame, SensorLayout
from safeteleop_gym.vehicle.params import QuadrotorParams

if TYPE_CHECKING:
    from safeteleop_gym.sensors.presets import SensorConfig
    from safeteleop_gym.worlds import World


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


class VehicleBackend:
    """A vehicle the environment can fly: subclass it and implement the five methods.

    See the module docstring for one control period. The attributes below have defaults here,
    for a backend that has no notion of them; the simulator sets them all.

    Attributes
    ----------
    layout : SensorLayout
        Geometry of the vehicle's range sensors (set by the subclass).
    dt : float
        Control period, s (set by the subclass).
    command_limits : (float, float, float)
        ``(max_speed, max_vertical_speed, max_yaw_rate)`` the vehicle flies, m/s and rad/s: what
        an action of 1 means (the env's ``max_speed`` sets the horizontal one). The simulated
        vehicle's by default.
    params : QuadrotorParams or None
        The vehicle's physical model where known (shields take its braking model); None for a
        vehicle the project has no model of.
    altitude_max : float
        Largest altitude reading, m: the upper bound of the ``altitude`` observation.
    sensor_config : SensorConfig or None
        The sensor models behind the frames (fault injection scales its noise by theirs).
    world : World or None
        The concrete world of the current episode where the backend knows it (the simulator);
        None otherwise, and the env reports the world it was given.
    world_seed : int or None
        The seed the current episode's procedural world was drawn from; None for a fixed world.
    draws_worlds : bool
        Whether ``reset(seed, world_seed=...)`` draws a procedural world from ``world_seed`` (the
        simulator); the env's ``split`` needs it.
    """

    layout: SensorLayout
    dt: float
    command_limits: tuple[float, float, float] = (
        QuadrotorParams.max_speed,
        QuadrotorParams.max_vertical_speed,
        QuadrotorParams.max_yaw_rate,
    )
    params: QuadrotorParams | None = None
    altitude_max: float = 10.0
    sensor_config: SensorConfig | None = None
    world: World | None = None
    world_seed: int | None = None
    draws_worlds: bool = False

    def reset(self, seed: int | None = None) -> SensorFrame:
        """Bring the vehicle to its start pose (or take over where it is) and return a first frame."""
        raise NotImplementedError

    def send_command(self, command: np.ndarray) -> None:
        """Set the velocity set-point ``(vx, vy, vz, yaw_rate)`` (world frame, m/s, rad/s); finite."""
        raise NotImplementedError

    def read_frame(self) -> SensorFrame:
        """Wait for the end of the current control period and return the newest sensor frame."""
        raise NotImplementedError

    def ground_truth(self) -> GroundTruth | None:
        """The true state after the last period, or None where the backend cannot know it."""
        return None

    def close(self) -> None:
        """Release the simulator, link or file. Calling it twice is harmless."""

    @property
    def link_lost(self) -> bool:
        """Whether the link to the vehicle is gone (the env then holds and truncates the episode)."""
        return False

    def link_info(self) -> dict[str, Any] | None:
        """What the env reports in ``info["link"]`` each step, for a backend with a link to report
        (MAVLink: armed state, mode, silent sensors, dropped packets); None otherwise. A report with
        ``disarmed_in_flight`` True ends the episode (truncated), as a lost link does."""
        return None

    def render(self) -> np.ndarray | None:
        """An RGB image (H, W, 3) uint8 of the vehicle for ``render_mode="rgb_array"``, else None."""
        return None
