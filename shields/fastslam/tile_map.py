"""Per-particle 3D log-odds maps sharing copy-on-write tiles.

Each particle's map covers the same bounded box of ``shape`` cells (a multiple of the tile edge
:data:`TILE` on each axis). The box is cut into tiles of ``TILE**3`` cells; a particle holds a table of
slot numbers into one shared pool of tiles, with ``-1`` for a tile never written (all unknown, log-odds
0, no memory). Resampling copies tables and bumps reference counts; the first write into a shared tile
copies that tile (GMapping's scheme), so a resampling step never copies cells.

Memory: ``N * prod(shape) / TILE**3 * 4`` bytes of tables plus 2 KiB of log-odds per tile slot.
At 0.25 m on a 64 x 64 x 16 m box, a table is 32 KiB.
"""

from __future__ import annotations

import numpy as np

from shields.fastslam import _kernels as K
from shields.fastslam._kernels import TILE, TILE_CELLS


def keys_to_cells(keys: np.ndarray, tile_shape) -> np.ndarray:
    """Cell indices (k, 3) of tile-major cell keys (see :func:`._kernels.cell_key`)."""
    keys = np.asarray(keys, dtype=np.int64)
    tile, off = keys >> (3 * K.TILE_BITS), keys & (TILE_CELLS - 1)
    ty, tz = int(tile_shape[1]), int(tile_shape[2])
    tx_, rest = np.divmod(tile, ty * tz)
    ty_, tz_ = np.divmod(rest, tz)
    m = TILE - 1
    return np.stack(
        [
            tx_ * TILE + (off >> (2 * K.TILE_BITS)),
            ty_ * TILE + ((off >> K.TILE_BITS) & m),
            tz_ * TILE + (off & m),
        ],
        axis=-1,
    )


