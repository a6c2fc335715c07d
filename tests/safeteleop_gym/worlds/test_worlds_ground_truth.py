"""Ground truth: occupancy grids (exact cell rule) and the clearance kernel."""

from __future__ import annotations

import time

import numpy as np
import pytest

from safeteleop_gym.worlds import World, _kernels, _reference, load_world, world_names
from safeteleop_gym.worlds.world import Box, Cylinder, Pose


def solo(*, boxes=(), cylinders=(), floor: float = 0.0) -> World:
    return World("solo", [-5, -5, floor], [5, 5, 5], boxes=boxes, cylinders=cylinders, start=Pose([4, 4, 4]))


@pytest.mark.parametrize("res", [1.0, 0.25])
def test_paper_wall_grid(res: float) -> None:
    w = load_world("paper-wall")
    g = w.occupancy_grid(res)
    np.testing.assert_allclose(g.origin, [-2, -10, -res])
    assert g.shape == (int(32 / res), int(20 / res), int(4 / res) + 1)
    assert g.data.dtype == bool
    # The ground layer is occupied, the layer above it free at the start.
    assert g.data[:, :, 0].all()
    assert not g.value_at(np.array([0.0, 0.0, 0.5 * res]))
    # The wall (x 19.9..20.1, full height and width) is occupied at every height and y.
    ys = np.linspace(-9.9, 9.9, 25)
    zs = np.linspace(0.05, 3.95, 9)
    wall_pts = np.array([[20.0, y, z] for y in ys for z in zs])
    assert g.value_at(wall_pts).all()
    # Free space: start, goal, and the air before and behind the wall off the cells it touches.
    free_pts = np.array([[0, 0, 1.5], [14, -7, 1.5], [19.0 - res, 3, 2], [21.0 + res, -3, 2], [10, 9, 3.9]])
    assert not g.value_at(free_pts).any()
    # Exactly the cells overlapping x in (19.9, 20.1) hold the wall: x = 20 is a cell boundary at
    # both resolutions, so two columns of cells, one each side.
    col = g.data[:, :, 1:].all(axis=(1, 2))
    xs = g.origin[0] + (np.nonzero(col)[0] + 0.5) * res
    assert np.all(np.abs(xs - 20.0) < res / 2 + 0.1 + 1e-9) and len(xs) == 2


def test_face_on_cell_boundary_stays_free() -> None:
    # A box whose faces lie exactly on cell boundaries occupies exactly its cells.
    w = solo(boxes=[Box([0.5, 0.5, 1.0], [0.5, 0.5, 0.5])])
    g = w.occupancy_grid(0.5, origin=np.array([-5.0, -5.0, -0.5]))
    occ = np.argwhere(g.data[:, :, 1:])
    assert len(occ) == 2 * 2 * 2
    assert occ[:, 0].min() == 10 and occ[:, 0].max() == 11


def test_grid_extent_arguments() -> None:
    w = load_world("room")
    g = w.occupancy_grid(0.5, origin=np.array([0.0, 0.0, 0.0]), shape=(4, 4, 2))
    assert g.shape == (4, 4, 2) and not g.data.any()  # the room's corner, above the floor
    with pytest.raises(ValueError, match="resolution"):
        w.occupancy_grid(0.0)
    with pytest.raises(ValueError, match="resolution"):
        w.occupancy_grid(float("nan"))
    with pytest.raises(ValueError, match="shape"):
        w.occupancy_grid(0.5, shape=(4, 0, 2))
    with pytest.raises(ValueError, match="origin"):
        w.occupancy_grid(0.5, origin=[0, 0])


def _sampled_grid(w: World, g, k: int = 6) -> tuple[np.ndarray, np.ndarray]:
    """Per cell: whether any of k^3 stratified interior points is inside an obstacle, and the
    smallest distance of those points to an obstacle."""
    offs = (np.arange(k) + 0.5) / k
    sub = np.stack(np.meshgrid(offs, offs, offs, indexing="ij"), -1).reshape(-1, 3)
    idx = np.stack(np.meshgrid(*[np.arange(n) for n in g.shape], indexing="ij"), -1).reshape(-1, 1, 3)
    pts = g.origin + (idx + sub[None]) * g.resolution
    d = w.distance(pts.reshape(-1, 3)).reshape(len(idx), -1)
    return (d == 0).any(axis=1).reshape(g.shape), d.min(axis=1).reshape(g.shape)


