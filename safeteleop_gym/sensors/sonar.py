"""Sonar cones sampled by rays, and the reading model.

A sonar reports the nearest surface inside its cone. The simulator samples each cone with a few
rays (:func:`cone_pattern`); the backend casts all of them in one batch and hands back, per ray,
where it hit (as a fraction of its length ``L = max_range``: ``d = fraction L``) and, where
specular loss is modelled, the cosine of the incidence angle. :class:`SonarArray` turns those into readings:

* nearest echo wins: ``r_i = min_k d_ik`` over the rays ``k`` of sonar ``i`` that hit and, with
  specular loss, whose incidence angle is at most ``specular_deg`` (``-u . n >= cos(specular)``,
  ``u`` the ray direction and ``n`` the surface normal: a smooth surface met too obliquely sends
  the echo away);
* ``VALID`` with ``clip(r_i + N(0, noise_std^2), min_range, max_range)`` when some ray echoed
  (an echo closer than ``min_range`` reads ``min_range``, as a sonar's blind zone does);
  ``NO_ECHO`` with ``max_range`` when none did; with probability ``dropout`` the reading is lost
  instead (``INVALID``, NaN);
* each sonar reads at its ``rate_hz``; between readings the last one is held (and its rays are
  not cast).

The per-ray arithmetic runs in numba kernels (:mod:`._kernels`, numpy twin in :mod:`._reference`);
nothing loops per ray in Python.
"""

from __future__ import annotations

import math

import numpy as np

from safeteleop_gym.sensor_frame import SensorLayout, SonarStatus
from safeteleop_gym.sensors import _kernels
from safeteleop_gym.sensors.presets import RAY_COUNTS, SensorConfig

_EPS_T = 1e-9  # s: a reading due at t is taken at a frame time t - _EPS_T or later


def cone_pattern(fov: float, rays: int) -> np.ndarray:
    """Unit ray directions sampling a cone of full angle ``fov`` (rad) about +x.

    The boresight plus rings of rays: with ``a = fov / 2``,

    ===== ===========================================================
    rays  pattern (polar angle from the boresight: number of rays)
    ===== ===========================================================
    1     0: 1
    7     0: 1, a: 6 (every 60 deg)
    13    0: 1, a/2: 6 (at 30 + 60k deg), a: 6 (at 60k deg)
    19    0: 1, a/2: 6 (at 30 + 60k deg), a: 12 (every 30 deg)
    ===== ===========================================================

    Returns
    -------
    ndarray, shape (rays, 3)
        Directions ``(cos t, sin t cos p, sin t sin p)`` for polar angle ``t`` and azimuth ``p``.
    """
    if rays not in RAY_COUNTS:
        raise ValueError(f"rays: must be one of {RAY_COUNTS}, got {rays!r}")
    if not 0 < fov < math.pi:
        raise ValueError(f"fov: must be in (0, pi) rad, got {fov!r}")
    a = 0.5 * fov
    rings: list[tuple[float, np.ndarray]] = [(0.0, np.zeros(1))]
    sixths = np.radians(60.0 * np.arange(6))
    if rays == 7:
        rings.append((a, sixths))
    elif rays == 13:
        rings += [(0.5 * a, sixths + np.radians(30.0)), (a, sixths)]
    elif rays == 19:
        rings += [(0.5 * a, sixths + np.radians(30.0)), (a, np.radians(30.0 * np.arange(12)))]
    out = [
        np.stack([np.full(p.shape, math.cos(t)), math.sin(t) * np.cos(p), math.sin(t) * np.sin(p)], axis=1)
        for t, p in rings
    ]
    return np.concatenate(out)


