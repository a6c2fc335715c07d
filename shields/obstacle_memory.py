"""Short-term obstacle memory: a cell seen occupied stays an obstacle until a sonar looks at it again.

FastSLAM's inverse sensor model frees a cell as soon as a ray crosses it without an echo. For a
cell that holds a thin pillar, a door jamb or the edge of a beam, most of the cell is empty, and
the edge rays of the cones cross that empty part exactly when the obstacle sits between the
cones, beside the vehicle: the map forgets the pillar while the vehicle creeps past it, and the
shield lets the pilot into it.

The hull carves free space too: a cell the vehicle's hull has been in held nothing then, and
stays free in the block's view until an echo marks it (:meth:`ObstacleMemory.carve`); so the cells
beside the hull at take-off, which no cone can see, do not hold the vehicle forever.

The memory is kept per particle, as the maps are: each particle remembers what its own map showed
occupied while it was the estimate (eq. 5), and resampling copies memories with the maps
(:meth:`ObstacleMemory.resample`). One memory for the whole filter would union the occupied cells
of every particle that was ever best: each map attributes an echo to its own cell, and each switch
of the best particle would add that particle's choices to the others'.

A particle's memory keeps every cell its map has shown occupied, and forgets it only
on evidence about the cell itself: a sonar reading whose cone holds the cell's centre and reaches
beyond it (an echo farther than the centre plus ``echo_margin``, or no echo within range). A cone
that passes beside the centre says nothing of the part of the cell it did not see, so it does not
clear it; the cell's centre stands for the cell, as the occupancy of a grid cell always does.
``core`` < 1 narrows the clearing part of each cone to its inner angle (a lobe is weakest at its
edge, where the simulated cone's rays let a 0.2 m pillar slip between them); measured at 0.5, it
kept the phantom cells that oblique walls leave ahead and stalled a flight along a wall 1.2 m off,
so the default is the whole cone.
``no_echo_core`` < 1 narrows it further for no-echo readings alone: a surface met near a cone's
rim is met obliquely and reflects the pulse away (specular loss), so "no echo" there says
nothing of the remembered cell; an echo farther than the cell does.
Beyond ``detection_range`` a reading clears nothing: a cone sampled by rays a few degrees apart lets
a thin pillar slip between them there, so "no echo" says nothing of the pillar's cell.
A cell that has stayed out of the window the block reads (the visibility bound) for
``horizon`` seconds is forgotten too: it does not matter now, and if the vehicle returns, the
map and the sonars speak for it again.
"""

from __future__ import annotations

import math

import numpy as np

from safeteleop_gym.geometry import rotation
from safeteleop_gym.occupancy_grid import FREE, OCCUPIED, UNKNOWN, OccupancyGrid
from safeteleop_gym.sensor_frame import SensorFrame, SonarStatus
from shields import _memory_kernels

# Plain ints: numpy compares an array with an IntEnum member several times slower.
_NO_ECHO, _INVALID = int(SonarStatus.NO_ECHO), int(SonarStatus.INVALID)

DEFAULT_CORE = 1.0
"""Share of a cone's half-angle within which a reading clears a remembered cell: the whole cone."""

DEFAULT_HORIZON = 60.0
"""s: how long a remembered cell may stay out of the block's window before it is forgotten."""