@pytest.mark.parametrize(
    "world",
    [
        solo(boxes=[Box([0.3, -0.2, 1.4], [1.7, 0.6, 0.9], yaw=0.6)]),
        solo(boxes=[Box([-1.1, 0.7, 2.0], [0.4, 1.3, 1.2], yaw=-2.2)]),
        solo(cylinders=[Cylinder([0.37, -0.21, 1.6], 1.13, 2.3)]),
        solo(cylinders=[Cylinder([1.0, 1.0, 2.0], 0.2, 1.0)], boxes=[Box([-2, -2, 1], [0.5, 0.3, 0.7], 1.0)]),
    ],
    ids=["yawed-box", "yawed-box-2", "cylinder", "small-pair"],
)
def test_grid_matches_dense_sampling(world: World) -> None:
    res, k = 0.25, 6
    g = world.occupancy_grid(res, origin=np.array([-3.0, -3.0, 0.0]), shape=(24, 24, 16))
    hit, dmin = _sampled_grid(world, g, k)
    # Every cell with a sample inside an obstacle is occupied ...
    assert not (hit & ~g.data).any()
    # ... and every occupied cell reaches the obstacle: a sample within one sub-cell diagonal.
    assert np.all(dmin[g.data] <= np.sqrt(3) * res / k + 1e-12)
    assert hit.sum() > 0


def test_grid_marks_free_cell_next_to_yawed_corner() -> None:
    # A 45-degree box whose bounding box overlaps a cell it does not touch: SAT keeps it free.
    w = solo(boxes=[Box([0.0, 0.0, 1.0], [1.0, 1.0, 1.0], yaw=np.pi / 4)])
    g = w.occupancy_grid(0.5, origin=np.array([-2.0, -2.0, 0.0]), shape=(8, 8, 4))
    assert g.data[4, 4, 1]  # the centre
    assert not g.data[
        6, 6, 1
    ]  # cell [1, 1.5]^2: inside the box's AABB (|x|,|y| < 1.414), outside the diamond
    assert g.data[6, 4, 1]  # cell [1, 1.5] x [0, 0.5]: the diamond's tip reaches x = 1.414


def test_distance_exact_values() -> None:
    w = solo(
        boxes=[Box([0, 0, 2], [1, 2, 1], yaw=np.pi / 2)], cylinders=[Cylinder([3, 3, 2], 0.5, 2)], floor=-10
    )
    pts = np.array(
        [
            [0, 0, 2],  # inside the box
            [3, 0, 2],  # yaw 90: the box spans |x| < 2, so 1 m from its face
            [0, 2, 2],  # |y| < 1: 1 m
            [0, 0, 4],  # 1 m above the top
            [3, 0, 4],  # edge: sqrt(1 + 1)
            [3, 4.5, 2],  # 1.5 from the cylinder axis: 1 m
            [3, 3, 5],  # 2 m above the cylinder's top (z 1..3)
            [4, 4, 4],  # sqrt(2) - 0.5 radially, 1 up
        ],
        dtype=float,
    )
    expected = [0, 1, 1, 1, np.sqrt(2), 1, 2, np.hypot(np.sqrt(2) - 0.5, 1)]
    np.testing.assert_allclose(w.distance(pts), expected, atol=1e-12)
    # The floor counts, and below it is inside.
    flat = solo(floor=0.0)
    np.testing.assert_allclose(flat.distance(np.array([[0, 0, 1.25], [1, 1, -0.5]])), [1.25, 0.0])
    assert flat.distance(np.array([1.0, 2.0, 3.0])).shape == ()
    assert w.distance(np.zeros((2, 5, 3))).shape == (2, 5)


def test_distance_rejects_bad_points() -> None:
    w = load_world("room")
    with pytest.raises(ValueError, match="points"):
        w.distance(np.array([[0, 0, np.nan]]))
    with pytest.raises(ValueError, match="points"):
        w.distance(np.zeros((4, 2)))


