"""No echo left unexplained: where a recent echo can have come from, the block never sees all free.

An echo at range ``z`` says a surface lies somewhere on the cone's arc at ``z``; the map marks one
candidate cell of the arc (:func:`shields.fastslam._kernels.observe_particle`), and the rest of the
arc's cells stay as they were, often free: rays of other readings crossed their empty part. When
the candidate was the wrong one, a later reading that sees past it frees it (and the obstacle
memory lets it go, rightly: nothing stands there), and the map no longer holds anything where the
echo came from. The case that collides: a box corner or a pillar 0.3-0.4 m beside the path, met
at the front cone's rim. Flying along the boresight gives no bearing (every point of an arc closes
at the same rate), so the echoes go to the boresight's cell, which holds the vehicle; when the
corner leaves the narrowing cone (at ``l / tan(15 deg)``, 1.3 m for ``l`` = 0.35 m) the boresight
reads the space beyond, its cell is freed, the pilot is released, and the hull meets the corner in
the blind wedge between the front and the side cone, in a cell the rim rays had freed.

:class:`EchoArcs` keeps the arcs of the last :data:`HISTORY` echoes of each sideways sonar as
points (the cone's rays at the echo's range, map frame). A point is *ruled out* when a later reading
sees past it (a cone holding it, nearer than that reading's free range: the obstacle memory's
clearing rule, applied to a point instead of a cell's centre), when the hull has been there, or
when it lies below the floor (the floor would have echoed first). An echo is *explained* once an
occupied cell of the block's view holds one of its remaining points (the cell the map gave it). If
later every remaining point lies in a free cell (the explaining cell was cleared, the points left
are elsewhere on the arc), the map contradicts the sonar; that is resolved toward safety: the
cells of the remaining points join the obstacle memory, which keeps them as it keeps any cell it
saw occupied (until a cone holding the cell's centre sees past it). Each echo hands its cells
over once: the memory's evidence rule, not the arc, decides when they go (handing a cleared cell
back while its point lies just outside every cone held a phantom for good when the vehicle yawed).

Why this is not a phantom generator: the remaining points of an arc whose source left the cone
through its rim lie on the cone's rim at the old range, a ring of radius ``l`` about the line of
flight, the source's own offset: they reach the hull's path exactly when the source does (up to
the cells' rounding). Echoes the map never gave a cell (``echo_consistency`` leaves a wall's
oblique echoes unattributed) and echoes whose points stay in an occupied or unknown cell mark
nothing; head-on surfaces keep their own cells. The up
and down sonars are left out: the floor and the ceiling are the vertical governor's, measured
directly (:mod:`shields.decision.vertical`).
"""

from __future__ import annotations

import numpy as np

from safeteleop_gym.geometry import rotation
from safeteleop_gym.occupancy_grid import FREE, OCCUPIED
from safeteleop_gym.sensor_frame import SensorFrame, SensorLayout, SonarStatus
from shields import _echo_arcs_kernels
from shields.fastslam.cone import layout_rays

HISTORY = 32
"""Echoes kept per sonar (1.6 s at 20 Hz, as the echo history keeps): an echo's explanation is lost
within the time its source takes to leave a cone and a reading to see past its cell."""

RINGS = 2
"""Rings of rays sampling each arc (19 points: the boresight, 7.5 deg and 15 deg for 30 deg cones)."""

TOLERANCE = 0.15
"""m: how far from a point a cell still explains its echo: the echo history's tolerance (five times
the difference of two readings' range noise, and the pose's drift over a cell's baseline)."""

_VALID = int(SonarStatus.VALID)
_CORNERS = np.array([[i, j, k] for i in (-1.0, 1.0) for j in (-1.0, 1.0) for k in (-1.0, 1.0)])


