"""A 3D grid of cells over the world frame, shared by ground truth and by maps, and the map's cell classes.

The classes are those of the paper's eq. 6, as int8 values equal to the sign of a cell's log-odds:
``P(occ) < 0.5`` (log-odds < 0) is FREE, ``= 0.5`` (log-odds 0, never observed) is UNKNOWN,
``> 0.5`` is OCCUPIED; so ``np.sign(log_odds).astype(np.int8)`` classifies a map. A ground-truth
grid classified the same way (the oracle) holds only FREE and OCCUPIED.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

FREE: np.int8 = np.int8(-1)
UNKNOWN: np.int8 = np.int8(0)
OCCUPIED: np.int8 = np.int8(1)

CLASS_LETTERS = {int(FREE): "F", int(UNKNOWN): "U", int(OCCUPIED): "O"}
"""Class -> the letter of ``info["shield"]["cell"]``."""


@dataclass(eq=False)
class OccupancyGrid:
    """A regular 3D grid aligned with the world axes.

    Attributes
    ----------
    data : ndarray, shape (nx, ny, nz)
        Cell values: boolean occupancy for ground truth, int8 classes
        (:data:`FREE`/:data:`UNKNOWN`/:data:`OCCUPIED`) for a map.
    origin : ndarray, shape (3,)
        World coordinates (m) of the min corner of cell (0, 0, 0).
    resolution : float
        Edge length of a cubic cell, metres.
    """

    data: np.ndarray
    origin: np.ndarray
    resolution: float

    def __post_init__(self) -> None:
        self.data = np.asarray(self.data)
        if self.data.ndim != 3:
            raise ValueError(f"data: expected a 3D array, got shape {self.data.shape}")
        self.origin = np.asarray(self.origin, dtype=np.float64).reshape(3)
        self.resolution = float(self.resolution)
        if not self.resolution > 0:
            raise ValueError(f"resolution: must be positive, got {self.resolution}")

    @classmethod
    def trusted(cls, data: np.ndarray, origin: np.ndarray, resolution: float) -> OccupancyGrid:
        """A grid of arrays already in form (``data`` 3D, ``origin`` float64 (3,), ``resolution`` a
        positive float): the same object as the constructor's, without its conversions and checks
        (a map window is built every control step)."""
        grid = object.__new__(cls)
        grid.data, grid.origin, grid.resolution = data, origin, resolution
        return grid

    @property
    def shape(self) -> tuple[int, int, int]:
        return self.data.shape  # type: ignore[return-value]

    def index_of(self, points: np.ndarray) -> np.ndarray:
        """Integer cell indices (..., 3) of world points (..., 3); may lie outside the grid."""
        offset = np.asarray(points, dtype=np.float64) - self.origin
        return np.floor(offset / self.resolution).astype(np.int64)

    def center_of(self, index: np.ndarray) -> np.ndarray:
        """World coordinates (..., 3) of the centres of cells (..., 3)."""
        return self.origin + (np.asarray(index, dtype=np.float64) + 0.5) * self.resolution

    def contains(self, index: np.ndarray) -> np.ndarray:
        """Whether cell indices (..., 3) lie inside the grid."""
        index = np.asarray(index)
        return np.all((index >= 0) & (index < np.array(self.shape)), axis=-1)

    def value_at(self, points: np.ndarray, outside=0) -> np.ndarray:
        """Cell values at world points (..., 3); ``outside`` where a point leaves the grid."""
        idx = self.index_of(points)
        inside = self.contains(idx)
        out = np.full(idx.shape[:-1], outside, dtype=self.data.dtype)
        i = idx[inside]
        out[inside] = self.data[i[:, 0], i[:, 1], i[:, 2]]
        return out

    @property
    def upper(self) -> np.ndarray:
        """World coordinates of the max corner of the grid."""
        return self.origin + np.array(self.shape) * self.resolution
