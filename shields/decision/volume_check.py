"""The volume check of paper Fig. 4: what lies in the vehicle's near-future path.

A square of side ``b`` centred on the vehicle and perpendicular to its motion is extruded along
the motion up to the visibility bound ``a``; the cells that this volume meets are the ones the
vehicle would sweep through. The check returns the distance ``d`` from the vehicle's centre to the
first occupied and to the first unknown cell in the volume (the slide at which the square first
touches the cell), from which the classifier takes the time to collision ``TTC = d / |v|``.

``b`` encompasses the vehicle: ``b = 2 (hull_radius + lateral_margin)``. ``a`` must reach at least
the full-speed stopping distance, otherwise an obstacle could be inside the stopping distance
before it is seen (:class:`~shields.decision.config.DecisionConfig` derives it).

The algorithm (lattice sampling with a bisection refinement, cells behind the vehicle ignored) is
described in :mod:`shields.decision._kernels`; its numpy twin is in :mod:`shields.decision._reference`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from safeteleop_gym.occupancy_grid import CLASS_LETTERS, OCCUPIED, UNKNOWN, OccupancyGrid
from shields.decision import _kernels


@dataclass(frozen=True)
class VolumeHit:
    """Result of one volume check.

    Attributes
    ----------
    occupied : float
        Distance to the first occupied cell in the volume, m; ``inf`` if none within the bound.
    unknown : float
        Distance to the first unknown cell in the volume, m; ``inf`` if none within the bound.
    """

    occupied: float
    unknown: float

    @property
    def distance(self) -> float:
        """Distance to the first non-free cell, m (``inf``: all free up to the bound)."""
        return min(self.occupied, self.unknown)

    @property
    def cell(self) -> str:
        """Class letter of the first non-free cell: ``"O"``, ``"U"``, or ``"F"`` when all is free."""
        if self.occupied == math.inf and self.unknown == math.inf:
            return "F"
        return CLASS_LETTERS[int(OCCUPIED)] if self.occupied <= self.unknown else CLASS_LETTERS[int(UNKNOWN)]

    def obstacle(self, unknown_threshold: float) -> float:
        """Distance to the first cell that counts as an obstacle, m.

        Occupied cells always count; unknown cells count within ``unknown_threshold`` (the
        paper's TH, Table I position 3): farther ones are left to active perception.
        """
        return min(self.occupied, self.unknown if self.unknown <= unknown_threshold else math.inf)


def _vector(value, name: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64).reshape(3)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: must be 3 numbers, got {value!r}") from None
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: must be finite, got {arr.tolist()}")
    return arr


def check_volume(
    grid: OccupancyGrid,
    position,
    direction,
    side: float,
    length: float,
    outside: int = int(UNKNOWN),
    step: float | None = None,
) -> VolumeHit:
    """Sweep a square of side ``side`` from ``position`` along ``direction`` for ``length`` m.

    Parameters
    ----------
    grid : OccupancyGrid
        A map of int8 classes (FREE -1, UNKNOWN 0, OCCUPIED 1).
    position : array_like (3,)
        Vehicle centre, m (same frame as the grid).
    direction : array_like (3,)
        Motion direction (any non-zero length).
    side : float
        ``b``, m (>= 0).
    length : float
        Visibility bound ``a``, m (> 0).
    outside : int
        Class of cells beyond the grid (UNKNOWN for a map, FREE for a ground-truth grid).
    step : float, optional
        Slide step, m; a quarter cell by default.

    Returns
    -------
    VolumeHit
    """
    data = np.asarray(grid.data)
    if data.dtype != np.int8:
        raise ValueError(f"grid.data: expected int8 cell classes, got {data.dtype}")
    p = _vector(position, "position")
    u = _vector(direction, "direction")
    norm = float(np.linalg.norm(u))
    if not norm > 0:
        raise ValueError("direction: must be a non-zero vector")
    if not (math.isfinite(side) and side >= 0):
        raise ValueError(f"side: must be a finite number of metres >= 0, got {side!r}")
    if not (math.isfinite(length) and length > 0):
        raise ValueError(f"length: must be a positive number of metres, got {length!r}")
    res = float(grid.resolution)
    step = res / 4.0 if step is None else float(step)
    if not (math.isfinite(step) and step > 0):
        raise ValueError(f"step: must be a positive number of metres, got {step!r}")
    if outside not in (-1, 0, 1):
        raise ValueError(f"outside: must be a cell class (-1, 0, 1), got {outside!r}")
    d_occ, d_unk = _kernels.sweep(
        np.ascontiguousarray(data),
        np.asarray(grid.origin, dtype=np.float64),
        res,
        int(outside),
        p,
        u / norm,
        0.5 * float(side),
        float(length),
        step,
    )
    return VolumeHit(d_occ, d_unk)
