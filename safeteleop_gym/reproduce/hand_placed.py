"""Sensor readings at hand-placed poses, motors off: how the paper's real-world data was taken.

Mendes & Ventura, section IV: "All readings were recorded with the quadrotor's motors off ... The
quadrotor was manually placed in the different poses throughout the tests." :class:`PlacedSensors`
does the same in a simulated world: it puts the vehicle at a given position and attitude (no
dynamics) and takes one reading of every sonar with the simulator's own sensor models
(:class:`~safeteleop_gym.sensors.sonar.SonarArray`: cone rays cast in PyBullet, nearest echo,
noise, dropouts, specular loss) and the IMU's attitude noise. So the frames are what the
``sim`` backend would produce at that pose, and what a FastSLAM fed from a log would see.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from safeteleop_gym.backends.pybullet_world import PyBulletWorld
from safeteleop_gym.geometry import rotation
from safeteleop_gym.sensor_frame import SensorFrame
from safeteleop_gym.sensors import _kernels
from safeteleop_gym.sensors.inertial import AttitudeSensor
from safeteleop_gym.sensors.presets import load_sensors
from safeteleop_gym.sensors.sonar import SonarArray
from safeteleop_gym.vehicle.params import QuadrotorParams
from safeteleop_gym.worlds import World, load_world


class PlacedSensors:
    """Take sensor frames at poses chosen by hand, in a world, with the simulator's sensor models.

    Parameters
    ----------
    world : World, str or dict
        Anything :func:`~safeteleop_gym.load_world` takes (not procedural).
    sensors : str or dict
        A sensor preset or suite; the paper's real vehicle is ``"paper-real"``.
    seed : int or None
        Seeds the sensor noise and dropouts.

    Notes
    -----
    Every :meth:`read` is one reading of every sonar (the frame time advances by the slowest
    sonar's period, so all are due). Frames carry no altitude and no velocity (NaN): on the
    bench, motors off, there is neither an altimeter in ``paper-real`` nor a velocity estimate.
    """

    def __init__(
        self,
        world: World | str | Mapping[str, Any],
        sensors: str | Mapping[str, Any] = "paper-real",
        seed: int | None = None,
    ) -> None:
        self.world = load_world(world)
        if self.world.is_procedural:
            raise ValueError("world: hand-placed readings need a concrete world, not a procedural template")
        self.layout, self.config = load_sensors(sensors)
        self.sonars = SonarArray(self.layout, self.config)
        self.imu = AttitudeSensor(self.config.attitude_noise)
        self.geometry = PyBulletWorld(QuadrotorParams().hull_radius)
        self.geometry.load(self.world)
        self.period = float(np.max(1.0 / self.layout.rate_hz))
        self._rng = np.random.default_rng(seed)
        self._cos = np.empty(self.sonars.num_rays)
        self.t = 0.0

    def reset(self, seed: int | None = None) -> None:
        """Forget the readings, restart the clock and reseed the noise."""
        self.sonars.reset()
        self._rng = np.random.default_rng(seed)
        self.t = 0.0

    def read(self, position: Sequence[float], attitude: Sequence[float] = (0.0, 0.0, 0.0)) -> SensorFrame:
        """One frame with the vehicle at ``position`` (m, world) and ``(roll, pitch, yaw)`` (rad).

        Raises
        ------
        ValueError
            ``position`` or ``attitude`` is not 3 finite numbers.
        """
        pos = np.asarray(position, dtype=np.float64)
        att = np.asarray(attitude, dtype=np.float64)
        for name, v in (("position", pos), ("attitude", att)):
            if v.shape != (3,) or not np.all(np.isfinite(v)):
                raise ValueError(f"{name}: must be 3 finite numbers, got {v.tolist()}")
        s = self.sonars
        starts, ends = s.rays_world(pos, rotation(*att.tolist()))
        fraction, normal = self.geometry.cast(starts, ends, normals=s.needs_incidence)
        cos_inc = None
        if normal is not None:
            _kernels.incidence_cosines(starts, ends, normal, self._cos)
            cos_inc = self._cos
        self.t += self.period
        due = np.ones(s.n, dtype=bool)
        s.update(self.t, due, fraction, self._rng, cos_inc)
        return SensorFrame(
            t=self.t,
            sonar_range=s.range,
            sonar_status=s.status,
            altitude=math.nan,
            attitude=self.imu.read(att, self._rng),
            velocity=np.full(3, math.nan),
            layout=self.layout,
        )

    def close(self) -> None:
        """Disconnect PyBullet; harmless twice."""
        if self.geometry is not None:
            self.geometry.close()
            self.geometry = None  # type: ignore[assignment]
