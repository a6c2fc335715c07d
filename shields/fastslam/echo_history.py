"""Which rays of a cone an echo can have come from: the arcs of two poses.

An echo at range ``z`` says a surface lies on the cone's arc at ``z``, not where on it. The
attribution of :func:`._kernels.observe_particle` gives it to the candidates the map explains
best and, among unknown ones, to the most central ring, which is right for a surface met head-on
and wrong for a wall met obliquely or flown along: there the first return comes from the edge ray
nearest the wall, and the boresight's cell, a metre in front of the wall, collects every echo. A
second pose tells them apart. If the echo of an earlier reading, taken at least ``baseline`` m
away, had come from ray ``k`` (a surface at ``X_k = o_j + z_j d_jk``), that point would now echo
at ``|X_k - o|`` whenever the cone holds it; a reading now of ``z > |X_k - o| + tolerance`` says
nothing stands at ``X_k``. Along a wall, the boresight's earlier point is such a point (the range
stays the same while the vehicle closes on it), the edge ray's is not (its point on the wall has
slid out of the cone); head-on, every earlier point is where the reading now puts it.

Ray ``k``'s earlier point is *refuted* when the reading is farther than it by more than
``tolerance``, *confirmed* when the reading is within ``tolerance`` of it, and not judged when the
cone no longer holds it. When some ray is refuted, the echo is not the head-on surface the
central rings stand for, and only confirmed rays take it (:func:`._kernels.observe_particle`);
with none confirmed (a wall flown along: the edge rays' points have slid out of the cone) it marks
no cell: the arc stays unknown until a pose that sees the surface itself, the side sonar's, marks
it, and the cells in front of the wall are freed as the cone's free part reaches them. The
inference is from the earlier reading to this one: a smooth surface returns along rays that change
slowly with the pose. No ray is ruled out before the vehicle has moved ``baseline`` m, nor for
readings without an echo.
"""

from __future__ import annotations

import numpy as np

from safeteleop_gym.sensor_frame import SonarStatus
from shields.fastslam import _echo_kernels

HISTORY = 32
"""Readings kept per sonar (1.6 s at 20 Hz): the anchor is the newest of them ``baseline`` m away."""


class EchoHistory:
    """The last :data:`HISTORY` echoes of each sonar, with their origins and ray directions.

    Parameters
    ----------
    fov : ndarray (S,)
        Full cone angles, rad.
    max_range : ndarray (S,)
        m.
    n_rays : int
        Rays per cone (as the filter traces them).
    tolerance : float
        m: how much farther than an earlier point the reading must be to refute it (the range
        noise and the pose's drift over the baseline).
    baseline : float
        m: the least distance between the two sonar origins.
    """

    def __init__(self, fov, max_range, n_rays: int, tolerance: float, baseline: float) -> None:
        self._cos_half = np.cos(0.5 * np.asarray(fov, dtype=np.float64))
        self._max_range = np.asarray(max_range, dtype=np.float64)
        self.tolerance = float(tolerance)
        self.baseline = float(baseline)
        n = len(self._cos_half)
        self._origin = np.zeros((n, HISTORY, 3))
        self._dirs = np.zeros((n, HISTORY, int(n_rays), 3))
        self._range = np.zeros((n, HISTORY))
        self._count = np.zeros(n, dtype=np.int64)
        self.refuted = np.zeros((n, int(n_rays)), dtype=np.bool_)
        """Per sonar and ray, whether the ray may not take this reading's echo (last :meth:`update`)."""

    def reset(self) -> None:
        """Forget every reading."""
        self._count[:] = 0
        self.refuted[:] = False

    def update(self, sonar_range, sonar_status, origins, dirs_w, age=0.0) -> np.ndarray:
        """Judge this frame's echoes against the history, then record them; returns :attr:`refuted`.

        ``origins`` (S, 3) are the sonars' positions and ``dirs_w`` (S, R, 3) their rays, map frame.
        ``age`` (m, a number or (S,)): how far the vehicle may have moved since a reading was taken
        (a sonar slower than the frames holds its last reading), added to the tolerance. One numba
        kernel does it (:func:`._echo_kernels.judge_and_record`); :func:`judge_and_record_reference`
        is its numpy twin, with the rules spelled out.
        """
        z = np.asarray(sonar_range, dtype=np.float64)
        status = np.asarray(sonar_status)
        origins = np.ascontiguousarray(origins, dtype=np.float64)
        dirs_w = np.ascontiguousarray(dirs_w, dtype=np.float64)
        n, rays = self.refuted.shape
        # The kernel reads by these shapes and does not check bounds: wrong ones raise here.
        if z.shape != (n,) or status.shape != (n,) or origins.shape != (n, 3) or dirs_w.shape != (n, rays, 3):
            raise ValueError(
                f"echo history of {n} sonars x {rays} rays: got ranges {z.shape}, statuses {status.shape}, "
                f"origins {origins.shape}, rays {dirs_w.shape}"
            )
        tolerance = self.tolerance + np.broadcast_to(np.asarray(age, dtype=np.float64), z.shape)
        _echo_kernels.judge_and_record(
            z,
            status,
            origins,
            dirs_w,
            tolerance,
            self._origin,
            self._dirs,
            self._range,
            self._count,
            self._cos_half,
            self._max_range,
            self.baseline,
            self.refuted,
        )
        return self.refuted


