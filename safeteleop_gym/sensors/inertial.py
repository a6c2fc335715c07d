"""Altimeter, IMU attitude and optical-flow velocity models.

* :class:`Altimeter` — a range finder along body -z. With ``d`` the distance to the first hit
  along ``-R e_z`` it reports the height ``h = d R_zz`` (``R_zz = cos`` of the tilt), the
  tilt compensation autopilots apply, so that over flat ground ``h`` is the height whatever the
  attitude (the paper's eq. 3 compares it with a particle's z). Gaussian noise, ``min_range``
  clamp, no reading (NaN) beyond ``max_range`` or on a dropout, held between readings at
  ``rate_hz``.
* :class:`AttitudeSensor` — the IMU's roll, pitch, yaw plus independent Gaussian noise per axis,
  yaw wrapped to [-pi, pi). The paper assumes the attitude known (Sec. II-A); small noise keeps
  shields honest.
* :class:`FlowSensor` — an optical-flow velocity (the Crazyflie Flow deck): world velocity plus
  Gaussian noise, NaN higher than ``max_height`` above the floor, where the flow loses the ground.
"""

from __future__ import annotations

import math

import numpy as np

from safeteleop_gym.sensors.presets import AltimeterConfig, FlowConfig

_EPS_T = 1e-9


class Altimeter:
    """A tilt-compensated down range finder; see the module docstring.

    Attributes
    ----------
    altitude : float
        The held reading, m (NaN: none).
    """

    def __init__(self, config: AltimeterConfig) -> None:
        self.config = config
        self.position = np.asarray(config.position, dtype=np.float64)
        self.direction = np.array([0.0, 0.0, -1.0])
        """Body-frame direction of the ray (down)."""
        self._period = 1.0 / config.rate_hz
        self.altitude = math.nan
        self._next = 0.0

    def reset(self) -> None:
        """Forget the reading and make the altimeter due at t = 0."""
        self.altitude = math.nan
        self._next = 0.0

    def due(self, t: float) -> bool:
        """Whether a new reading is taken in the frame at ``t`` (s)."""
        return self._next <= t + _EPS_T

    def ray_world(self, position: np.ndarray, rotation: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Start and end (3,) of the ray in the world frame: ``p + R o`` to ``... - max_range R e_z``."""
        start = position + rotation @ self.position
        return start, start - self.config.max_range * rotation[:, 2]

    def update(self, t: float, hit_distance: float, cos_tilt: float, rng: np.random.Generator) -> None:
        """Take a reading from the ray's hit distance (m, inf for none) and ``R_zz``."""
        c = self.config
        noise = c.noise_std * rng.standard_normal()
        lost = c.dropout > 0 and rng.random() < c.dropout
        if lost or not math.isfinite(hit_distance):
            self.altitude = math.nan
        else:
            d = min(max(hit_distance + noise, c.min_range), c.max_range)
            self.altitude = d * cos_tilt
        self._next = max(self._next + self._period, t)


class AttitudeSensor:
    """IMU attitude: truth plus Gaussian noise ``std`` (3,) rad per axis, yaw wrapped."""

    def __init__(self, std: np.ndarray) -> None:
        self.std = np.asarray(std, dtype=np.float64).reshape(3)
        self._noisy = bool(np.any(self.std > 0))

    def read(self, attitude: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Roll, pitch, yaw (3,) rad as the IMU reports them."""
        out = np.array(attitude, dtype=np.float64)
        if self._noisy:
            out += self.std * rng.standard_normal(3)
        out[2] = (out[2] + math.pi) % (2.0 * math.pi) - math.pi
        return out


class FlowSensor:
    """Optical-flow velocity: world velocity plus noise; NaN above ``max_height``."""

    def __init__(self, config: FlowConfig) -> None:
        self.config = config

    def read(self, velocity: np.ndarray, height: float, rng: np.random.Generator) -> np.ndarray:
        """Velocity estimate (3,) m/s, world frame, from the truth and the height above the floor (m)."""
        noise = self.config.noise_std * rng.standard_normal(3)
        if not height <= self.config.max_height:
            return np.full(3, np.nan)
        return np.asarray(velocity, dtype=np.float64) + noise