class ObstacleMemory:
    """Cells seen occupied, kept until a cone holding their centre sees past them (module docstring).

    Parameters
    ----------
    layout : SensorLayout
        The sonars (directions, mounting offsets, fields of view, ranges).
    shape : 3 ints
        Cells of the whole map.
    echo_margin : float
        m: an echo clears only cells whose centre lies this much nearer than it.
    horizon : float
        s: see the module docstring.
    core : float
        Share of each cone's half-angle whose readings clear (1: the whole cone).
    detection_range : float
        m: a reading clears only cells whose centre lies nearer the sonar than this (inf: any).
    no_echo_core : float
        Share of each cone's half-angle whose no-echo readings clear (at most ``core``; 1: the
        whole cone).
    particles : int
        Particles of the filter (one memory each).
    """

    def __init__(
        self,
        layout,
        shape,
        echo_margin: float = 0.05,
        horizon: float = DEFAULT_HORIZON,
        core: float = DEFAULT_CORE,
        detection_range: float = math.inf,
        particles: int = 1,
        no_echo_core: float = DEFAULT_CORE,
    ) -> None:
        if not (isinstance(core, (int, float)) and 0 < core <= 1):
            raise ValueError(f"memory_core: must be in (0, 1], got {core!r}")
        if not (isinstance(no_echo_core, (int, float)) and 0 <= no_echo_core <= 1):
            raise ValueError(f"memory_no_echo_core: must be in [0, 1], got {no_echo_core!r}")
        if not (isinstance(horizon, (int, float)) and math.isfinite(horizon) and horizon >= 0):
            raise ValueError(f"memory_horizon: must be a number of seconds >= 0, got {horizon!r}")
        if not (isinstance(detection_range, (int, float)) and detection_range > 0):
            raise ValueError(f"detection_range: must be a positive number of metres, got {detection_range!r}")
        self.detection_range = float(detection_range)
        self.horizon = float(horizon)
        self.echo_margin = float(echo_margin)
        self._dirs = np.asarray(layout.directions, dtype=np.float64)
        self._offs = np.asarray(layout.positions, dtype=np.float64)
        half = 0.5 * np.asarray(layout.fov, dtype=np.float64)
        self._cos_half = np.cos(core * half)
        self._cos_half_no_echo = np.cos(min(core, no_echo_core) * half)
        self._narrow_no_echo = no_echo_core < core
        self._max_range = np.asarray(layout.max_range, dtype=np.float64)
        cells = tuple(int(n) for n in shape)
        self.kept_by_particle = np.zeros((int(particles), *cells), dtype=bool)
        """Per particle, the cells it remembers occupied."""
        self.particle = 0
        """Whose memory :meth:`apply` reads and writes (the filter's best particle)."""
        self.carved = np.zeros(cells, dtype=bool)
        """Cells the hull has been in: nothing stands there that no sonar has marked since."""
        self.last_by_particle = np.zeros(self.kept_by_particle.shape, dtype=np.float32)
        # Per z column: how many cells a particle keeps, and whether the hull carved any. The
        # kernel passes a column with neither by looking only for occupied cells in the window.
        self._kept_column = np.zeros(self.kept_by_particle.shape[:3], dtype=np.int32)
        self._carved_column = np.zeros(cells[:2], dtype=bool)
        self.cleared = 0
        """Remembered cells a reading has cleared since the last reset (a diagnostic)."""
        self.last_look = _NO_LOOK
        """The readings of the last :meth:`apply` that see past something (origins, axes, free
        ranges, cosines of the half-angles), as its clearing rule used them."""

    @property
    def kept(self) -> np.ndarray:
        """The cells :attr:`particle` remembers occupied (a view)."""
        return self.kept_by_particle[self.particle]

    def reset(self) -> None:
        """Forget every cell."""
        self.kept_by_particle.fill(False)
        self.carved.fill(False)
        self._kept_column.fill(0)
        self._carved_column.fill(False)
        self.particle = 0
        self.cleared = 0

    def resample(self, source) -> None:
        """Memories follow resampling: particle ``i`` takes the memory of ``source[i]``
        (:attr:`shields.fastslam.FastSLAM.resample_source`)."""
        src = np.asarray(source, dtype=np.int64)
        if src.shape != (len(self.kept_by_particle),):
            raise ValueError(
                f"source: must hold {len(self.kept_by_particle)} particle indices, got {src.shape}"
            )
        moved = np.flatnonzero(src != np.arange(len(src)))
        # Survivors keep their own slot (resample_assignment), so copying in any order is safe.
        self.kept_by_particle[moved] = self.kept_by_particle[src[moved]]
        self.last_by_particle[moved] = self.last_by_particle[src[moved]]
        self._kept_column[moved] = self._kept_column[src[moved]]

    def _look(self, frame: SensorFrame, position: np.ndarray):
        """Sonar origins, boresights and free ranges of the readings that see past something."""
        # Checked on Python floats: a numpy reduction per check costs more than the rest here.
        attitude = frame.attitude.tolist()
        if not all(map(math.isfinite, attitude)):
            return None
        st = frame.sonar_status
        z = np.where(st == _NO_ECHO, self._max_range, frame.sonar_range)
        use = (st != _INVALID) & np.isfinite(z)  # VALID or NO_ECHO, with a range
        if not use.any():
            return None
        r_t = rotation(*attitude).T
        origins = position + self._offs[use] @ r_t
        free_to = np.minimum(z[use] - self.echo_margin, self.detection_range)
        cos_half = self._cos_half
        if self._narrow_no_echo:
            cos_half = np.where(st == _NO_ECHO, self._cos_half_no_echo, cos_half)
        return origins, self._dirs[use] @ r_t, free_to, cos_half[use]

    def carve(self, map_origin, resolution: float, position, radius: float) -> None:
        """Mark the cells the hull (a ball of ``radius`` m about ``position``, map frame) overlaps."""
        _memory_kernels.carve(
            self.carved,
            self._carved_column,
            np.asarray(position, dtype=np.float64),
            np.asarray(map_origin, dtype=np.float64),
            float(resolution),
            float(radius),
        )

    def remember(self, grid: OccupancyGrid, map_origin, cells, t: float) -> None:
        """Keep the window cells ``cells`` (N, 3 indices into ``grid``, a window :meth:`apply` returned)
        as if the map had shown them occupied at ``t``, and write them OCCUPIED into ``grid``."""
        cells = np.asarray(cells, dtype=np.int64).reshape(-1, 3)
        corner = grid.origin - np.asarray(map_origin, dtype=np.float64)
        lo = np.rint(corner / grid.resolution).astype(np.int64)
        m = cells + lo
        ok = np.all((m >= 0) & (m < np.array(self.carved.shape)), axis=1)
        cells, m = cells[ok], m[ok]
        p = self.particle
        kept = self.kept_by_particle[p]
        new = ~kept[m[:, 0], m[:, 1], m[:, 2]]
        kept[m[:, 0], m[:, 1], m[:, 2]] = True
        self.last_by_particle[p][m[:, 0], m[:, 1], m[:, 2]] = t
        np.add.at(self._kept_column[p], (m[new, 0], m[new, 1]), 1)
        grid.data[cells[:, 0], cells[:, 1], cells[:, 2]] = OCCUPIED

    def apply(self, grid: OccupancyGrid, map_origin, frame: SensorFrame, position) -> OccupancyGrid:
        """Update from the window ``grid`` (part of the map whose cell (0, 0, 0) has its min corner at
        ``map_origin``) and the readings of ``frame`` taken at ``position`` (map frame); return the
        window with the remembered cells occupied."""
        origin = grid.origin  # float64 (3,): OccupancyGrid makes it so
        lo = np.rint((origin - np.asarray(map_origin)) / grid.resolution).astype(np.int64)
        look = self._look(frame, np.asarray(position, dtype=np.float64))
        if look is None:
            look = _NO_LOOK
        self.last_look = look
        data = grid.data.copy()
        p = self.particle
        self.cleared += _memory_kernels.apply(
            data,
            self.kept_by_particle[p],
            self.last_by_particle[p],
            self.carved,
            self._kept_column[p],
            self._carved_column,
            lo,
            float(frame.t),
            self.horizon,
            *look,
            origin,
            grid.resolution,
        )
        return OccupancyGrid(data, origin, grid.resolution)


