"""A test-only sonar simulator for FastSLAM: exact ray casts against axis-aligned boxes.

It knows nothing of PyBullet or the environment: a world is a list of boxes (and a floor), a
sonar reading is the nearest hit over the rays of its cone, and motion follows the first-order
velocity lag written out here independently of the filter. The tests at the bottom hold the
simulator itself to a few exact answers.
"""

from __future__ import annotations

import math

import numpy as np

from safeteleop_gym import SensorFrame, SensorLayout, SonarStatus

AXES = np.array([[1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], dtype=float)


class BoxWorld:
    """Axis-aligned boxes ``(lo, hi)`` and an optional floor plane (solid below ``floor_z``)."""

    def __init__(self, boxes, floor_z: float | None = None) -> None:
        self.boxes = [(np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)) for lo, hi in boxes]
        self.floor_z = floor_z

    def cast(self, origins: np.ndarray, dirs: np.ndarray) -> np.ndarray:
        """Distance (R,) along each ray to the first surface (inf for none); slab method."""
        o = np.atleast_2d(np.asarray(origins, dtype=float))
        d = np.atleast_2d(np.asarray(dirs, dtype=float))
        o, d = np.broadcast_arrays(o, d)
        best = np.full(len(o), np.inf)
        with np.errstate(divide="ignore", invalid="ignore"):
            if self.floor_z is not None:
                t = np.where(d[:, 2] < 0, (self.floor_z - o[:, 2]) / d[:, 2], np.inf)
                best = np.minimum(best, np.where(t >= 0, t, np.inf))
            for lo, hi in self.boxes:
                t1 = (lo - o) / d
                t2 = (hi - o) / d
                par = d == 0
                inside = (o >= lo) & (o <= hi)
                tmin = np.where(par, np.where(inside, -np.inf, np.inf), np.minimum(t1, t2)).max(axis=1)
                tmax = np.where(par, np.where(inside, np.inf, -np.inf), np.maximum(t1, t2)).min(axis=1)
                hit = (tmin <= tmax) & (tmax >= 0)
                best = np.minimum(best, np.where(hit, np.maximum(tmin, 0.0), np.inf))
        return best

    def occupied(self, origin, res: float, shape) -> np.ndarray:
        """Ground truth on a grid: a cell is occupied where it overlaps a box or lies below the floor."""
        origin = np.asarray(origin, dtype=float)
        lo = origin[:, None] + res * np.arange(max(shape))[None, :]  # cell min corners per axis
        out = np.zeros(tuple(shape), dtype=bool)
        axes_lo = [lo[a, : shape[a]] for a in range(3)]
        for blo, bhi in self.boxes:
            m = [(axes_lo[a] < bhi[a] - 1e-9) & (axes_lo[a] + res > blo[a] + 1e-9) for a in range(3)]
            out |= m[0][:, None, None] & m[1][None, :, None] & m[2][None, None, :]
        if self.floor_z is not None:
            out[:, :, axes_lo[2] < self.floor_z - 1e-9] = True
        return out


def make_layout(
    directions=AXES,
    positions=None,
    fov_deg: float = 30.0,
    max_range: float = 5.0,
    min_range: float = 0.0,
    altimeter: bool = True,
) -> SensorLayout:
    directions = np.asarray(directions, dtype=float)
    positions = np.zeros_like(directions) if positions is None else np.asarray(positions, dtype=float)
    return SensorLayout(
        directions=directions,
        positions=positions,
        fov=math.radians(fov_deg),
        min_range=min_range,
        max_range=max_range,
        rate_hz=20.0,
        has_altimeter=altimeter,
    )


def paper_sim_layout() -> SensorLayout:
    """The paper's simulated vehicle by hand: four sideways sonars above the propellers, up, down."""
    pos = [[0.2, 0, 0.05], [0, 0.2, 0.05], [-0.2, 0, 0.05], [0, -0.2, 0.05], [0, 0, 0.08], [0, 0, -0.06]]
    return make_layout(AXES, pos, fov_deg=30.0, max_range=5.0, min_range=0.2)


def rotation(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """``Rz(yaw) @ Ry(pitch) @ Rx(roll)`` as matrix products (independent of the filter's code)."""
    cr, sr, cp, sp, cy, sy = (
        math.cos(roll),
        math.sin(roll),
        math.cos(pitch),
        math.sin(pitch),
        math.cos(yaw),
        math.sin(yaw),
    )
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1.0]])
    ry = np.array([[cp, 0, sp], [0, 1.0, 0], [-sp, 0, cp]])
    rx = np.array([[1.0, 0, 0], [0, cr, -sr], [0, sr, cr]])
    return rz @ ry @ rx


