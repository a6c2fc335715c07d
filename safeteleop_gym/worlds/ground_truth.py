"""Ground truth of a world: occupancy grids at any resolution and exact clearance.

Every obstacle is a vertical prism: a box yawed about z is a rectangle in xy times an interval in
z, a cylinder a disk times an interval, and the ground the half-space below the floor
(``bounds_min[2]``). So each test splits into an exact 2D test in xy and an interval test in z.

Cell rule
---------
A cell (a closed cube of edge ``resolution``) is occupied iff its intersection with an obstacle
or with the ground has positive volume, decided with a tolerance of ``EPS`` m: a cell that only
touches a face (e.g. a wall face lying on a cell boundary) stays free. For a yawed box the xy test
is the separating-axis theorem on the four edge normals of the two rectangles; for a cylinder
the distance from the disk centre to the cell's square is below the radius.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from safeteleop_gym import memory_budget
from safeteleop_gym.errors import ConfigError
from safeteleop_gym.occupancy_grid import OccupancyGrid

if TYPE_CHECKING:
    from safeteleop_gym.worlds.world import World

EPS = 1e-9
"""Overlap (m) below which a cell and an obstacle are taken to touch rather than intersect."""


def _as_points(points: np.ndarray) -> tuple[np.ndarray, tuple[int, ...]]:
    try:
        p = np.asarray(points, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise ValueError(f"points: expected an array of shape (..., 3) of numbers ({e})") from None
    if p.ndim == 0 or p.shape[-1] != 3:
        raise ValueError(f"points: expected shape (..., 3), got {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ValueError("points: must be finite (found NaN or inf)")
    return np.ascontiguousarray(p.reshape(-1, 3)), p.shape[:-1]


def distance(world: World, points: np.ndarray) -> np.ndarray:
    """Exact Euclidean distance from points to the nearest obstacle surface or the floor.

    Parameters
    ----------
    world : World
        A concrete world (a procedural template measures its fixed obstacles only).
    points : array_like, shape (..., 3)
        World-frame points, m; finite.

    Returns
    -------
    ndarray, shape (...)
        Distance in m; 0 for points inside (or on) an obstacle or at/below the floor.
        Faces of the bounds other than the floor are not obstacles.
    """
    from safeteleop_gym.worlds import _kernels

    p, lead = _as_points(points)
    boxes, cylinders = world.packed
    return _kernels.distance(p, boxes, cylinders, world.floor_z).reshape(lead)


def _grid_spec(
    world: World, resolution: float, origin: np.ndarray | None, shape: tuple[int, int, int] | None
) -> tuple[float, np.ndarray, tuple[int, int, int]]:
    try:
        res = float(resolution)
    except (TypeError, ValueError):
        raise ValueError(f"resolution: must be a positive number of metres, got {resolution!r}") from None
    if not (np.isfinite(res) and res > 0):
        raise ValueError(f"resolution: must be a positive number of metres, got {resolution!r}")
    if origin is None:
        o = world.bounds_min - np.array([0.0, 0.0, res])  # one layer of ground cells below the floor
    else:
        o = np.asarray(origin, dtype=np.float64)
        if o.shape != (3,) or not np.all(np.isfinite(o)):
            raise ValueError(f"origin: must be 3 finite numbers, got {origin!r}")
    if shape is None:
        n = np.ceil((world.bounds_max - o) / res - 1e-9)
        _check_cells(math.prod(max(float(x), 1.0) for x in n), res, world.bounds_max - o)
        n = n.astype(np.int64)
        if np.any(n <= 0):
            raise ValueError(
                f"origin: {o.tolist()} leaves no cell below bounds.max {world.bounds_max.tolist()}"
            )
        dims = (int(n[0]), int(n[1]), int(n[2]))
    else:
        s = np.asarray(shape)
        if s.shape != (3,) or s.dtype.kind not in "iu" or np.any(s <= 0):
            raise ValueError(f"shape: must be 3 positive integers, got {shape!r}")
        dims = (int(s[0]), int(s[1]), int(s[2]))
        _check_cells(float(dims[0]) * dims[1] * dims[2], res, res * np.array(dims, dtype=np.float64))
    return res, o, dims


MAX_GRID_CELLS = 1 << 27
"""Most cells of one ground-truth grid (134 million, about 0.5 GB with its temporaries and some
seconds to build): 10 cm cells over FastSLAM's default 64 x 64 x 16 m map fit, 1 cm cells over a
room do not."""
_BYTES_PER_CELL = 4  # the bool grid, one window temporary, the oracle's int8 classes


def _check_cells(cells: float, res: float, extent: np.ndarray) -> None:
    """Refuse a grid too large to hold or build, naming the finest resolution that fits."""
    volume = float(np.prod(np.maximum(extent, 0.0)))
    finest = (volume / MAX_GRID_CELLS) ** (1 / 3)
    if not cells <= MAX_GRID_CELLS:
        raise ConfigError(
            f"resolution: {res:g} m cells over {' x '.join(f'{e:g}' for e in extent)} m make "
            f"{cells:.3g} cells, more than the {MAX_GRID_CELLS} a grid may hold; use cells of at "
            f"least {finest:.2g} m"
        )
    memory_budget.check(
        "resolution", cells * _BYTES_PER_CELL, f"a grid of {cells:.3g} cells", "use coarser cells"
    )


def occupancy_grid(
    world: World,
    resolution: float,
    *,
    origin: np.ndarray | None = None,
    shape: tuple[int, int, int] | None = None,
) -> OccupancyGrid:
    """Ground-truth occupancy of ``world`` on a regular grid (see the module's cell rule).

    Parameters
    ----------
    world : World
        A concrete world (a procedural template shows its fixed obstacles only).
    resolution : float
        Cell edge, m.
    origin : array_like (3,), optional
        World coordinates of the min corner of cell (0, 0, 0). Default: ``bounds_min`` lowered by
        one cell, so that layer ``z = 0`` is the ground below the floor.
    shape : 3 ints, optional
        Cells along x, y, z. Default: enough to cover from ``origin`` to ``bounds_max``.

    Returns
    -------
    OccupancyGrid
        ``data`` is bool (nx, ny, nz), True where occupied.
    """
    res, o, dims = _grid_spec(world, resolution, origin, shape)
    data = np.zeros(dims, dtype=bool)
    h = 0.5 * res

    # The ground: every cell reaching below the floor by more than EPS.
    z_lo = o[2] + res * np.arange(dims[2])
    data[:, :, z_lo < world.floor_z - EPS] = True

    boxes, cylinders = world.packed
    for cx, cy, cz, ex, ey, ez, c, s in boxes:
        ac, as_ = abs(c), abs(s)
        rx = ac * ex + as_ * ey  # half-widths of the yawed footprint's bounding box
        ry = as_ * ex + ac * ey
        win = _window(o, res, dims, (cx, cy, cz), (rx, ry, ez))
        if win is None:
            continue
        cells, dx, dy, dz = win
        # Separating axes of two rectangles: the cell's x and y, the box's u and v.
        xy = (
            (np.abs(dx) < h + rx - EPS)
            & (np.abs(dy) < h + ry - EPS)
            & (np.abs(c * dx + s * dy) < ex + h * (ac + as_) - EPS)
            & (np.abs(-s * dx + c * dy) < ey + h * (as_ + ac) - EPS)
        )
        data[cells] |= xy[:, :, None] & (np.abs(dz) < h + ez - EPS)
    for cx, cy, cz, r, hh in cylinders:
        win = _window(o, res, dims, (cx, cy, cz), (r, r, hh))
        if win is None:
            continue
        cells, dx, dy, dz = win
        # Distance from the disk centre to the cell's square below the radius.
        xy = np.hypot(np.maximum(np.abs(dx) - h, 0.0), np.maximum(np.abs(dy) - h, 0.0)) < r - EPS
        data[cells] |= xy[:, :, None] & (np.abs(dz) < h + hh - EPS)
    return OccupancyGrid(data=data, origin=o, resolution=res)


def _window(o: np.ndarray, res: float, dims: tuple[int, int, int], center, half):
    """The block of cells that may overlap the axis-aligned box ``center +- half``.

    Returns ``(slices, dx, dy, dz)`` with the cell centres relative to ``center`` shaped
    (ni, 1), (1, nj), (nk,), or None when the block is empty.
    """
    sl, rel = [], []
    for a in range(3):
        i0 = max(int(np.floor((center[a] - half[a] - o[a]) / res)) - 1, 0)
        i1 = min(int(np.ceil((center[a] + half[a] - o[a]) / res)) + 1, dims[a])
        if i0 >= i1:
            return None
        sl.append(slice(i0, i1))
        rel.append(o[a] + res * (np.arange(i0, i1) + 0.5) - center[a])
    return tuple(sl), rel[0][:, None], rel[1][None, :], rel[2]