def judge_and_record_reference(
    z,
    status,
    origins,
    dirs_w,
    tolerance,
    hist_origin,
    hist_dirs,
    hist_range,
    count,
    cos_half,
    max_range,
    baseline,
    refuted,
) -> None:
    """Plain-numpy twin of :func:`._echo_kernels.judge_and_record` (in place).

    Per sonar with a valid echo ``z``: the anchor is the newest recorded echo whose origin lies
    ``baseline`` m or more from ``origins``; each ray ``k``'s point at the anchor's echo,
    ``w_k = o_j + z_j d_jk - o``, is *inside* the cone when ``axis . w_k >= cos_half |w_k|`` and
    ``|w_k| < max_range``; when some inside ray has ``z > |w_k| + tolerance``, ``refuted`` marks
    every ray not inside with ``| z - |w_k| | <= tolerance``. Then the reading is recorded in the
    ring of :data:`HISTORY` slots (``count`` readings so far).
    """
    z = np.asarray(z, dtype=np.float64)
    valid = (np.asarray(status) == SonarStatus.VALID) & np.isfinite(z)
    refuted[:] = False
    back = np.arange(HISTORY)
    # The anchor of each sonar: its newest recorded echo a baseline or more from here.
    order = (count[:, None] - 1 - back) % HISTORY  # (S, H) slots, newest first
    gap = np.take_along_axis(np.linalg.norm(hist_origin - origins[:, None, :], axis=2), order, 1)
    far = (gap >= baseline) & (back < count[:, None])
    judged = np.flatnonzero(valid & far.any(axis=1))
    if len(judged):
        j = order[judged, np.argmax(far[judged], axis=1)]
        # Each ray's point at the anchor's echo, seen from here.
        w = hist_origin[judged, j, None, :] + hist_range[judged, j, None, None] * hist_dirs[judged, j]
        w -= origins[judged, None, :]
        w0, w1, w2 = w[..., 0], w[..., 1], w[..., 2]
        dist = np.sqrt((w0 * w0 + w2 * w2) + w1 * w1)
        axis = dirs_w[judged, 0]
        dot = (w0 * axis[:, None, 0] + w2 * axis[:, None, 2]) + w1 * axis[:, None, 1]
        inside = dot >= cos_half[judged, None] * dist
        inside &= dist < max_range[judged, None]
        zs, tol = z[judged, None], tolerance[judged, None]
        refuted_any = (inside & (zs > dist + tol)).any(axis=1)
        # The echo comes from a ray whose earlier point this reading puts where it was; a ray
        # whose point has left the cone is not judged, and does not take it.
        refuted[judged[refuted_any]] = ~(inside & (np.abs(zs - dist) <= tol))[refuted_any]
    new = np.flatnonzero(valid)
    slot = count[new] % HISTORY
    hist_origin[new, slot] = origins[new]
    hist_dirs[new, slot] = dirs_w[new]
    hist_range[new, slot] = z[new]
    count[new] += 1