class EchoArcs:
    """The arcs of recent echoes of the sideways sonars (module docstring).

    Parameters
    ----------
    layout : SensorLayout
    rings : int
        Rings of points per arc (:func:`shields.fastslam.cone.cone_directions`).
    history : int
        Echoes kept per sonar.
    tolerance : float
        m: a cell within this of a point (per axis) explains the point's echo.
    """

    def __init__(
        self, layout: SensorLayout, rings: int = RINGS, history: int = HISTORY, tolerance: float = TOLERANCE
    ) -> None:
        self.tolerance = float(tolerance)
        self._corners = _CORNERS * self.tolerance
        dirs = np.asarray(layout.directions, dtype=np.float64)
        self.sonars = np.flatnonzero(np.abs(dirs[:, 2]) < 0.5)
        """Indices of the sideways sonars (boresight within 30 deg of the horizontal)."""
        self._rays = layout_rays(layout, rings)[self.sonars]  # (S, K, 3) body frame
        self._offs = np.asarray(layout.positions, dtype=np.float64)[self.sonars]
        s, k = self._rays.shape[:2]
        self.history = int(history)
        self.points = np.zeros((s, self.history, k, 3))
        """Per sonar and slot, the arc's points, map frame, m."""
        self.alive = np.zeros((s, self.history, k), dtype=bool)
        """Points not ruled out."""
        self.explained = np.zeros((s, self.history), dtype=bool)
        """Echoes that some occupied cell of the block's view has explained (held a remaining point)."""
        self.handed = np.zeros((s, self.history), dtype=bool)
        """Echoes whose remaining points' cells were handed to the memory (once per echo)."""
        self._count = np.zeros(s, dtype=np.int64)
        self.marked = 0
        """Cells handed to the memory since the last reset (a diagnostic)."""

    def reset(self) -> None:
        """Forget every echo."""
        self.alive.fill(False)
        self._count[:] = 0
        self.marked = 0

    def record(self, frame: SensorFrame, position) -> None:
        """Add this frame's echoes (valid readings of the sideways sonars) taken at ``position``
        (map frame)."""
        attitude = frame.attitude.tolist()
        if not all(np.isfinite(attitude)):
            return
        st = np.asarray(frame.sonar_status)[self.sonars]
        z = np.asarray(frame.sonar_range, dtype=np.float64)[self.sonars]
        use = np.flatnonzero((st == _VALID) & np.isfinite(z))
        if len(use) == 0:
            return
        r_t = rotation(*attitude).T
        origins = np.asarray(position, dtype=np.float64) + self._offs[use] @ r_t  # (U, 3)
        pts = origins[:, None, :] + z[use, None, None] * (self._rays[use] @ r_t)  # (U, K, 3)
        slots = self._count[use] % self.history
        self.points[use, slots] = pts
        self.alive[use, slots] = True
        self.explained[use, slots] = False
        self.handed[use, slots] = False
        self._count[use] += 1

    def rule_out(self, look, position, hull_radius: float) -> None:
        """Rule out points a reading sees past (``look``: origins, axes, free ranges and cosines of the
        half-angles, as :meth:`shields.obstacle_memory.ObstacleMemory._look` gives them), points
        within the hull (ball of ``hull_radius`` about ``position``), and points below the floor."""
        origins, axes, free_to, cos_half = _NO_LOOK if look is None else look
        _echo_arcs_kernels.rule_out(
            self.points,
            self.alive,
            np.asarray(position, dtype=np.float64),
            float(hull_radius) * float(hull_radius),
            np.ascontiguousarray(origins, dtype=np.float64),
            np.ascontiguousarray(axes, dtype=np.float64),
            np.ascontiguousarray(free_to, dtype=np.float64),
            np.ascontiguousarray(cos_half, dtype=np.float64),
        )

    def unexplained(self, data: np.ndarray, origin, resolution: float) -> np.ndarray:
        """Window cells (N, 3 indices into ``data``, the block's classes with the memory applied,
        cell (0, 0, 0) with its min corner at ``origin``) holding the remaining points of echoes
        whose explanation is lost: an occupied cell has held one of their remaining points, and
        now every remaining point lies in a free cell (each echo once). Points outside the window
        explain their echo (nothing is decided there).

        Only a lost explanation counts: an arc's points lie at the echo's range, in cells its own
        rays cross before it, which the inverse model frees; an echo the map never gave a cell (the
        echo history leaves a wall's oblique echoes unattributed) says nothing the map contradicts.
        """
        lo = np.asarray(origin, dtype=np.float64)
        lost = _echo_arcs_kernels.lost_echoes(
            self.points,
            self.alive,
            self.explained,
            self.handed,
            data,
            lo,
            float(resolution),
            self._corners,
        )
        return lost_cells(self.points, self.alive, lost, lo, resolution)