_NO_LOOK = (np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0), np.zeros(0))
"""What :meth:`ObstacleMemory._look` stands for when no reading sees past anything."""


def apply_reference(
    data, kept, last, carved, lo, t, horizon, origins, axes, free_to, cos_half, grid_origin, res
) -> int:
    """Plain-numpy twin of :func:`shields._memory_kernels.apply` (in place; returns the cells cleared).

    Per map cell of the window: a kept cell out of view for more than ``horizon`` s is dropped; a
    kept cell whose centre lies inside a cone (``axes . w >= cos_half |w|``) nearer than that
    cone's ``free_to`` is cleared; a cell occupied in ``data`` is kept; kept cells get ``last = t``
    and are written OCCUPIED into ``data``; an unknown cell the hull has ``carved`` is written FREE.
    """
    shape = np.array(kept.shape)
    a = np.maximum(lo, 0)
    b = np.minimum(lo + np.array(data.shape), shape)
    if np.any(a >= b):
        return 0
    cells = tuple(slice(int(x), int(y)) for x, y in zip(a, b, strict=True))
    inner = tuple(slice(int(x - o), int(y - o)) for x, y, o in zip(a, b, lo, strict=True))
    keep = kept[cells] & ~((t - last[cells].astype(np.float64)) > horizon)
    idx = np.argwhere(keep)
    cleared = 0
    if len(idx) and len(origins):
        c = grid_origin + (idx + (a - lo) + 0.5) * res  # (M, 3)
        w = c[:, None, :] - origins[None, :, :]  # (M, S, 3)
        dist = np.sqrt(w[..., 0] * w[..., 0] + w[..., 1] * w[..., 1] + w[..., 2] * w[..., 2])
        dot = w[..., 0] * axes[:, 0] + w[..., 1] * axes[:, 1] + w[..., 2] * axes[:, 2]
        clear = np.any((dot >= cos_half * dist) & (dist < free_to), axis=1)
        gone = idx[clear]
        keep[gone[:, 0], gone[:, 1], gone[:, 2]] = False
        cleared = int(clear.sum())
    window = data[inner]
    occupied = window == OCCUPIED
    window[(window == UNKNOWN) & carved[cells]] = FREE
    keep |= occupied
    kept[cells] = keep
    last[cells][keep] = t
    window[keep] = OCCUPIED
    return cleared


def carve_reference(carved, position, map_origin, resolution: float, radius: float) -> None:
    """Plain-numpy twin of :func:`shields._memory_kernels.carve` (in place): every cell of ``carved``
    (the whole map, cell (0, 0, 0) with its min corner at ``map_origin``) whose box lies nearer than
    ``radius`` to ``position`` (the nearest point of the box, squared distance ``< radius**2``)."""
    p = np.asarray(position, dtype=np.float64) - np.asarray(map_origin, dtype=np.float64)
    lo = np.maximum(np.floor((p - radius) / resolution).astype(np.int64), 0)
    hi = np.minimum(np.floor((p + radius) / resolution).astype(np.int64) + 1, carved.shape)
    if np.any(lo >= hi):
        return
    axes = [np.arange(a, b) for a, b in zip(lo, hi, strict=True)]
    idx = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    near = np.clip(p, idx * resolution, (idx + 1) * resolution) - p
    near2 = near * near
    idx = idx[(near2[:, 0] + near2[:, 2]) + near2[:, 1] < radius * radius]
    carved[idx[:, 0], idx[:, 1], idx[:, 2]] = True
