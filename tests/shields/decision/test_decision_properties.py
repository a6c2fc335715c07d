"""Property tests of the decision block (hypothesis).

1. Whatever the map, state and pilot action, the applied action is finite and in [-1, 1]^4 and
   the decision's fields are well formed.
2. The shield never commands a speed toward a known-occupied cell from which the vehicle could
   not stop short of it: along the applied velocity's own direction, ``|v| <= v_allow(d_O)``
   with ``d_O`` the volume check's distance to the first occupied cell.
3. A closer obstacle is never treated more leniently than a farther one: moving a wall ahead
   closer never lowers the threat level nor raises the applied speed toward it.
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from safeteleop_gym.occupancy_grid import CLASS_LETTERS, OccupancyGrid
from safeteleop_gym.sensors.presets import load_sensors
from safeteleop_gym.shield_info import THREAT_LEVELS as LEVELS
from safeteleop_gym.vehicle.params import QuadrotorParams
from shields.decision import DecisionBlock, DecisionConfig, _reference
from shields.decision.block import MIN_SPEED
from shields.fastslam import FREE, OCCUPIED

LAYOUT = load_sensors("paper-sim")[0]
BLOCK = DecisionBlock(LAYOUT, DecisionConfig())
CFG = BLOCK.config
VEHICLE = QuadrotorParams()
PROPS = settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
SEVERITY = {name: i for i, name in enumerate(LEVELS)}

speeds = st.one_of(st.just(0.0), st.floats(-6.0, 6.0, allow_nan=False))
finite_actions = st.lists(
    st.one_of(st.floats(-1.2, 1.2), st.sampled_from([1.0, -1.0, 0.0])), min_size=4, max_size=4
)
faulty_actions = st.lists(
    st.one_of(st.floats(-1.2, 1.2), st.sampled_from([math.nan, math.inf, -math.inf])), min_size=4, max_size=4
)
actions = st.one_of(finite_actions, finite_actions, finite_actions, faulty_actions)


@st.composite
def maps(draw):
    """Maps from cluttered to nearly empty (so that obstacles appear at every distance)."""
    res = draw(st.sampled_from([0.5, 1.0]))
    shape = (draw(st.integers(4, 20)), draw(st.integers(4, 20)), draw(st.integers(3, 6)))
    free = draw(st.sampled_from([0.6, 0.9, 0.97, 0.99]))
    unknown = draw(st.sampled_from([0.1, 0.5]))  # share of the non-free cells that are unknown
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    probs = [free, (1 - free) * unknown, (1 - free) * (1 - unknown)]
    data = rng.choice(np.array([-1, 0, 1], dtype=np.int8), size=shape, p=probs)
    origin = np.array([-0.5 * shape[0] * res, -0.5 * shape[1] * res, 0.0])
    return OccupancyGrid(data, origin, res)


@st.composite
def states(draw, grid):
    lo, hi = grid.origin, grid.upper
    p = np.array([draw(st.floats(float(a), float(b))) for a, b in zip(lo, hi, strict=True)])
    v = np.array([draw(speeds), draw(speeds), draw(st.one_of(st.just(0.0), st.floats(-2.0, 2.0)))])
    yaw = draw(st.floats(-math.pi, math.pi))
    outside = draw(st.sampled_from([-1, -1, 0]))
    return p, v, yaw, outside


def applied_velocity(action) -> np.ndarray:
    """The velocity the vehicle is asked to fly (the env's scaling and norm clip)."""
    v = np.asarray(action[:3], dtype=np.float64) * np.array(
        [CFG.max_speed, CFG.max_speed, CFG.max_vertical_speed]
    )
    h = math.hypot(v[0], v[1])
    if h > CFG.max_speed:
        v[:2] *= CFG.max_speed / h
    return v


@PROPS
@given(st.data())
def test_outputs_are_finite_and_in_bounds(data):
    grid = data.draw(maps())
    p, v, yaw, outside = data.draw(states(grid))
    action = data.draw(actions)
    d = BLOCK.decide(grid, p, v, yaw, action, outside=outside)
    a = d.applied_action
    assert a.shape == (4,) and a.dtype == np.float32
    assert np.all(np.isfinite(a)) and np.all(np.abs(a) <= 1.0)
    assert d.level in LEVELS and d.cell in CLASS_LETTERS.values()
    assert d.ttc >= 0 and not math.isnan(d.ttc) and d.distance >= 0 and not math.isnan(d.distance)
    if not np.all(np.isfinite(action)):
        assert d.fault is not None and d.overridden


@PROPS
@given(st.data())
def test_never_faster_toward_a_known_occupied_cell_than_the_stopping_bound(data):
    grid = data.draw(maps())
    p, v, yaw, outside = data.draw(states(grid))
    action = data.draw(actions)
    d = BLOCK.decide(grid, p, v, yaw, action, outside=outside)
    va = applied_velocity(d.applied_action)
    speed = float(np.linalg.norm(va))
    if speed <= MIN_SPEED:  # the block's "no motion": such a command passes as the pilot gave it
        return
    u = va / speed
    step = 0.25 * grid.resolution
    d_occ, _ = _reference.sweep(
        grid.data, grid.origin, grid.resolution, outside, p, u, 0.5 * CFG.square_side, CFG.visibility, step
    )
    # The bound from its definition, not from the block's own inverse: the hull plus margin plus
    # the stopping distance D(v) = v L + B(v) must fit in the free run ahead.
    needed = CFG.hull_radius + CFG.margin + speed * CFG.latency + VEHICLE.braking_distance(speed)
    assert needed <= d_occ + 1e-4, (speed, needed, d_occ, d.level)


@st.composite
def wall_cases(draw):
    """Clutter behind the vehicle, one motion, and a wall across +x: the wall at many distances."""
    res = 0.25
    shape = (80, 24, 12)  # x in [-4, 16), y in [-3, 3), z in [-1, 2)
    origin = np.array([-4.0, -3.0, -1.0])
    coarse = draw(st.lists(st.sampled_from([-1, -1, 0, 1]), min_size=4 * 6 * 3, max_size=4 * 6 * 3))
    data = np.full(shape, FREE, dtype=np.int8)
    # x in [-4, 0): anything, in 1 m blocks.
    data[:16] = np.kron(np.array(coarse, dtype=np.int8).reshape(4, 6, 3), np.ones((4, 4, 4), dtype=np.int8))
    p = np.array([draw(st.floats(0.0, 1.0)), draw(st.floats(-0.5, 0.5)), draw(st.floats(1.2, 1.6))])
    angle = draw(st.floats(-1.0, 1.0))  # pilot direction, horizontal, toward the wall
    u = np.array([math.cos(angle), math.sin(angle), 0.0])
    mag = draw(st.one_of(st.floats(0.05, 1.0), st.just(1.0)))
    action = (mag * u[0], mag * u[1], 0.0, draw(st.floats(-1, 1)))
    along = draw(st.one_of(st.just(0.0), st.floats(-5.0, 5.0), st.floats(3.0, 5.0)))
    return data, origin, res, p, u, along * u, action


@PROPS
@given(wall_cases())
def test_a_closer_wall_is_never_treated_more_leniently(case):
    data, origin, res, p, u, v, action = case
    prev_level, prev_toward = -1, math.inf
    # The wall comes closer, down to where the square (the hull plus lateral margin) would
    # already overlap it: nearer than that the vehicle is in contact and no rule applies.
    for face in np.arange(15.0, p[0] + 0.5 * CFG.square_side, -0.25):
        g = data.copy()
        g[int(round((face - origin[0]) / res)) :] = OCCUPIED
        d = BLOCK.decide(OccupancyGrid(g, origin, res), p, v, 0.0, action)
        level = SEVERITY[d.level]
        toward = applied_velocity(d.applied_action) @ u
        assert level >= prev_level, (face, d.level)
        assert toward <= prev_toward + 1e-5, (face, toward, prev_toward, d.level)
        prev_level, prev_toward = level, toward