_NO_LOOK = (np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0), np.zeros(0))


def lost_cells(points, alive, lost, origin, resolution: float) -> np.ndarray:
    """The distinct cells (N, 3, sorted) of the remaining points of the ``lost`` (S, H) echoes."""
    if not lost.any():
        return np.zeros((0, 3), dtype=np.int64)
    cell = np.floor((points[lost] - origin) / resolution).astype(np.int64)  # (L, K, 3)
    return np.unique(cell[alive[lost]], axis=0)


# --- numpy twins of the kernels (shields/_echo_arcs_kernels.py), held equal by the tests ---------


def rule_out_reference(points, alive, position, hull_radius: float, look) -> None:
    """Plain-numpy twin of :func:`shields._echo_arcs_kernels.rule_out` (``alive`` in place): a point
    goes below the floor (z < 0: the map's z is the height above the floor), inside the hull
    (``|p - position| < hull_radius``), or inside a reading's cone nearer than its free range
    (``axis . w >= cos_half |w|`` and ``|w| < free_to``, ``w = p - origin``)."""
    idx = np.nonzero(alive)
    if len(idx[0]) == 0:
        return
    p = points[idx]  # (M, 3)
    gone = p[:, 2] < 0.0
    d = p - np.asarray(position, dtype=np.float64)
    gone |= np.einsum("ij,ij->i", d, d) < hull_radius * hull_radius
    if look is not None and len(look[0]):
        origins, axes, free_to, cos_half = look
        w = p[:, None, :] - origins[None, :, :]  # (M, R, 3)
        dist = np.sqrt(np.einsum("mrk,mrk->mr", w, w))
        dot = np.einsum("mrk,rk->mr", w, axes)
        gone |= np.any((dot >= cos_half * dist) & (dist < free_to), axis=1)
    alive[tuple(i[gone] for i in idx)] = False


def lost_echoes_reference(points, alive, explained, handed, data, origin, resolution, tolerance):
    """Plain-numpy twin of :func:`shields._echo_arcs_kernels.lost_echoes`: ``explained`` and
    ``handed`` (S, H) in place, returns the (S, H) mask of echoes lost now. A point stands for its
    neighbourhood of +-``tolerance`` per axis (range noise, the pose's drift): the cells its eight
    corners fall in; outside the window a corner is not free (nothing is decided there)."""
    lost_all = np.zeros(explained.shape, dtype=bool)
    s_idx, h_idx = np.nonzero(alive.any(axis=2))
    if len(s_idx) == 0:
        return lost_all
    pts = points[s_idx, h_idx]  # (E, K, 3)
    live = alive[s_idx, h_idx]  # (E, K)
    lo = np.asarray(origin, dtype=np.float64)
    shape = np.array(data.shape)
    occupied = np.zeros(live.shape, dtype=bool)
    not_free = np.zeros(live.shape, dtype=bool)
    for off in _CORNERS * tolerance:
        c = np.floor((pts + off - lo) / resolution).astype(np.int64)
        inside = np.all((c >= 0) & (c < shape), axis=2)
        cls = np.full(live.shape, int(FREE) + 1, dtype=np.int64)
        ci = c[inside]
        cls[inside] = data[ci[:, 0], ci[:, 1], ci[:, 2]]
        occupied |= cls == OCCUPIED
        not_free |= cls != FREE
    explained[s_idx, h_idx] |= np.any(live & occupied, axis=1)
    lost = explained[s_idx, h_idx] & ~handed[s_idx, h_idx]
    lost &= ~np.any(live & not_free, axis=1)
    handed[s_idx[lost], h_idx[lost]] = True
    lost_all[s_idx[lost], h_idx[lost]] = True
    return lost_all
