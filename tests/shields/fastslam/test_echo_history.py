"""Echo attribution across two poses (``echo_consistency``): a wall flown along marks no cell in
front of it; a wall met head-on is attributed as the paper attributes it; the kernel equals its
numpy twin."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_fastslam_sim import AXES, BoxWorld, make_layout, sense

from shields.fastslam import FastSLAM, _echo_kernels
from shields.fastslam.cone import layout_rays
from shields.fastslam.echo_history import HISTORY, EchoHistory, judge_and_record_reference

# A wall whose face is y = 1.2 beside a path along +x at y = 0, height 1.5 m.
WALL_ALONG = BoxWorld([((-5.0, 1.2, 0.0), (30.0, 1.4, 4.0))], floor_z=0.0)
WALL_AHEAD = BoxWorld([((6.0, -5.0, 0.0), (6.2, 5.0, 4.0))], floor_z=0.0)
YAW = math.radians(9.0)  # the cones turned toward the wall, as active perception turns them


def _history(layout, rays, tolerance=0.15, baseline=0.5):
    return EchoHistory(layout.fov, layout.max_range, rays.shape[1], tolerance, baseline)


def _fly(world, layout, rays, xs, yaw=YAW):
    """Readings along x at y = 0, z = 1.5; returns the history's verdicts of the front sonar."""
    hist = _history(layout, rays)
    c, s = math.cos(yaw), math.sin(yaw)
    r = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    verdicts = []
    for i, x in enumerate(xs):
        pos = np.array([x, 0.0, 1.5])
        frame = sense(world, layout, pos, (0.0, 0.0, yaw), rays=rays, t=0.05 * i)
        verdicts.append(
            hist.update(frame.sonar_range, frame.sonar_status, pos + layout.positions @ r.T, rays @ r.T)[
                0
            ].copy()
        )
    return verdicts


def test_along_a_wall_the_boresight_is_ruled_out_and_head_on_nothing_is():
    layout = make_layout(AXES, fov_deg=30.0, max_range=5.0)
    rays = layout_rays(layout, 2)
    xs = np.arange(0.0, 3.0, 0.1)
    along = _fly(WALL_ALONG, layout, rays, xs)
    assert not along[0].any()  # no earlier pose: the paper's attribution
    assert all(v[0] for v in along[6:])  # a cell on: the boresight's point stayed as the range did not
    head_on = _fly(WALL_AHEAD, layout, rays, xs, yaw=0.0)
    assert not any(v.any() for v in head_on)  # every earlier point is where the reading puts it


@pytest.mark.parametrize("consistency", [None, 0.15], ids=["paper", "two-poses"])
def test_a_wall_flown_along_leaves_no_occupied_cell_in_front_of_it(consistency):
    layout = make_layout(AXES, fov_deg=30.0, max_range=5.0)
    slam = FastSLAM(
        layout,
        num_particles=1,
        resolution=0.5,
        seed=0,
        cone_rings=2,
        grid_offset=(0.25, 0.25, 0.0),
        velocity_time_constant=1e-3,
        velocity_noise=0.0,
        position_noise=0.0,
        echo_consistency=consistency,
    )
    slam.reset((0.0, 0.0, 1.5), yaw=YAW)
    rays = layout_rays(layout, 2)
    x = np.zeros(3) + [0.0, 0.0, 1.5]
    for i in range(120):  # 12 m at 2 m/s
        x = x + [0.1, 0.0, 0.0]
        slam.update(
            sense(WALL_ALONG, layout, x, (0.0, 0.0, YAW), rays=rays, t=0.05 * i), (2.0, 0, 0, 0), 0.05
        )
    grid = slam.map_classes()
    lo = np.asarray(grid.origin)
    idx = np.argwhere(grid.data == 1)
    centres = lo + (idx + 0.5) * grid.resolution
    # In front of the wall: cells wholly off its face (y < 1.2 - a cell), above the floor.
    front = (centres[:, 1] + 0.25 < 1.2 - 0.25) & (centres[:, 2] > 0.5) & (centres[:, 0] > 1.0)
    wall = (centres[:, 1] > 0.9) & (centres[:, 2] > 0.5)
    assert wall.sum() >= 10  # the side sonar maps the wall either way
    if consistency is None:
        assert front.sum() >= 3  # failing first: the paper's attribution puts echoes in front of it
    else:
        assert front.sum() == 0, centres[front]


def _twin_state(hist):
    return [hist._origin.copy(), hist._dirs.copy(), hist._range.copy(), hist._count.copy()]


