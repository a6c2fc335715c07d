"""The paper's FastSLAM (section II.A): a particle filter over 3D position with one occupancy
grid per particle, attitude taken from the IMU.

One :meth:`FastSLAM.update` is, for every particle ``n``:

1. predict ``x_t^[n]`` from ``x_{t-1}^[n]`` by the motion model (command-driven, or the random walk
   of eq. 7-8);
2. weight it by the likelihood of the frame given its map ``m^[n]`` (eq. 2 per sonar, eq. 3 for
   the altimeter, eq. 4 their product; in log space);
3. update its map with the inverse sonar model;

then pick the best particle (eq. 5) and resample (low variance) when ``N_eff < threshold * N``.
The work runs in one numba kernel (:func:`._kernels.filter_step`).

Measurement semantics (decided here, the paper leaves them open):

- Sonar likelihood (eq. 2) and unknown cells. Along the rays of a cone (from the sonar: the
  particle position plus the rotated mounting offset), within ``max_range``, the map allows an
  echo anywhere from the nearest cell *not known free* (``near``) to the nearest *known-occupied*
  cell (``far``, ``max_range`` if none): an unknown cell may hold the surface, a free cell may not,
  an occupied one must echo. A reading ``z`` (``max_range`` for ``NO_ECHO``) scores a Gaussian of
  width ``sigma_dist`` on its distance to ``[near, far]``. On a fully known map ``near = far`` is
  the distance to the first occupied cell and this is eq. 2 as written. Why not treat unknown as
  free (expected distance ``max_range`` until something is mapped)? Then every echo from unexplored
  space punishes the particles that have not mapped it, and weights measure how much a particle has
  mapped rather than how well it is placed; treating unknown as occupied punishes the opposite. The
  interval does neither.
- Inverse sensor model (the map update). An echo frees the cells its rays leave before
  ``z - echo_margin`` and offers, per ray, the cell holding the point just beyond ``z`` as the
  surface; the echo is attributed to the candidates with the largest log-odds (ties: the most
  central ring of rays), which share one hit. A wide cone's arc thereby stops marking free cells
  beside pillars and in front of walls met obliquely. ``NO_ECHO`` frees the cone to ``max_range``.
  Each cell changes at most once per reading. See :func:`._kernels.observe_particle`.
- The altimeter compares the altitude with the particle's height above the ground plane
  ``z = ground_z`` (a flat floor), not with its map: each particle's map is built from its own
  heights, so only the plane pins z absolutely, which is what the paper uses the altimeter for.
  ``ground_z`` is a parameter; by default it is set at the first altitude reading as the best
  particle's z minus that altitude (that first reading adds no weight).
- Readings that carry no evidence are skipped, never written: ``INVALID`` statuses; ``VALID`` with a
  NaN, infinite, negative or beyond-``max_range`` range; every sonar of a frame whose attitude is not
  finite; an altitude that is NaN or negative. ``NO_ECHO`` clears the cone up to ``max_range``.
"""

from __future__ import annotations

import math

import numpy as np

from safeteleop_gym import memory_budget
from safeteleop_gym.errors import ActionError, ConfigError
from safeteleop_gym.geometry import rotation
from safeteleop_gym.occupancy_grid import OccupancyGrid
from safeteleop_gym.sensor_frame import SensorFrame, SensorLayout
from shields.fastslam import _kernels as K
from shields.fastslam.cone import layout_rays
from shields.fastslam.config import CLEARING_RULES, FastSLAMParams
from shields.fastslam.echo_history import EchoHistory
from shields.fastslam.tile_map import TileMap

_MAX_TABLE_BYTES = 1 << 30


