"""Volume check (paper Fig. 4): the numba kernel, its numpy twin, and hand-built maps."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from safeteleop_gym.occupancy_grid import OccupancyGrid
from shields.decision import _kernels, _reference
from shields.decision.volume_check import VolumeHit, check_volume
from shields.fastslam import FREE, OCCUPIED, UNKNOWN

ORIGIN = np.array([-5.0, -5.0, -1.0])


def free_grid(shape=(20, 10, 5), res=1.0) -> np.ndarray:
    return np.full(shape, FREE, dtype=np.int8)


def grid(data, origin=ORIGIN, res=1.0) -> OccupancyGrid:
    return OccupancyGrid(np.ascontiguousarray(data), origin, res)


def test_wall_ahead_distance_is_exact_to_the_bisection():
    data = free_grid()
    data[12:, :, :] = OCCUPIED  # face at x = -5 + 12 = 7
    hit = check_volume(grid(data), (0.3, 0.2, 1.5), (1, 0, 0), side=0.8, length=10.0)
    assert hit.occupied == pytest.approx(6.7, abs=0.25 / 2**_kernels.BISECTIONS + 1e-9)
    assert hit.occupied <= 6.7  # the reported distance never exceeds the true one
    assert hit.unknown == math.inf
    assert hit.cell == "O" and hit.distance == hit.occupied


def test_nothing_within_the_visibility_bound():
    data = free_grid()
    data[12:, :, :] = OCCUPIED
    hit = check_volume(grid(data), (0.3, 0.2, 1.5), (1, 0, 0), side=0.8, length=5.0)
    assert hit == VolumeHit(math.inf, math.inf) and hit.cell == "F"


def test_square_side_decides_what_is_beside_the_path():
    data = free_grid()
    data[:, 7, 2] = OCCUPIED  # a rail of cells y in [2, 3) along x at flight height
    g = grid(data)
    near = check_volume(g, (-4.0, 1.5, 1.5), (1, 0, 0), side=1.2, length=8.0)  # reaches y = 2.1
    clear = check_volume(g, (-4.0, 1.5, 1.5), (1, 0, 0), side=0.8, length=8.0)  # reaches y = 1.9
    # The rail cell beside the vehicle is already under the square (not "in the way"); the next
    # one is met at its face, 1 m on.
    assert near.occupied == pytest.approx(1.0, abs=0.01) and near.occupied <= 1.0
    assert clear.occupied == math.inf


def test_cells_under_the_footprint_do_not_block_leaving_them():
    data = free_grid()
    data[10, :, :] = OCCUPIED  # slab x in [5, 6)
    g = grid(data)
    close = (4.8, 0.0, 1.5)
    assert check_volume(g, close, (1, 0, 0), side=0.8, length=5.0).occupied == pytest.approx(0.2, abs=0.01)
    assert check_volume(g, close, (-1, 0, 0), side=0.8, length=5.0).occupied == math.inf
    # From inside the slab (an estimate that drifted into a wall) the vehicle can leave either
    # way; a second slab behind it is met at its face.
    data[11, :, :] = OCCUPIED
    inside = grid(data)
    assert check_volume(inside, (5.2, 0.0, 1.5), (-1, 0, 0), side=0.8, length=5.0).occupied == math.inf
    assert check_volume(inside, (5.2, 0.0, 1.5), (1, 0, 0), side=0.8, length=5.0).occupied == pytest.approx(
        0.8, abs=0.01
    )
    # Along the wall the square is inside: blocked at the next wall cell's face (y = 1).
    assert check_volume(inside, (5.2, 0.0, 1.5), (0, 1, 0), side=0.8, length=5.0).occupied == pytest.approx(
        1.0, abs=0.01
    )


def test_unknown_and_outside_cells():
    data = free_grid()
    data[9, :, :] = UNKNOWN  # x in [4, 5)
    data[14, :, :] = OCCUPIED  # x in [9, 10)
    g = grid(data)
    hit = check_volume(g, (0.5, 0.0, 1.5), (1, 0, 0), side=0.6, length=12.0)
    assert hit.unknown == pytest.approx(3.5, abs=0.01) and hit.occupied == pytest.approx(8.5, abs=0.01)
    assert hit.cell == "U" and hit.obstacle(unknown_threshold=3.0) == hit.occupied
    assert hit.obstacle(unknown_threshold=4.0) == hit.unknown
    # Beyond the grid (x >= 15): the outside class.
    small = grid(free_grid())
    far = check_volume(small, (10.0, 0.0, 1.5), (1, 0, 0), side=0.6, length=8.0, outside=int(UNKNOWN))
    assert far.unknown == pytest.approx(5.0, abs=0.01)  # the grid ends at x = 15
    assert check_volume(
        small, (10.0, 0.0, 1.5), (1, 0, 0), side=0.6, length=8.0, outside=int(FREE)
    ) == VolumeHit(math.inf, math.inf)


def test_diagonal_and_vertical_directions():
    data = free_grid()
    data[:, :, 0] = OCCUPIED  # the floor, z in [-1, 0)
    g = grid(data)
    down = check_volume(g, (0.0, 0.0, 1.5), (0, 0, -1), side=0.6, length=5.0)
    assert down.occupied == pytest.approx(1.5, abs=0.01)
    data = free_grid((20, 20, 5))
    data[10, 5:, :] = OCCUPIED  # x in [5, 6) for y >= 0
    diag = check_volume(grid(data), (0.0, 0.0, 1.5), (1, 1, 0), side=0.0, length=20.0)
    assert diag.occupied == pytest.approx(5.0 * math.sqrt(2), abs=0.01)


def test_validation_names_the_field():
    g = grid(free_grid())
    with pytest.raises(ValueError, match="direction"):
        check_volume(g, (0, 0, 1), (0, 0, 0), 0.6, 5.0)
    with pytest.raises(ValueError, match="position"):
        check_volume(g, (0, math.nan, 1), (1, 0, 0), 0.6, 5.0)
    with pytest.raises(ValueError, match="length"):
        check_volume(g, (0, 0, 1), (1, 0, 0), 0.6, 0.0)
    with pytest.raises(ValueError, match="grid.data"):
        check_volume(OccupancyGrid(np.zeros((2, 2, 2), bool), ORIGIN, 1.0), (0, 0, 1), (1, 0, 0), 0.6, 5.0)


@st.composite
def sweep_case(draw):
    shape = tuple(draw(st.integers(2, 9)) for _ in range(3))
    res = draw(st.sampled_from([0.25, 0.5, 1.0]))
    cells = draw(
        st.lists(
            st.sampled_from([-1, -1, -1, 0, 1]), min_size=int(np.prod(shape)), max_size=int(np.prod(shape))
        )
    )
    data = np.array(cells, dtype=np.int8).reshape(shape)
    origin = np.array([draw(st.floats(-3, 0)) for _ in range(3)])
    extent = np.array(shape) * res
    p = origin + np.array([draw(st.floats(0.0, 1.0)) for _ in range(3)]) * extent
    u = np.array([draw(st.floats(-1, 1)) for _ in range(3)])
    if np.linalg.norm(u) < 1e-3:
        u = np.array([1.0, 0.0, 0.0])
    u = u / np.linalg.norm(u)
    half = draw(st.floats(0.0, 0.6))
    length = draw(st.floats(0.1, 6.0))
    outside = draw(st.sampled_from([-1, 0, 1]))
    return data, origin, res, outside, p, u, half, length, res / 4


@settings(max_examples=150, deadline=None)
@given(sweep_case())
def test_kernel_equals_reference(case):
    data, origin, res, outside, p, u, half, length, step = case
    got = _kernels.sweep(data, origin, res, outside, p, u, half, length, step)
    want = _reference.sweep(data, origin, res, outside, p, u, half, length, step)
    assert got == pytest.approx(want, abs=1e-9)


def test_lateral_helpers_equal_reference():
    for u in ([1, 0, 0], [0.3, -0.4, 0.866], [0, 0, 1], [0, 0, -1]):
        u = np.array(u, float) / np.linalg.norm(u)
        e1, e2 = _reference.lateral_axes(u)
        k = _kernels.lateral_axes(*u)
        assert np.allclose(k[:3], e1) and np.allclose(k[3:], e2)
        assert abs(e1 @ u) < 1e-12 and abs(e2 @ u) < 1e-12 and abs(e1 @ e2) < 1e-12
    for h, r in ((0.0, 1.0), (0.43, 1.0), (0.43, 0.25)):
        assert np.allclose(_kernels.lattice(h, r), _reference.lattice(h, r))
        if h > 0:
            assert np.max(np.diff(_reference.lattice(h, r))) <= 0.5 * r + 1e-12


def test_a_footprint_cell_the_motion_approaches_is_in_the_way():
    # A pillar cell x in [0, 1), y in [1, 2) beside a vehicle at y = 0.7, 0.3 m from its face.
    # Flying along +x with a slight drift toward it, the square (half side 0.43, perpendicular to
    # the motion) already overlaps the cell at slide 0: it is met at once (before, it was ignored
    # and no later slide met it again). Running along it or leaving it is free; straight toward
    # it the square meets the face 0.3 m on, as before.
    data = free_grid()
    data[5, 6, :] = OCCUPIED
    g = grid(data)
    p = (0.5, 0.7, 1.5)
    drift = check_volume(g, p, (1, 0.2, 0), side=0.86, length=5.0)
    assert drift.occupied == 0.0 and drift.cell == "O" and drift.distance == 0.0
    assert check_volume(g, p, (1, 0, 0), side=0.86, length=5.0).occupied == math.inf
    assert check_volume(g, p, (1, -0.2, 0), side=0.86, length=5.0).occupied == math.inf
    assert check_volume(g, p, (0, -1, 0), side=0.86, length=5.0).occupied == math.inf
    toward = check_volume(g, p, (0, 1, 0), side=0.86, length=5.0).occupied
    assert toward == pytest.approx(0.3, abs=0.01) and toward <= 0.3
    # Unknown cells follow the same rule (they count within TH).
    data[5, 6, :] = UNKNOWN
    assert check_volume(grid(data), p, (1, 0.2, 0), side=0.86, length=5.0).unknown == 0.0
    # Kernel and twin agree on it.
    for u in ((1, 0.2, 0), (1, 0, 0), (0, 1, 0), (-1, -0.2, 0)):
        un = np.asarray(u, float) / np.linalg.norm(u)
        args = (data, ORIGIN, 1.0, int(UNKNOWN), np.array(p), un, 0.43, 5.0, 0.25)
        assert _kernels.sweep(*args) == _reference.sweep(*args)