class TileMap:
    """The maps of ``num_particles`` particles over a grid of ``shape`` cells.

    Parameters
    ----------
    num_particles : int
    shape : 3 ints
        Cells per axis, each a multiple of :data:`TILE`.
    capacity : int
        Initial number of tile slots in the pool; :meth:`grow` adds more.
    """

    def __init__(self, num_particles: int, shape: tuple[int, int, int], capacity: int) -> None:
        if any(n % TILE for n in shape):
            raise ValueError(f"shape: every axis must be a multiple of {TILE}, got {shape}")
        self.shape = tuple(int(n) for n in shape)
        self.tile_shape = np.array([n // TILE for n in self.shape], dtype=np.int64)
        self.tables = np.full((num_particles, int(np.prod(self.tile_shape))), -1, dtype=np.int32)
        self.pool = np.zeros((max(int(capacity), 1), TILE_CELLS), dtype=np.float32)
        self.refcount = np.zeros(len(self.pool), dtype=np.int32)
        self.free_stack = np.arange(len(self.pool) - 1, -1, -1, dtype=np.int32)
        self.free_top = np.array([len(self.pool)], dtype=np.int64)

    @property
    def capacity(self) -> int:
        """Tile slots in the pool."""
        return len(self.pool)

    @property
    def tiles_in_use(self) -> int:
        """Tile slots held by at least one particle."""
        return self.capacity - int(self.free_top[0])

    @property
    def nbytes(self) -> int:
        """Bytes held by tables, pool and bookkeeping."""
        return self.tables.nbytes + self.pool.nbytes + self.refcount.nbytes + self.free_stack.nbytes

    def clear(self) -> None:
        """Forget every map (all cells unknown); keeps the pool's capacity."""
        self.tables.fill(-1)
        self.refcount.fill(0)
        self.free_stack[:] = np.arange(self.capacity - 1, -1, -1, dtype=np.int32)
        self.free_top[0] = self.capacity

    def grow(self, min_free: int) -> None:
        """Enlarge the pool so that at least ``min_free`` slots are free (at least doubling it)."""
        free = int(self.free_top[0])
        if free >= min_free:
            return
        old = self.capacity
        new = max(2 * old, old + min_free - free)
        # np.zeros maps fresh pages lazily: slots not yet used cost no resident memory.
        pool = np.zeros((new, TILE_CELLS), dtype=np.float32)
        pool[:old] = self.pool
        refcount = np.zeros(new, dtype=np.int32)
        refcount[:old] = self.refcount
        stack = np.empty(new, dtype=np.int32)
        added = np.arange(new - 1, old - 1, -1, dtype=np.int32)
        stack[: len(added)] = added
        stack[len(added) : len(added) + free] = self.free_stack[:free]
        self.pool, self.refcount, self.free_stack = pool, refcount, stack
        self.free_top[0] = free + len(added)

    def log_odds(self, particle: int, lo=(0, 0, 0), shape=None) -> np.ndarray:
        """Log-odds (float32) of the cells ``lo + [0, shape)`` of one particle (unknown: 0)."""
        shape = self.shape if shape is None else tuple(int(n) for n in shape)
        out = np.empty(shape, dtype=np.float32)
        lx, ly, lz = (int(v) for v in lo)
        K.gather_log_odds(self.tables, int(particle), self.pool, self.tile_shape, lx, ly, lz, out)
        return out

    def classes(self, particle: int, lo=(0, 0, 0), shape=None, out: np.ndarray | None = None) -> np.ndarray:
        """Int8 classes (sign of the log-odds, paper eq. 6) of the cells ``lo + [0, shape)``."""
        if out is None:
            shape = self.shape if shape is None else tuple(int(n) for n in shape)
            out = np.empty(shape, dtype=np.int8)
        lx, ly, lz = int(lo[0]), int(lo[1]), int(lo[2])
        K.gather_classes(self.tables, int(particle), self.pool, self.tile_shape, lx, ly, lz, out)
        return out

    def set_log_odds(self, particle: int, log_odds: np.ndarray) -> None:
        """Replace one particle's map by a dense float32 array of ``shape`` (zero tiles stay unwritten)."""
        log_odds = np.asarray(log_odds, dtype=np.float32)
        if log_odds.shape != self.shape:
            raise ValueError(f"log_odds: expected shape {self.shape}, got {log_odds.shape}")
        p = int(particle)
        K.release_row(self.tables, p, self.refcount, self.free_stack, self.free_top)
        tx, ty, tz = (int(n) for n in self.tile_shape)
        blocks = log_odds.reshape(tx, TILE, ty, TILE, tz, TILE).transpose(0, 2, 4, 1, 3, 5)
        blocks = blocks.reshape(-1, TILE_CELLS)
        used = np.flatnonzero(np.any(blocks != 0, axis=1))
        self.grow(len(used))
        for tile in used:
            top = int(self.free_top[0]) - 1
            slot = int(self.free_stack[top])
            self.free_top[0] = top
            self.pool[slot] = blocks[tile]
            self.refcount[slot] = 1
            self.tables[p, tile] = slot

    def share(self, dst: int, src: int) -> None:
        """Make particle ``dst``'s map the same tiles as ``src``'s (what resampling does)."""
        K.release_row(self.tables, int(dst), self.refcount, self.free_stack, self.free_top)
        K.share_row(self.tables, int(dst), int(src), self.refcount)

    def check(self) -> None:
        """Assert the bookkeeping is consistent (reference counts equal table references). For tests."""
        counts = np.bincount(self.tables[self.tables >= 0].ravel(), minlength=self.capacity)
        free = self.free_stack[: int(self.free_top[0])]
        if not np.array_equal(counts, self.refcount):
            raise AssertionError("refcount: differs from the number of table references")
        if len(np.unique(free)) != len(free) or np.any(counts[free] != 0):
            raise AssertionError("free_stack: holds a slot in use or a duplicate")
        if len(free) + np.count_nonzero(counts) != self.capacity:
            raise AssertionError("free_stack: a slot is neither free nor in use")