@pytest.mark.parametrize("seed", range(3))
def test_kernel_equals_reference_on_a_noisy_weaving_flight(seed):
    """Verdicts and the recorded history of :func:`_echo_kernels.judge_and_record` equal the numpy
    twin's frame by frame, along and toward walls, with range noise, dropouts and age."""
    layout = make_layout(AXES, fov_deg=30.0, max_range=5.0)
    rays = layout_rays(layout, 2)
    world = BoxWorld(WALL_ALONG.boxes + WALL_AHEAD.boxes, floor_z=0.0)
    hist = _history(layout, rays)
    twin = _twin_state(hist)
    refuted = np.zeros_like(hist.refuted)
    rng = np.random.default_rng(seed)
    judged = 0
    for i in range(3 * HISTORY):  # more frames than the ring holds: its slots wrap
        t = 0.05 * i
        pos = np.array([0.08 * i, 0.4 * math.sin(0.3 * i), 1.5 + 0.1 * math.sin(0.2 * i)])
        yaw = YAW * math.cos(0.15 * i)
        frame = sense(world, layout, pos, (0.0, 0.0, yaw), rays=rays, noise=0.02, rng=rng, t=t)
        status = frame.sonar_status.copy()
        status[rng.random(layout.n) < 0.1] = 2  # dropouts: INVALID readings are neither judged nor kept
        c, s_ = math.cos(yaw), math.sin(yaw)
        r = np.array([[c, -s_, 0.0], [s_, c, 0.0], [0.0, 0.0, 1.0]])
        origins, dirs = pos + layout.positions @ r.T, rays @ r.T
        age = rng.uniform(0.0, 0.05, layout.n) if i % 2 else 0.01
        got = hist.update(frame.sonar_range, status, origins, dirs, age).copy()
        tolerance = hist.tolerance + np.broadcast_to(np.asarray(age, dtype=np.float64), layout.n)
        judge_and_record_reference(
            frame.sonar_range, status, origins, dirs, tolerance, *twin,
            hist._cos_half, hist._max_range, hist.baseline, refuted,
        )  # fmt: skip
        np.testing.assert_array_equal(got, refuted)
        for a, b in zip(_twin_state(hist), twin, strict=True):
            np.testing.assert_array_equal(a, b)
        judged += int(refuted.any())
    assert judged >= 5  # the flight does refute rays: the verdicts compared are not all False


def test_kernel_equals_reference_on_random_histories():
    """Random rings (origins a baseline apart or not, ranges, rays) judged by both: same verdicts."""
    rng = np.random.default_rng(7)
    n_sonars, n_rays = 4, 7
    disagreements = refutations = 0
    for _ in range(200):
        count = rng.integers(0, 2 * HISTORY, n_sonars)
        hist_origin = rng.uniform(-1.0, 1.0, (n_sonars, HISTORY, 3))
        hist_dirs = rng.normal(size=(n_sonars, HISTORY, n_rays, 3))
        hist_dirs /= np.linalg.norm(hist_dirs, axis=3, keepdims=True)
        hist_range = rng.uniform(0.2, 4.0, (n_sonars, HISTORY))
        origins = rng.uniform(-1.0, 1.0, (n_sonars, 3))
        dirs = hist_dirs[:, 0] + rng.normal(scale=0.2, size=(n_sonars, n_rays, 3))
        z = rng.uniform(0.1, 5.0, n_sonars)
        z[rng.random(n_sonars) < 0.1] = np.nan
        status = rng.choice(np.int8([0, 0, 0, 1, 2]), n_sonars)
        tolerance = rng.uniform(0.05, 0.6, n_sonars)
        cos_half, max_range = np.cos(rng.uniform(0.2, 0.8, n_sonars)), rng.uniform(3.0, 5.0, n_sonars)
        out = []
        for fn in (_echo_kernels.judge_and_record, judge_and_record_reference):
            state = [hist_origin.copy(), hist_dirs.copy(), hist_range.copy(), count.copy()]
            refuted = np.zeros((n_sonars, n_rays), dtype=np.bool_)
            fn(z, status, origins, dirs, tolerance, *state, cos_half, max_range, 0.5, refuted)
            out.append([refuted, *state])
        for a, b in zip(*out, strict=True):
            disagreements += int(not np.array_equal(a, b, equal_nan=a.dtype.kind == "f"))
        refutations += int(out[1][0].any())
    assert disagreements == 0
    assert refutations >= 20


def test_inputs_of_the_wrong_shape_are_one_clear_error():
    layout = make_layout(AXES, fov_deg=30.0, max_range=5.0)
    rays = layout_rays(layout, 2)
    hist = _history(layout, rays)
    z, status = np.full(layout.n, 2.0), np.zeros(layout.n, dtype=np.int8)
    origins = np.zeros((layout.n, 3))
    with pytest.raises(ValueError, match="rays"):
        hist.update(z, status, origins, rays[:, :1])  # one ray per cone instead of 19
    with pytest.raises(ValueError, match="ranges"):
        hist.update(z[:-1], status, origins, rays)