def sense(
    world: BoxWorld,
    layout: SensorLayout,
    position,
    attitude=(0.0, 0.0, 0.0),
    rays=None,
    noise: float = 0.0,
    rng=None,
    t: float = 0.0,
    ground_z: float | None = 0.0,
) -> SensorFrame:
    """One frame at ``position``: each sonar reads the nearest hit over ``rays`` (S, K, 3) of its cone
    (body frame; default the boresight only), ``NO_ECHO`` beyond ``max_range``; the altimeter reads
    the height above ``ground_z``."""
    position = np.asarray(position, dtype=float)
    r = rotation(*attitude)
    if rays is None:
        rays = layout.directions[:, None, :]
    s, k = rays.shape[:2]
    origins = np.repeat(position + layout.positions @ r.T, k, axis=0)
    dirs = rays.reshape(-1, 3) @ r.T
    dist = world.cast(origins, dirs).reshape(s, k).min(axis=1)
    if noise:
        dist = dist + noise * rng.standard_normal(s)
    echo = dist <= layout.max_range
    status = np.where(echo, SonarStatus.VALID, SonarStatus.NO_ECHO)
    ranges = np.where(echo, np.maximum(dist, layout.min_range), layout.max_range)
    altitude = position[2] - ground_z if (layout.has_altimeter and ground_z is not None) else math.nan
    return SensorFrame(t, ranges, status, altitude, attitude, np.full(3, np.nan), layout)


def lag_step(x: np.ndarray, v: np.ndarray, u: np.ndarray, dt: float, tau: float):
    """Exact step of ``dv/dt = (u - v) / tau`` over ``dt`` (the filter's command model, noise-free)."""
    a = math.exp(-dt / tau)
    return x + u * dt + (v - u) * (tau * (1.0 - a)), u + (v - u) * a


def room(floor: bool = True) -> BoxWorld:
    """A 8 x 6 x 3 m room with two box pillars, every face on a multiple of 0.5 m."""
    boxes = [
        ((-4.5, -3.5, 0.0), (-4.0, 3.5, 3.0)),
        ((4.0, -3.5, 0.0), (4.5, 3.5, 3.0)),  # x walls
        ((-4.5, -3.5, 0.0), (4.5, -3.0, 3.0)),
        ((-4.5, 3.0, 0.0), (4.5, 3.5, 3.0)),  # y walls
        ((-4.5, -3.5, 3.0), (4.5, 3.5, 3.5)),  # ceiling
        ((1.0, 0.5, 0.0), (1.5, 1.0, 3.0)),
        ((-2.0, -1.5, 0.0), (-1.0, -1.0, 3.0)),  # pillars
    ]
    return BoxWorld(boxes, floor_z=0.0 if floor else None)


# ----------------------------------------------------------------------------- the simulator's own tests


def test_cast_hits_faces_exactly():
    w = room()
    d = w.cast(np.zeros((6, 3)) + [0.0, 0.75, 1.5], AXES)
    np.testing.assert_allclose(d, [1.0, 2.25, 4.0, 3.75, 1.5, 1.5])  # pillar at x=1, walls, ceiling, floor


def test_cast_misses_and_inside():
    w = BoxWorld([((0, 0, 0), (1, 1, 1))])
    assert np.isinf(w.cast([[2.0, 2.0, 2.0]], [[1.0, 0.0, 0.0]]))[0]
    assert w.cast([[0.5, 0.5, 0.5]], [[1.0, 0.0, 0.0]])[0] == 0.0


def test_ground_truth_grid_marks_boxes_and_the_layer_below_the_floor():
    w = BoxWorld([((1.0, 0.0, 0.0), (1.5, 0.5, 1.0))], floor_z=0.0)
    g = w.occupied((0.0, 0.0, -0.5), 0.5, (4, 2, 4))
    assert g[2, 0, 1] and g[2, 0, 2] and not g[2, 0, 3]
    assert g[:, :, 0].all() and not g[0, 0, 1]


def test_sense_reads_min_over_the_cone_and_no_echo():
    w = room()
    lay = make_layout(max_range=2.0)
    f = sense(w, lay, (0.0, 0.75, 1.5))
    assert list(f.sonar_status) == [
        SonarStatus.VALID,
        SonarStatus.NO_ECHO,
        SonarStatus.NO_ECHO,
        SonarStatus.NO_ECHO,
        SonarStatus.VALID,
        SonarStatus.VALID,
    ]
    assert f.sonar_range[0] == 1.0 and f.sonar_range[1] == 2.0