def frame_of(direction: np.ndarray) -> np.ndarray:
    """A rotation (3, 3) whose first column is the unit ``direction`` (maps +x onto it)."""
    x = np.asarray(direction, dtype=np.float64)
    x = x / np.linalg.norm(x)
    helper = np.array([0.0, 0.0, 1.0]) if abs(x[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    y = np.cross(helper, x)
    y /= np.linalg.norm(y)
    return np.stack([x, y, np.cross(x, y)], axis=1)


class SonarArray:
    """The rays of every sonar on a vehicle and the held readings they produce.

    Parameters
    ----------
    layout : SensorLayout
        Sonar geometry (body frame) and range limits.
    config : SensorConfig
        Noise, dropout, specular loss and rays per cone.

    Attributes
    ----------
    origins, directions : ndarray (R, 3)
        Body-frame start point (the sonar's position) and unit direction of every ray; the rays
        of sonar ``i`` are ``first_ray[i]:first_ray[i + 1]``.
    lengths : ndarray (R,)
        Ray length: the sonar's ``max_range``, m.
    ray_sonar : ndarray of int (R,)
        The sonar each ray belongs to.
    range, status : ndarray (n,)
        The held readings (m; :class:`SonarStatus` as int8), as a :class:`SensorFrame` carries them.
    needs_incidence : bool
        Whether :meth:`update` needs incidence cosines (some sonar models specular loss).
    """

    def __init__(self, layout: SensorLayout, config: SensorConfig) -> None:
        self.layout = layout
        self.n = layout.n
        dirs, origins, owner = [], [], []
        for i in range(self.n):
            pattern = (
                cone_pattern(float(layout.fov[i]), int(config.rays[i])) @ frame_of(layout.directions[i]).T
            )
            dirs.append(pattern)
            origins.append(np.broadcast_to(layout.positions[i], pattern.shape))
            owner.append(np.full(len(pattern), i))
        self.directions = np.ascontiguousarray(np.concatenate(dirs))
        self.origins = np.ascontiguousarray(np.concatenate(origins))
        self.ray_sonar = np.concatenate(owner)
        self.first_ray = np.concatenate([[0], np.cumsum(config.rays)]).astype(np.int64)
        self.lengths = np.ascontiguousarray(layout.max_range[self.ray_sonar])
        self.num_rays = len(self.ray_sonar)
        self._period = 1.0 / layout.rate_hz
        self._min = np.ascontiguousarray(layout.min_range)
        self._max = np.ascontiguousarray(layout.max_range)
        self._noise = config.noise_std
        self._dropout = config.dropout
        self._any_dropout = bool(np.any(config.dropout > 0))
        self._spec_cos = np.ascontiguousarray(config.specular_cos[self.ray_sonar])
        self.needs_incidence = bool(np.any(config.specular_cos > -1.0))
        self._no_incidence = np.ones(self.num_rays)  # >= every spec_cos of -1
        self._never_lost = np.zeros(self.n, dtype=np.bool_)
        self._nearest = np.empty(self.n)
        self.range = np.full(self.n, np.nan)
        self.status = np.full(self.n, SonarStatus.INVALID, dtype=np.int8)
        self._next = np.zeros(self.n)

    def reset(self) -> None:
        """Forget all readings (INVALID) and make every sonar due at t = 0."""
        self.range[:] = np.nan
        self.status[:] = SonarStatus.INVALID
        self._next[:] = 0.0

    def due(self, t: float) -> np.ndarray:
        """Boolean (n,): which sonars take a new reading in the frame at time ``t`` (s)."""
        return self._next <= t + _EPS_T

    @property
    def next_due(self) -> float:
        """Time (s) of the earliest next reading: :meth:`due` is all False before it."""
        return float(self._next.min()) - _EPS_T

    def rays_world(self, position: np.ndarray, rotation: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Start and end points (R, 3) of every ray in the world frame.

        ``start = p + R o``, ``end = start + L R u`` for body-frame origin ``o``, direction ``u``,
        length ``L``; ``R`` (3, 3) rotates body to world.
        """
        starts = np.empty((self.num_rays, 3))
        ends = np.empty((self.num_rays, 3))
        _kernels.ray_endpoints(
            self.origins,
            self.directions,
            self.lengths,
            np.asarray(position, dtype=np.float64),
            np.ascontiguousarray(rotation, dtype=np.float64),
            starts,
            ends,
        )
        return starts, ends

    def update(
        self,
        t: float,
        due: np.ndarray,
        fraction: np.ndarray,
        rng: np.random.Generator,
        cos_incidence: np.ndarray | None = None,
    ) -> None:
        """Take new readings for the sonars in ``due`` from the rays' hits.

        Parameters
        ----------
        t : float
            Frame time, s.
        due : ndarray of bool (n,)
            From :meth:`due`; other sonars keep their readings.
        fraction : ndarray (R,)
            Where each ray hit, as a fraction of its length; 1.0 (or more) for no hit, and for
            the rays of sonars not due.
        rng : numpy.random.Generator
            Source of the noise and dropouts (``n`` normals, and ``n`` uniforms if any sonar
            drops out, per call).
        cos_incidence : ndarray (R,), optional
            ``-u . n`` at each hit; required when :attr:`needs_incidence`.
        """
        if self.needs_incidence:
            if cos_incidence is None:
                raise ValueError("cos_incidence: required when a sonar models specular loss")
        else:
            cos_incidence = self._no_incidence
        _kernels.nearest_echo(
            fraction, self.lengths, cos_incidence, self._spec_cos, self.first_ray, self._nearest
        )
        noise = self._noise * rng.standard_normal(self.n)
        lost = rng.random(self.n) < self._dropout if self._any_dropout else self._never_lost
        _kernels.sonar_readings(
            self._nearest, noise, lost, due, self._min, self._max, self.range, self.status
        )
        self._next[due] += self._period[due]
        np.maximum(self._next, t, out=self._next)
