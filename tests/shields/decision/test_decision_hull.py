"""The hull volume check (``volume="hull"``): the ball swept against cell boxes, kernel and twin."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from shields.decision import _kernels, _reference
from shields.fastslam import FREE, OCCUPIED, UNKNOWN

ORIGIN = np.array([-5.0, -5.0, -1.0])
R = 0.43


def free_grid(shape=(40, 20, 10)) -> np.ndarray:
    return np.full(shape, FREE, dtype=np.int8)


def hull(data, p, u, res=0.5, radius=R, length=7.0, outside=FREE):
    u = np.asarray(u, dtype=np.float64)
    args = (
        data,
        ORIGIN,
        res,
        outside,
        np.asarray(p, dtype=np.float64),
        u / np.linalg.norm(u),
        radius,
        length,
    )
    got = _kernels.sweep_hull(*args)
    assert got == pytest.approx(_reference.sweep_hull(*args), abs=1e-12)
    return got


def test_a_wall_ahead_is_met_at_its_face_from_the_centre():
    data = free_grid()
    data[24:, :, :] = OCCUPIED  # face at x = -5 + 12 = 7
    occ, unk = hull(data, (0.3, 0.2, 1.5), (1, 0, 0))
    assert occ == pytest.approx(6.7) and unk == math.inf


def test_a_wall_alongside_is_not_in_the_way_the_square_sees_it():
    # A wall whose face (y = 1.8) is 1.2 m beside the path; on 0.5 m cells it fills y in [1.5, 2).
    data = free_grid()
    data[:, 13, :] = OCCUPIED
    p = (-4.0, 0.6, 1.25)
    assert hull(data, p, (1, 0, 0))[0] == math.inf
    # On 1 m cells it fills y in [1, 2), 0.4 m beside the path: the paper's square stops the flight.
    coarse = np.full((20, 10, 5), FREE, dtype=np.int8)
    coarse[:, 6, :] = OCCUPIED
    occ, _ = _kernels.sweep(coarse, ORIGIN, 1.0, FREE, np.array(p), np.array([1.0, 0, 0]), 0.43, 7.0, 0.25)
    assert occ < 1.0


def test_beside_within_the_radius_is_in_the_way():
    data = free_grid()
    data[20:, 12, :] = OCCUPIED  # y in [1.0, 1.5) from x = 5 on
    occ, _ = hull(data, (0.0, 0.7, 1.25), (1, 0, 0))  # 0.3 m beside: the ball reaches it
    assert occ == pytest.approx(5.0 - R + R)


def test_cells_touched_at_the_start_block_only_an_approach():
    data = free_grid()
    data[10, :, :] = OCCUPIED  # x in [0, 0.5)
    assert hull(data, (0.7, 0.0, 1.25), (-1, 0, 0))[0] == 0.0  # toward it: met at once
    assert hull(data, (0.7, 0.0, 1.25), (1, 0, 0))[0] == math.inf  # leaving it
    assert hull(data, (0.7, 0.0, 1.25), (0, 1, 0))[0] == math.inf  # along it


def test_unknown_and_outside_cells():
    data = free_grid()
    data[20, 10, 5] = UNKNOWN
    occ, unk = hull(data, (-1.0, 0.25, 1.75), (1, 0, 0))
    assert occ == math.inf and unk == pytest.approx(6.0)  # the cell holds x in [5, 5.5)
    occ, unk = hull(free_grid(), (12.0, 0.0, 1.5), (1, 0, 0), outside=UNKNOWN)  # 3 m to the edge
    assert unk == pytest.approx(3.0) and occ == math.inf


@st.composite
def hull_case(draw):
    shape = tuple(draw(st.integers(2, 9)) for _ in range(3))
    res = draw(st.sampled_from([0.25, 0.5, 1.0]))
    cells = draw(
        st.lists(
            st.sampled_from([-1, -1, -1, 0, 1]), min_size=int(np.prod(shape)), max_size=int(np.prod(shape))
        )
    )
    data = np.array(cells, dtype=np.int8).reshape(shape)
    origin = np.array([draw(st.floats(-3, 0)) for _ in range(3)])
    p = origin + np.array([draw(st.floats(0.0, 1.0)) for _ in range(3)]) * np.array(shape) * res
    axis = draw(st.sampled_from([None, 0, 1, 2]))
    if axis is None:
        u = np.array([draw(st.floats(-1, 1)) for _ in range(3)])
        if np.linalg.norm(u) < 1e-3:
            u = np.array([1.0, 0.0, 0.0])
    else:  # axis-parallel motion: the slabs' parallel case
        u = np.zeros(3)
        u[axis] = draw(st.sampled_from([-1.0, 1.0]))
    u = u / np.linalg.norm(u)
    radius = draw(st.floats(0.0, 0.6))
    length = draw(st.floats(0.1, 6.0))
    return data, origin, res, draw(st.sampled_from([-1, 0, 1])), p, u, radius, length


@settings(max_examples=200, deadline=None)
@given(hull_case())
def test_kernel_equals_reference(case):
    assert _kernels.sweep_hull(*case) == pytest.approx(_reference.sweep_hull(*case), abs=1e-9)


def test_sliding_along_a_wall_inside_the_margin_is_allowed():
    data = free_grid()
    data[10, :, :] = OCCUPIED  # x in [0, 0.5); the vehicle 0.2 m off its face
    assert hull(data, (0.7, 0.0, 1.25), (0, 1, 0))[0] == math.inf
    assert hull(data, (0.7, 0.0, 1.25), (-0.2, 1, 0))[0] < 1.0  # drifting in: in the way


def test_closest_approach_equals_reference_and_brute_force():
    rng = np.random.default_rng(3)
    for _ in range(300):
        p, lo = rng.uniform(-2, 2, 3), rng.uniform(-1, 1, 3)
        hi = lo + rng.uniform(0.1, 1.0, 3)
        u = rng.normal(size=3)
        u[rng.random(3) < 0.2] = 0.0
        if not u.any():
            u[0] = 1.0
        u /= np.linalg.norm(u)
        got = _kernels.closest_approach(p, u, 0.0, 3.0, lo, hi)
        assert got == pytest.approx(_reference.closest_approach(p, u, 0.0, 3.0, lo, hi), abs=1e-12)
        ts = np.linspace(0.0, 3.0, 3001)
        brute = min(_kernels.box_distance(p + t * u, lo, hi) for t in ts)
        assert got <= brute + 1e-12 and got >= brute - 3e-3


def test_the_cell_holding_the_centre_does_not_blind_the_check():
    data = free_grid()
    data[10, 10, 5] = OCCUPIED  # the vehicle's own cell (an estimate inside an obstacle's cell)
    data[14, 10, 5] = OCCUPIED  # and a pillar's cell 1.8 m ahead
    occ, _ = hull(data, (0.2, 0.2, 1.7), (1, 0, 0))
    assert occ == pytest.approx(2.0 - 0.2)