class FastSLAM:
    """3D occupancy-grid FastSLAM over sonar frames (Mendes & Ventura, section II.A).

    Parameters
    ----------
    layout : SensorLayout
        The sonar geometry of the frames this filter will see.
    num_particles : int
        Particles ``N`` (paper: 10).
    resolution : float
        Cell edge, m (paper: 1). Cell faces lie on multiples of ``resolution`` in the frame of the
        reset pose, so with the true start pose the map's cells coincide with
        ``World.occupancy_grid(resolution)``'s.
    seed : int, numpy.random.Generator or None
        Source of every random draw (motion noise, resampling offset).
    measurement_update : bool
        False: no weighting and no resampling; particles follow the motion model and map what they
        see. This is dead reckoning with the same motion model (``pose()`` is particle 0).
    motion_model : {"command", "random-walk"}
        See :class:`~shields.fastslam.config.FastSLAMParams`.
    **params
        Any other field of :class:`~shields.fastslam.config.FastSLAMParams` (``sigma_dist``,
        ``sigma_alt``, ``velocity_time_constant``, ``log_odds_hit``, ``map_size``, ...).

    Raises
    ------
    ConfigError
        A parameter is unknown or out of range; the message starts with its name.

    Notes
    -----
    Random draws per update, in order: ``rng.standard_normal((N, 6))`` (motion noise: position
    then velocity columns) and ``rng.random()`` (the resampling offset, scaled to ``[0, 1/N)``).

    Examples
    --------
    >>> slam = FastSLAM(layout, num_particles=10, resolution=1.0, seed=0)   # doctest: +SKIP
    >>> slam.reset(position=(0, 0, 1.5))                                     # doctest: +SKIP
    >>> slam.update(frame, control=(1.0, 0.0, 0.0, 0.0), dt=0.05)           # doctest: +SKIP
    >>> slam.pose(), slam.map_classes(window=(slam.pose(), 3.0)).data.shape  # doctest: +SKIP
    """

    def __init__(
        self,
        layout: SensorLayout,
        num_particles: int = 10,
        resolution: float = 1.0,
        seed: int | np.random.Generator | None = None,
        measurement_update: bool = True,
        motion_model: str = "command",
        **params,
    ) -> None:
        if not isinstance(layout, SensorLayout):
            raise ConfigError(f"layout: must be a SensorLayout, got {type(layout).__name__}")
        if (
            isinstance(num_particles, bool)
            or not isinstance(num_particles, (int, np.integer))
            or num_particles < 1
        ):
            raise ConfigError(f"num_particles: must be an integer >= 1, got {num_particles!r}")
        if isinstance(resolution, bool) or not isinstance(resolution, (int, float, np.floating, np.integer)):
            raise ConfigError(f"resolution: must be a positive number of metres, got {resolution!r}")
        resolution = float(resolution)
        if not (math.isfinite(resolution) and resolution > 0):
            raise ConfigError(f"resolution: must be a positive number of metres, got {resolution!r}")
        self.params = FastSLAMParams.from_kwargs(motion_model=motion_model, **params)
        self.layout = layout
        self.num_particles = int(num_particles)
        self.resolution = resolution
        self.measurement_update = bool(measurement_update)
        self._rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)

        cells = [int(math.ceil(m / resolution / K.TILE)) * K.TILE for m in self.params.map_size]
        table_bytes = self.num_particles * (cells[0] * cells[1] * cells[2] // K.TILE_CELLS) * 4
        if table_bytes > _MAX_TABLE_BYTES:
            raise ConfigError(
                f"resolution: {resolution} m over map_size {self.params.map_size} needs "
                f"{table_bytes / 2**20:.0f} MiB of tile tables for {self.num_particles} particles; "
                "use coarser cells, a smaller map_size or fewer particles"
            )
        self._shape = np.array(cells, dtype=np.int64)

        # Sensor geometry, fixed per layout.
        self._dirs_body = layout_rays(layout, self.params.cone_rings)
        self._offs_body = np.array(layout.positions, dtype=np.float64)
        self._max_range = np.array(layout.max_range, dtype=np.float64)
        self._rate_hz = np.array(layout.rate_hz, dtype=np.float64)
        self._dirs_w = np.empty_like(self._dirs_body)
        self._offs_w = np.empty_like(self._offs_body)
        n_sonar, n_rays = self._dirs_body.shape[:2]
        reach = float(self._max_range.max()) + self.params.echo_margin + resolution
        m = K.max_cells_per_ray(reach, resolution)
        self._key_buf = np.zeros((n_sonar, n_rays, m), dtype=np.int64)
        self._t_buf = np.zeros((n_sonar, n_rays, m))
        self._count_buf = np.zeros((n_sonar, n_rays), dtype=np.int64)
        self._exit_buf = np.zeros((n_sonar, n_rays))
        self._stamp = np.zeros(1, dtype=np.int64)  # id of the last reading (int64: never wraps)
        self._seen = K.seen_table(n_rays, m)
        self._refuted = np.zeros((n_sonar, n_rays), dtype=np.bool_)
        self.echo_history = None
        """:class:`~shields.fastslam.echo_history.EchoHistory` with ``echo_consistency``; else None."""
        if self.params.echo_consistency is not None:
            self.echo_history = EchoHistory(
                layout.fov, layout.max_range, n_rays, self.params.echo_consistency, resolution
            )
        # Free tile slots one particle's update may need at most (every tile its rays cross).
        self._per_particle_tiles = n_sonar * n_rays * K.max_tiles_per_ray(reach, resolution)

        p = self.params
        fp = np.zeros(K.FP_SIZE)
        fp[K.FP_RES] = resolution
        fp[K.FP_HIT] = p.log_odds_hit
        fp[K.FP_MISS] = p.log_odds_miss
        fp[K.FP_LO] = p.log_odds_min
        fp[K.FP_HI] = p.log_odds_max
        fp[K.FP_SIGMA_DIST] = p.sigma_dist
        fp[K.FP_SIGMA_ALT] = p.sigma_alt
        fp[K.FP_TAU] = p.tau
        fp[K.FP_VEL_NOISE : K.FP_VEL_NOISE + 3] = p.velocity_noise
        fp[K.FP_POS_NOISE : K.FP_POS_NOISE + 3] = p.position_noise
        fp[K.FP_RW_SIGMA : K.FP_RW_SIGMA + 3] = (p.sigma_x, p.sigma_y, p.sigma_z)
        fp[K.FP_RESAMPLE] = p.resample_threshold
        fp[K.FP_GROUND_Z] = np.nan
        fp[K.FP_ECHO_MARGIN] = p.echo_margin
        fp[K.FP_CLEAR_COVERED] = float(CLEARING_RULES.index(p.clear_occupied))
        fp[K.FP_COVER_HALF_ANGLE] = 0.5 * float(np.min(layout.fov)) if layout.n else 0.0
        fp[K.FP_DETECTION_RANGE] = math.inf if p.detection_range is None else p.detection_range
        fp[K.FP_NO_ECHO_RINGS] = (
            math.inf if p.no_echo_core is None else math.floor(p.no_echo_core * p.cone_rings + 1e-9)
        )
        self._fp = fp
        ip = np.zeros(K.IP_SIZE, dtype=np.int64)
        ip[K.IP_MOTION] = K.COMMAND if p.motion_model == "command" else K.RANDOM_WALK
        ip[K.IP_MEASURE] = int(self.measurement_update)
        ip[K.IP_CAPACITY] = self._per_particle_tiles
        self._ip = ip

        n = self.num_particles
        capacity = 2 * self._per_particle_tiles + 8 * n
        memory_budget.check(
            "num_particles",
            table_bytes + capacity * K.TILE_CELLS * 4,  # tables, the pool (float32 log-odds)
            f"{n} particles at {resolution:g} m",
            "use fewer particles or coarser cells",
        )
        self.maps = TileMap(n, tuple(cells), capacity=capacity)
        self._pos = np.zeros((n, 3))
        self._vel = np.zeros((n, 3))
        self._logw = np.zeros(n)
        self._loglik = np.zeros(n)
        self._best = np.zeros(1, dtype=np.int64)
        self._resampled = np.zeros(1, dtype=np.int64)
        self._source = np.arange(n, dtype=np.int64)
        self._control = np.zeros(3)
        self._ranges = np.zeros(n_sonar)
        self._codes = np.zeros(n_sonar, dtype=np.int8)
        self.reset_yaw = 0.0
        """Heading given at the last reset, rad."""
        self.resample_count = 0
        """Resampling steps since the last reset."""
        self.reset()

    # ------------------------------------------------------------------ state

    def reset(self, position=(0.0, 0.0, 0.0), yaw: float = 0.0) -> None:
        """Forget the maps; put every particle at ``position`` (m) at rest, weights equal.

        The map frame is the frame of ``position``: its axes are those of the frames' attitude and of
        the commands (the world frame), its cells centred on the reset position's cell. ``yaw`` (rad) is
        the heading at reset; each update takes the attitude from its frame (the paper trusts the IMU).
        """
        position = np.asarray(position, dtype=np.float64)
        if position.shape != (3,) or not np.all(np.isfinite(position)):
            raise ValueError(f"position: must be 3 finite numbers (m), got {position!r}")
        if not math.isfinite(float(yaw)):
            raise ValueError(f"yaw: must be a finite angle (rad), got {yaw!r}")
        res = self.resolution
        offset = np.asarray(self.params.grid_offset, dtype=np.float64)
        start = np.floor((position - offset) / res).astype(np.int64)
        self._lo = start - self._shape // 2
        self.grid_origin = self._lo * res + offset
        self._origin_list = self.grid_origin.tolist()
        self.maps.clear()
        self._pos[:] = position
        self._vel[:] = 0.0
        self._logw[:] = 0.0
        self._best[0] = 0
        self._resampled[0] = 0
        self.reset_yaw = float(yaw)
        self._fp[K.FP_GROUND_Z] = np.nan if self.params.ground_z is None else self.params.ground_z
        self.resample_count = 0
        if self.echo_history is not None:
            self.echo_history.reset()

    def update(self, frame: SensorFrame, control, dt: float) -> None:
        """Advance the filter by one control period.

        Parameters
        ----------
        frame : SensorFrame
            Readings at the end of the period (layout with as many sonars as ``layout``).
        control : array-like (4,)
            The commanded ``(vx, vy, vz, yaw_rate)`` over the period, world frame, m/s and rad/s.
        dt : float
            The period, s.
        """
        layout = frame.layout
        if layout is not self.layout and layout.n != self.layout.n:
            raise ValueError(f"frame.layout: has {layout.n} sonars, the filter was built for {self.layout.n}")
        # Checked on Python floats: a numpy reduction per check would cost more than the rest here.
        c = np.asarray(control, dtype=np.float64).tolist()
        if not (isinstance(c, list) and len(c) == 4 and all(map(math.isfinite, c))):
            raise ActionError(f"control: must be 4 finite numbers (vx, vy, vz, yaw_rate), got {control!r}")
        dt = float(dt)
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt: must be a positive number of seconds, got {dt!r}")
        control3 = self._control
        control3[0], control3[1], control3[2] = c[0], c[1], c[2]
        altitude = float(frame.altitude)
        if not (self.measurement_update and math.isfinite(altitude) and altitude >= 0):
            altitude = math.nan
        set_ground = False
        if not math.isnan(altitude) and math.isnan(self._fp[K.FP_GROUND_Z]):
            set_ground, ground_altitude, altitude = True, altitude, math.nan
        noise = self._rng.standard_normal((self.num_particles, 6))
        u0 = self._rng.random() / self.num_particles
        if self.echo_history is not None:
            self._judge_echoes(frame, dt)
        ip = self._ip
        ip[K.IP_START] = 0
        maps = self.maps
        while True:
            done = K.filter_step(
                self._pos,
                self._vel,
                self._logw,
                self._loglik,
                self._best,
                self._resampled,
                self._source,
                self._control,
                dt,
                noise,
                u0,
                maps.tables,
                maps.pool,
                self._seen,
                maps.refcount,
                maps.free_stack,
                maps.free_top,
                self.grid_origin,
                self._shape,
                self._dirs_body,
                self._offs_body,
                self._dirs_w,
                self._offs_w,
                self._max_range,
                frame.sonar_range,
                frame.sonar_status,
                frame.attitude,
                altitude,
                self._codes,
                self._ranges,
                self._fp,
                ip,
                self._key_buf,
                self._t_buf,
                self._count_buf,
                self._exit_buf,
                self._stamp,
                self._refuted,
            )
            if done >= self.num_particles:
                break
            # The pool ran short before particle `done`: grow it (doubling) and carry on from there.
            maps.grow(self._per_particle_tiles)
            ip[K.IP_START] = done
        if self._resampled[0]:
            self.resample_count += 1
        if set_ground:
            self._fp[K.FP_GROUND_Z] = self._pos[self._best[0], 2] - ground_altitude

    def _judge_echoes(self, frame: SensorFrame, dt: float) -> None:
        """Refute the rays an earlier echo's point rules out (:mod:`.echo_history`), from the best
        particle's pose moved by the control (as the motion model will move it)."""
        if not np.all(np.isfinite(frame.attitude)):
            self._refuted[:] = False
            return
        r = rotation(*frame.attitude.tolist())
        pos = self._pos[self._best[0]] + self._control * dt
        age = float(np.linalg.norm(self._control)) / self._rate_hz  # a held reading is up to a period old
        self._refuted[:] = self.echo_history.update(
            frame.sonar_range, frame.sonar_status, pos + self._offs_body @ r.T, self._dirs_body @ r.T, age
        )

    # ------------------------------------------------------------------ estimates

    @property
    def resample_source(self) -> np.ndarray | None:
        """After an update that resampled, ``src`` (N,): slot ``i`` now holds the particle (pose, map)
        that slot ``src[i]`` held before; None when the update did not resample."""
        return self._source.copy() if self._resampled[0] else None

    @property
    def best_index(self) -> int:
        """Index of the particle with the largest weight (eq. 5)."""
        return int(self._best[0])

    def pose(self) -> np.ndarray:
        """Position (3,) of the best particle, map frame, m (paper eq. 5)."""
        return self._pos[self._best[0]].copy()

    def velocity(self) -> np.ndarray:
        """Velocity (3,) of the best particle from the predict step, world frame, m/s.

        The decision block's "current velocity" (paper section II.B, Fig. 4). With the random walk
        it is the last displacement over ``dt``.
        """
        return self._vel[self._best[0]].copy()

    @property
    def particles(self) -> np.ndarray:
        """Positions (N, 3) of all particles, m (a copy)."""
        return self._pos.copy()

    @property
    def particle_velocities(self) -> np.ndarray:
        """Velocities (N, 3) of all particles, m/s (a copy)."""
        return self._vel.copy()

    @property
    def weights(self) -> np.ndarray:
        """Normalised weights (N,), summing to 1."""
        w = np.exp(self._logw - self._logw.max())
        return w / w.sum()

    def mean_velocity(self) -> np.ndarray:
        """The weighted mean (3,) of the particles' predict-step velocities, m/s: ``weights @ velocities``."""
        w = np.exp(self._logw - self._logw.max())
        w /= w.sum()  # in place: the same quotients as w / w.sum(), one array fewer
        return w @ self._vel

    @property
    def shape(self) -> tuple[int, int, int]:
        """Cells per axis of each particle's map."""
        return tuple(int(n) for n in self._shape)  # type: ignore[return-value]

    @staticmethod
    def _window_center(window) -> tuple[list[float], float]:
        """A window's centre as 3 finite Python floats and its half size (> 0), or ValueError."""
        center, half = window
        c = (
            center.tolist()
            if isinstance(center, np.ndarray)
            else np.asarray(center, dtype=np.float64).tolist()
        )
        if not (isinstance(c, list) and len(c) == 3 and all(map(math.isfinite, c))):
            raise ValueError(f"window: center must be 3 finite numbers (m), got {center!r}")
        half = float(half)
        if not (math.isfinite(half) and half > 0):
            raise ValueError(f"window: half_size_m must be a positive number, got {half!r}")
        return c, half

    def _window(self, window) -> tuple[list[int], tuple[int, int, int], np.ndarray]:
        """``(lo, shape, origin)`` of the window cube: its first cell, cells per axis, and the world
        position of its min corner (``grid_origin + lo * resolution``)."""
        c, half = self._window_center(window)
        res = self.resolution
        m = math.ceil(half / res - 1e-9)
        # numpy's floor((c - origin) / res) and origin + lo * res, on Python floats: the same IEEE
        # double operations, so bit-equal, without a numpy call per 3-vector.
        lo = [math.floor((x - o) / res) - m for x, o in zip(c, self._origin_list, strict=True)]
        corner = np.array([o + i * res for o, i in zip(self._origin_list, lo, strict=True)])
        n = 2 * m + 1
        return lo, (n, n, n), corner

    def map_classes(self, window=None, particle: int | None = None) -> OccupancyGrid:
        """Free/Unknown/Occupied classes (int8 ``FREE``/``UNKNOWN``/``OCCUPIED``) of a map (eq. 6).

        Parameters
        ----------
        window : (center (3,), half_size_m) or None
            None: the whole map. Otherwise the cube of ``2 ceil(half_size_m / resolution) + 1``
            cells per axis centred on the cell holding ``center``; cells beyond the mapped extent are
            ``UNKNOWN``. Cheap enough to call every control step.
        particle : int or None
            Whose map; None for the best particle (eq. 5).
        """
        p = self._best[0] if particle is None else self._particle(particle)
        if window is None:
            return OccupancyGrid(self.maps.classes(p), self.grid_origin, self.resolution)
        # _window's arithmetic and maps.classes in one kernel (a test holds the two equal).
        c, half = self._window_center(window)
        res = self.resolution
        maps = self.maps
        data, corner = K.window_classes(
            maps.tables, p, maps.pool, maps.tile_shape, self.grid_origin, res, c[0], c[1], c[2],
            math.ceil(half / res - 1e-9),
        )  # fmt: skip
        return OccupancyGrid.trusted(data, corner, res)

    def best_log_odds(self, window=None, particle: int | None = None) -> OccupancyGrid:
        """Like :meth:`map_classes` but with the float32 log-odds (0 = unknown)."""
        p = self._best[0] if particle is None else self._particle(particle)
        if window is None:
            return OccupancyGrid(self.maps.log_odds(p), self.grid_origin, self.resolution)
        lo, shape, corner = self._window(window)
        return OccupancyGrid(self.maps.log_odds(p, lo, shape), corner, self.resolution)

    def _particle(self, particle: int) -> int:
        p = int(particle)
        if not 0 <= p < self.num_particles:
            raise ValueError(f"particle: must be in [0, {self.num_particles}), got {particle!r}")
        return p

    def memory_bytes(self) -> int:
        """Bytes held by the maps (tables, tile pool) and the particle state."""
        buffers = (self._key_buf, self._t_buf, self._pos, self._vel)
        return self.maps.nbytes + sum(b.nbytes for b in buffers)
