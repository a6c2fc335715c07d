"""numba kernel of the fastslam shield's step after the filter update: the map window and the
decision block in one call (:func:`window_and_decide`), whose twin is the shield's Python path
(``FastSLAM.map_classes`` then ``DecisionBlock.decide``; a test holds the two equal)."""

from __future__ import annotations

import math

import numba
import numpy as np

from shields.decision._kernels import (
    DP_MAX_SPEED,
    DP_MAX_VERTICAL_SPEED,
    DP_MAX_YAW_RATE,
    decide_square,
    hypot,
)
from shields.fastslam._kernels import window_classes


@numba.njit(cache=True)
def window_and_decide(
    tables, best, pool, tile_shape, grid_origin, res, positions, m, outside,
    vcx, vcy, vcz, yaw, ax, ay, az, ar, fp, step, speeds, distances, azimuth, half_fov, control,
):  # fmt: skip
    """``FastSLAM.map_classes(window=(pose, half))`` (``m`` cells each side of the best particle's
    cell) and :func:`~shields.decision._kernels.decide_square` on it; then ``control`` (4,) is set
    to ``ActionScales.flown`` of the applied action.

    Returns ``(ok, classes, corner, result)``: ``ok`` False (nothing written) when the best
    particle's position is not finite or the block's kernel leaves the step to the Python;
    ``result`` is :func:`decide_square`'s tuple.
    """
    px, py, pz = positions[best, 0], positions[best, 1], positions[best, 2]
    if not (math.isfinite(px) and math.isfinite(py) and math.isfinite(pz)):
        data = np.zeros((1, 1, 1), dtype=np.int8)
        corner = np.zeros(3)
        return False, data, corner, decide_square(
            data, corner, res, outside, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
            fp, step, speeds, distances, azimuth, half_fov,
        )  # fmt: skip
    data, corner = window_classes(tables, best, pool, tile_shape, grid_origin, res, px, py, pz, m)
    result = decide_square(
        data, corner, res, outside, px, py, pz, vcx, vcy, vcz, yaw, ax, ay, az, ar,
        fp, step, speeds, distances, azimuth, half_fov,
    )  # fmt: skip
    if result[0]:
        applied = result[3]
        ms = fp[DP_MAX_SPEED]
        # ActionScales.flown: the applied action is in the box; the horizontal norm capped.
        vx, vy = float(applied[0]) * ms, float(applied[1]) * ms
        h = hypot(vx, vy)
        if h > ms:
            vx, vy = vx * ms / h, vy * ms / h
        control[0], control[1] = vx, vy
        control[2] = float(applied[2]) * fp[DP_MAX_VERTICAL_SPEED]
        control[3] = float(applied[3]) * fp[DP_MAX_YAW_RATE]
    return result[0], data, corner, result
