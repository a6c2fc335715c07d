"""Can a vehicle of a given radius fly from a world's start to its goal? A check on a voxel grid.

The procedural generators promise reachability by construction (each module says why); this
is the independent check that tests hold them to, and that a user can run on a world file.
"""

from __future__ import annotations

import numpy as np

from safeteleop_gym.worlds.world import World


def free_cells(world: World, radius: float, resolution: float = 0.1) -> tuple[np.ndarray, np.ndarray]:
    """Cells whose centre is farther than ``radius`` from every obstacle and the floor.

    Returns
    -------
    free : ndarray of bool (nx, ny, nz)
        Over the world's bounds.
    origin : ndarray (3,)
        World coordinates of the min corner of cell (0, 0, 0), m.
    """
    lo, hi = world.bounds_min, world.bounds_max
    axes = [np.arange(lo[a] + resolution / 2, hi[a], resolution) for a in range(3)]
    centres = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)
    return world.distance(centres) > radius, lo.copy()


def reachable(world: World, radius: float, resolution: float = 0.1) -> bool:
    """Whether a sphere of ``radius`` m flies from ``world.start`` to ``world.goal`` inside the bounds.

    Cells of ``resolution`` m whose centre clears every obstacle by more than ``radius`` are free;
    the answer is whether the start's and the goal's cells lie in one face-connected component of
    free cells. It errs on the safe side by up to half a cell's diagonal, so pass a radius a few
    centimetres above the vehicle's for a strict answer. A world without a goal is reachable.
    """
    from scipy import ndimage  # only here: the world registry imports this module to discover presets

    if world.goal is None:
        return True
    free, origin = free_cells(world, radius, resolution)
    labels, _ = ndimage.label(free)
    cells = [
        tuple(np.clip(((p - origin) // resolution).astype(int), 0, np.array(free.shape) - 1))
        for p in (world.start.position, world.goal.position)
    ]
    a, b = (labels[c] for c in cells)
    return bool(a and a == b)