@pytest.mark.parametrize("name", ["warehouse", "room", "corridor"])
def test_distance_kernel_equals_reference(name: str) -> None:
    w = load_world(name)
    rng = np.random.default_rng(0)
    pts = rng.uniform(w.bounds_min - 1, w.bounds_max + 1, size=(3000, 3))
    boxes, cylinders = w.packed
    got = _kernels.distance(pts, boxes, cylinders, w.floor_z)
    ref = _reference.distance(pts, boxes, cylinders, w.floor_z)
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12)
    assert (ref == 0).any() and (ref > 0).any()


def test_distance_kernel_equals_reference_clutter() -> None:
    w = load_world("clutter").realize(11)
    pts = np.random.default_rng(1).uniform(w.bounds_min, w.bounds_max, size=(3000, 3))
    boxes, cylinders = w.packed
    np.testing.assert_allclose(
        _kernels.distance(pts, boxes, cylinders, w.floor_z),
        _reference.distance(pts, boxes, cylinders, w.floor_z),
        rtol=0,
        atol=1e-12,
    )
    empty = World("empty", [0, 0, 0], [1, 1, 1])
    e_boxes, e_cyl = empty.packed
    np.testing.assert_allclose(_kernels.distance(pts, e_boxes, e_cyl, 0.0), pts[:, 2])


def test_distance_agrees_with_grid() -> None:
    # A point 0.2 m from an obstacle sits in a free cell of a fine grid only if its cell misses it.
    w = load_world("warehouse")
    g = w.occupancy_grid(0.25)
    rng = np.random.default_rng(2)
    pts = rng.uniform(w.bounds_min, w.bounds_max, size=(5000, 3))
    d = w.distance(pts)
    occ = g.value_at(pts)
    assert np.all(occ[d == 0])
    assert not occ[d > np.sqrt(3) * 0.25].any()


@pytest.mark.parametrize("name", [n for n in world_names() if n != "clutter"])
def test_preset_start_and_goal_free(name: str) -> None:
    w = load_world(name)
    for p in (w.start.position, w.goal.position):
        assert w.in_bounds(p)
        assert w.distance(p) >= 1.0  # room for the hull
        g = w.occupancy_grid(0.25)
        assert not g.value_at(p)


def test_paper_wall_straight_pilot_hits_wall() -> None:
    w = load_world("paper-wall")
    xs = np.arange(0.0, 30.0, 0.05)
    line = np.stack([xs, np.zeros_like(xs), np.full_like(xs, 1.5)], axis=1)
    d = w.distance(line)
    first_contact = xs[np.argmax(d < 0.25)]
    assert 19.0 < first_contact < 20.0  # the wall, well beyond 5 m sonar range
    # The goal is nowhere near the straight line.
    assert np.min(np.linalg.norm(line - w.goal.position, axis=1)) > 3 * w.goal.radius


def test_paper_wall_follow_geometry() -> None:
    w = load_world("paper-wall-follow")
    walls = World(
        w.name, w.bounds_min - [0, 0, 100], w.bounds_max, w.boxes, w.cylinders
    )  # floor out of the way
    assert 8.0 <= walls.distance(w.start.position) <= 10.0
    # The wall runs parallel to x: a pilot following it 2 m off stays 2 m away from x = 0 to 40.
    xs = np.linspace(0, 40, 50)
    along = np.stack([xs, np.full_like(xs, 6.9), np.full_like(xs, 1.5)], axis=1)
    np.testing.assert_allclose(walls.distance(along), 2.0, atol=1e-9)
    assert w.in_bounds(along).all()


@pytest.mark.benchmark
@pytest.mark.parametrize("name", ["clutter", "warehouse"])
def test_grid_speed_benchmark(name: str) -> None:
    w = load_world(name).realize(0)
    w.occupancy_grid(0.1)
    t = time.perf_counter()
    for _ in range(10):
        g = w.occupancy_grid(0.1)
    dt = (time.perf_counter() - t) / 10
    print(f"{name} 0.1 m grid {g.shape}: {dt * 1e3:.1f} ms")
    assert dt < 0.5


@pytest.mark.benchmark
def test_distance_speed_benchmark() -> None:
    w = load_world("warehouse")
    pts = np.random.default_rng(0).uniform(w.bounds_min, w.bounds_max, size=(100_000, 3))
    w.distance(pts[:10])
    t = time.perf_counter()
    w.distance(pts)
    dt = time.perf_counter() - t
    print(f"warehouse distance, 1e5 points: {dt * 1e3:.1f} ms")
    assert dt < 1.0
