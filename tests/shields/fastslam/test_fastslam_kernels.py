"""FastSLAM kernels equal their numpy references, and the tile maps keep their books."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_fastslam_sim import AXES, make_layout, room, sense

from shields.fastslam import FastSLAM
from shields.fastslam import _kernels as K
from shields.fastslam import reference as R
from shields.fastslam.tile_map import TileMap, keys_to_cells

SHAPE = (32, 24, 16)
TILES = np.array([n // K.TILE for n in SHAPE])
ORIGIN = np.array([-4.0, -3.0, -0.5])


def kernel_traverse(o, d, length, res=0.25, shape=SHAPE, origin=ORIGIN):
    m = K.max_cells_per_ray(max(length, 1e-9), res) + 4
    keys = np.zeros(m, dtype=np.int64)
    t = np.zeros(m)
    n, t_exit = K.traverse(*o, *d, length, *origin, res, *shape, keys, t)
    return keys_to_cells(keys[:n], np.array(shape) // K.TILE), t[:n], t_exit


def random_rays(rng, n):
    o = rng.uniform(ORIGIN + 0.01, ORIGIN + np.array(SHAPE) * 0.25 - 0.01, (n, 3))
    d = rng.normal(size=(n, 3))
    # Some axis-parallel and planar rays, where the DDA leans on inf.
    d[: n // 8, 1:] = 0.0
    d[n // 8 : n // 4, 2] = 0.0
    d /= np.linalg.norm(d, axis=1)[:, None]
    return o, d


def test_traverse_equals_reference_on_random_rays():
    rng = np.random.default_rng(0)
    o, d = random_rays(rng, 300)
    lengths = rng.uniform(0.0, 6.0, len(o))
    for oi, di, li in zip(o, d, lengths, strict=True):
        cells, t, t_exit = kernel_traverse(oi, di, li)
        rc, rt, rexit = R.traverse(oi, di, li, ORIGIN, 0.25, SHAPE)
        np.testing.assert_array_equal(cells, rc)
        np.testing.assert_array_equal(t, rt)
        assert t_exit == rexit


@pytest.mark.parametrize(
    "origin, direction",
    [
        ((0.125, 0.125, 1.125), (1.0, 1.0, 0.0)),  # through cell edges: two axes step at once
        ((0.125, 0.125, 1.125), (-1.0, -1.0, -1.0)),  # through cell corners
        ((0.0, 0.0, 1.0), (1.0, 0.0, 0.0)),  # starting on a face
        ((0.1, 0.2, 1.3), (0.0, 0.0, -1.0)),  # straight down, out of the grid
        ((3.9, 2.9, 3.4), (1.0, 0.3, 0.2)),  # leaves the grid at once
    ],
)
def test_traverse_equals_reference_in_corner_cases(origin, direction):
    d = np.asarray(direction) / np.linalg.norm(direction)
    cells, t, t_exit = kernel_traverse(origin, d, 5.0)
    rc, rt, rexit = R.traverse(origin, d, 5.0, ORIGIN, 0.25, SHAPE)
    np.testing.assert_array_equal(cells, rc)
    np.testing.assert_array_equal(t, rt)
    assert t_exit == rexit


def test_traverse_visits_a_connected_path_from_the_origin_cell():
    rng = np.random.default_rng(1)
    o, d = random_rays(rng, 100)
    for oi, di in zip(o, d, strict=True):
        cells, t, t_exit = kernel_traverse(oi, di, 4.0)
        np.testing.assert_array_equal(cells[0], np.floor((oi - ORIGIN) / 0.25))
        assert t[0] == 0.0 and np.all(np.diff(t) > 0) and np.all(t < 4.0)
        steps = np.abs(np.diff(cells, axis=0))
        assert np.all(steps.max(axis=1) == 1)
        # Each entry point lies on the boundary of the cell it enters.
        mid = oi + 0.5 * (t + np.append(t[1:], min(t_exit, 4.0)))[:, None] * di
        np.testing.assert_array_equal(np.floor((mid - ORIGIN) / 0.25), cells)
        assert (
            t_exit >= 4.0
            or np.any(np.floor((oi + (t_exit + 1e-9) * di - ORIGIN) / 0.25) < 0)
            or np.any(np.floor((oi + (t_exit + 1e-9) * di - ORIGIN) / 0.25) >= SHAPE)
        )


def test_traverse_from_outside_the_grid_visits_nothing():
    cells, t, _ = kernel_traverse((-10.0, 0.0, 1.0), (1.0, 0.0, 0.0), 20.0)
    assert len(cells) == 0


def test_cell_keys_round_trip():
    rng = np.random.default_rng(2)
    cells = rng.integers(0, SHAPE, (200, 3))
    keys = np.array([K.cell_key(*c, TILES[1], TILES[2]) for c in cells])
    np.testing.assert_array_equal(keys_to_cells(keys, TILES), cells)
    assert len(np.unique(keys)) == len(np.unique(cells, axis=0))


def test_predict_command_equals_reference():
    rng = np.random.default_rng(3)
    pos, vel, noise = rng.normal(size=(7, 3)), rng.normal(size=(7, 3)), rng.normal(size=(7, 6))
    control = np.array([1.0, -0.5, 0.2])
    vn, pn = np.array([0.3, 0.3, 0.1]), np.array([0.05, 0.02, 0.0])
    rp, rv = R.predict_command(pos, vel, control, 0.05, 0.46, vn, pn, noise)
    K.predict_command(pos, vel, control, 0.05, 0.46, vn, pn, noise)
    np.testing.assert_array_equal(pos, rp)
    np.testing.assert_array_equal(vel, rv)


def test_predict_random_walk_equals_reference():
    rng = np.random.default_rng(4)
    pos, vel, noise = rng.normal(size=(7, 3)), np.zeros((7, 3)), rng.normal(size=(7, 6))
    sigma = np.array([0.3, 0.3, 0.0])
    rp, rv = R.predict_random_walk(pos, vel, 0.05, sigma, noise)
    K.predict_random_walk(pos, vel, 0.05, sigma, noise)
    np.testing.assert_array_equal(pos, rp)
    np.testing.assert_array_equal(vel, rv)


def _fp(**kw):
    fp = np.zeros(K.FP_SIZE)
    fp[K.FP_RES] = kw.get("res", 0.25)
    fp[K.FP_HIT], fp[K.FP_MISS], fp[K.FP_LO], fp[K.FP_HI] = 0.85, -0.4, -2.0, 3.5
    fp[K.FP_SIGMA_DIST] = kw.get("sigma_dist", 0.5)
    fp[K.FP_SIGMA_ALT] = 0.5
    fp[K.FP_GROUND_Z] = kw.get("ground_z", 0.0)
    fp[K.FP_ECHO_MARGIN] = kw.get("margin", 0.05)
    fp[K.FP_CLEAR_COVERED] = float(kw.get("covered", False))
    fp[K.FP_COVER_HALF_ANGLE] = math.radians(15.0)
    fp[K.FP_DETECTION_RANGE] = kw.get("detection", math.inf)
    fp[K.FP_NO_ECHO_RINGS] = kw.get("no_echo_rings", math.inf)
    return fp


def _random_dense(rng):
    dense = np.zeros(SHAPE, dtype=np.float32)
    mask = rng.random(SHAPE) < 0.3
    dense[mask] = rng.choice(np.float32([-2.0, -0.4, -0.8, 0.45, 0.85, 3.5]), mask.sum())
    dense[:8, :8, :8] = 0.0  # one tile never written
    return dense


@pytest.mark.parametrize("refute", [0.0, 0.5, 1.0], ids=["no-ray-refuted", "half-refuted", "all-refuted"])
@pytest.mark.parametrize("no_echo_rings", [math.inf, 0.0], ids=["every-ring", "core-ring"])
@pytest.mark.parametrize("detection", [math.inf, 1.5])
@pytest.mark.parametrize("covered", [0, 1, 2], ids=["any", "covered", "centre"])
@pytest.mark.parametrize("seed", range(6))
def test_observe_particle_equals_reference_and_copies_on_write(
    seed, covered, detection, refute, no_echo_rings
):
    rng = np.random.default_rng(seed)
    res = 0.25
    layout = make_layout(fov_deg=30.0, max_range=3.0)
    rays = R.rotate(R.rotation(0.1, -0.05, 0.7), np.stack([_cone(d, 1) for d in layout.directions]))
    offs = R.rotate(R.rotation(0.1, -0.05, 0.7), layout.positions + rng.normal(0, 0.1, (6, 3)))
    n_rays = rays.shape[1]
    maps = TileMap(2, SHAPE, capacity=64)
    dense = _random_dense(rng)
    maps.set_log_odds(0, dense)
    maps.share(1, 0)  # particle 1 shares every tile: particle 0's writes must copy them
    ranges = rng.uniform(0.0, 3.0, 6)
    codes = rng.choice(np.int8([K.ECHO, K.NO_ECHO, K.SKIP]), 6, p=[0.6, 0.3, 0.1]).astype(np.int8)
    ranges[codes != K.ECHO] = 3.0
    pos = np.array([rng.uniform(-3.0, 3.0, 3) * [1, 0.8, 0.3] + [0, 0, 1.5]])
    fp = _fp(
        res=res,
        ground_z=float(rng.uniform(-0.5, 0.5)),
        margin=float(rng.choice([0.0, 0.05, 0.3])),
        covered=covered,
        detection=detection,
        no_echo_rings=no_echo_rings,
    )
    altitude = float(rng.uniform(0.5, 2.0))

    m = K.max_cells_per_ray(3.0 + 0.3 + res, res)
    buf = (
        np.zeros((6, n_rays, m), dtype=np.int64),
        np.zeros((6, n_rays, m)),
        np.zeros((6, n_rays), dtype=np.int64),
        np.zeros((6, n_rays)),
        np.zeros(1, dtype=np.int64),
    )
    maps.grow(6 * n_rays * K.max_tiles_per_ray(3.5, res))
    refuted = rng.random((6, n_rays)) < refute
    ll = K.observe_particle(
        0,
        pos,
        maps.tables,
        maps.pool,
        K.seen_table(n_rays, m),
        maps.refcount,
        maps.free_stack,
        maps.free_top,
        ORIGIN,
        np.array(SHAPE),
        res,
        rays,
        offs,
        np.full(6, 3.0),
        ranges,
        codes,
        altitude,
        fp,
        True,
        *buf,
        refuted,
    )
    expected = dense.copy()
    rll = R.observe_particle(
        expected, pos[0], ORIGIN, res, rays, offs, np.full(6, 3.0), ranges, codes, altitude, fp, True, refuted
    )
    assert ll == pytest.approx(rll, rel=1e-12, abs=1e-12)
    np.testing.assert_array_equal(maps.log_odds(0), expected)
    np.testing.assert_array_equal(maps.log_odds(1), dense)  # the sharer's map is untouched
    maps.check()
    assert not np.array_equal(expected, dense) or not np.any(codes != K.SKIP)


def _cone(direction, rings):
    from shields.fastslam.cone import cone_directions

    return cone_directions(direction, math.radians(30.0), rings)


def test_low_variance_resampling_equals_reference_and_keeps_the_weights():
    rng = np.random.default_rng(5)
    for n in (1, 2, 10, 37, 100):
        for _ in range(20):
            logw = rng.normal(0.0, 3.0, n)
            logw[rng.random(n) < 0.2] = -np.inf  # particles of weight zero are never drawn
            if not np.isfinite(logw).any():
                logw[0] = 0.0
            logw -= logw.max()
            u0 = rng.random() / n
            idx = K.low_variance_indices(logw, u0)
            np.testing.assert_array_equal(idx, R.low_variance_indices(logw, u0))
            w = np.exp(logw) / np.exp(logw).sum()
            counts = np.bincount(idx, minlength=n)
            # Systematic resampling: each particle is drawn floor(N w) or ceil(N w) times.
            assert np.all(counts >= np.floor(n * w - 1e-9)) and np.all(counts <= np.ceil(n * w + 1e-9))
            assert np.all(counts[w == 0] == 0)
            src = K.resample_assignment(idx)
            np.testing.assert_array_equal(src, R.resample_assignment(idx))
            np.testing.assert_array_equal(np.sort(src), np.sort(idx))
            survivors = counts > 0
            np.testing.assert_array_equal(src[survivors], np.flatnonzero(survivors))


def test_low_variance_resampling_survives_a_cumulative_sum_short_of_one():
    logw = np.log(np.full(10, 0.1 - 1e-17))  # sums to a hair below one
    idx = K.low_variance_indices(logw, 0.1 - 1e-12)
    assert idx.max() == 9 and np.all(np.bincount(idx) == 1)


def test_weight_normalisation_and_best_particle():
    logw = np.array([-1000.0, -1001.0, -999.0, -999.0])
    ref, n_eff = R.normalise_log_weights(logw)
    got = logw.copy()
    assert K.normalise_log_weights(got) == pytest.approx(n_eff)
    np.testing.assert_array_equal(got, ref)
    assert K.best_particle(got, 3) == 3 and K.best_particle(got, 0) == 2
    assert K.best_particle(got, 3) == R.best_particle(got, 3)


def test_gather_window_equals_dense_slices():
    rng = np.random.default_rng(6)
    maps = TileMap(1, SHAPE, capacity=8)
    dense = _random_dense(rng)
    maps.set_log_odds(0, dense)
    padded = np.zeros(np.array(SHAPE) + 20, dtype=np.float32)
    padded[10:-10, 10:-10, 10:-10] = dense
    for lo in [(0, 0, 0), (-5, 3, 2), (20, 15, 10), (30, -9, 14), (-30, 0, 0)]:
        shape = (9, 7, 5)
        got = maps.log_odds(0, lo, shape)
        a = np.array(lo) + 10
        want = padded[a[0] : a[0] + 9, a[1] : a[1] + 7, a[2] : a[2] + 5] if np.all(a >= 0) else None
        if want is not None and want.shape == shape:
            np.testing.assert_array_equal(got, want)
            np.testing.assert_array_equal(maps.classes(0, lo, shape), np.sign(want).astype(np.int8))
        else:
            assert not got.any()


def test_filter_step_equals_the_reference_filter_over_a_flight():
    """FastSLAM (tiles, numba) and the reference filter (dense maps, numpy) stay equal step by step,
    through resampling; the tile books stay consistent."""
    world = room()
    layout = make_layout(AXES, fov_deg=30.0, max_range=3.0)
    n, res, seed = 6, 0.5, 11
    kw = dict(
        map_size=(12.0, 8.0, 4.0),
        sigma_dist=0.15,
        sigma_alt=0.3,
        cone_rings=1,
        ground_z=0.0,
        velocity_noise=0.3,
        position_noise=0.05,
    )
    slam = FastSLAM(layout, num_particles=n, resolution=res, seed=seed, **kw)
    start = np.array([0.25, 0.25, 1.25])
    slam.reset(start)
    rng = np.random.default_rng(seed)  # the filter's own draws, replayed
    state = {
        "pos": np.tile(start, (n, 1)),
        "vel": np.zeros((n, 3)),
        "logw": np.zeros(n),
        "best": 0,
        "maps": [np.zeros(slam.shape, dtype=np.float32) for _ in range(n)],
    }
    x = start.copy()
    resamples = 0
    for i in range(40):
        u = np.array([0.8 * math.cos(0.1 * i), 0.6 * math.sin(0.13 * i), 0.1 * math.sin(0.2 * i)])
        x = x + u * 0.05
        att = (0.05 * math.sin(0.3 * i), -0.04, 0.1 * i)
        frame = sense(world, layout, x, att, noise=0.02, rng=np.random.default_rng(i), t=0.05 * i)
        if i == 7:  # a dropout and a NaN echo on the way
            st = frame.sonar_status.copy()
            r = frame.sonar_range.copy()
            st[1], st[2], r[2] = 2, 0, np.nan
            frame = type(frame)(frame.t, r, st, frame.altitude, frame.attitude, frame.velocity, layout)
        slam.update(frame, (*u, 0.0), 0.05)
        noise = rng.standard_normal((n, 6))
        u0 = rng.random() / n
        resamples += R.filter_step(
            state,
            u,
            0.05,
            noise,
            u0,
            slam.grid_origin,
            slam._dirs_body,
            slam._offs_body,
            slam._max_range,
            frame.sonar_range,
            frame.sonar_status,
            frame.attitude,
            frame.altitude,
            slam._fp,
            K.COMMAND,
            True,
        )
        np.testing.assert_allclose(slam.particles, state["pos"], rtol=0, atol=1e-12)
        np.testing.assert_allclose(slam.particle_velocities, state["vel"], rtol=0, atol=1e-12)
        np.testing.assert_allclose(slam._logw, state["logw"], rtol=1e-9, atol=1e-9)
        assert slam.best_index == state["best"]
        for p in range(n):
            np.testing.assert_array_equal(slam.maps.log_odds(p), state["maps"][p], err_msg=f"step {i}, {p}")
        slam.maps.check()
    assert resamples >= 3 and slam.resample_count == resamples


@pytest.mark.parametrize("covered", [0, 1, 2], ids=["any", "covered", "centre"])
def test_covered_clearing_keeps_an_occupied_cell_the_cone_saw_only_in_part(covered):
    """A no-echo reading along +x from (0, 0, 1.5): the cone (15 deg half-angle, 3 m) grazes an
    occupied cell beside its axis and covers one on its axis; only the second may be cleared."""
    res = 0.25
    dense = np.zeros(SHAPE, dtype=np.float32)
    cell = lambda x, y, z: tuple(int(v) for v in np.floor((np.array([x, y, z]) - ORIGIN) / res))  # noqa: E731
    grazed, covered_cell = cell(1.1, 0.3, 1.5), cell(2.1, 0.0, 1.5)
    dense[grazed] = dense[covered_cell] = 3.5
    rays = np.stack([_cone(np.array([1.0, 0.0, 0.0]), 2)])
    fp = _fp(res=res, covered=covered, margin=0.05)
    reading = (
        np.array([3.0]),
        np.array([3.0]),
        np.array([K.NO_ECHO], dtype=np.int8),
    )  # max_range, range, code
    origin = np.array([0.0, 0.0, 1.5])
    R.observe_particle(dense, origin, ORIGIN, res, rays, np.zeros((1, 3)), *reading, math.nan, fp, False)
    assert dense[covered_cell] < 3.5  # wholly inside the cone: seen empty
    # A grazed surface stays when only a covering cone clears, or a cone holding its centre (the
    # grazed cell's centre lies 19 deg off the axis, outside the 15 deg cone).
    assert (dense[grazed] == 3.5) == (covered != 0)


def test_a_reading_without_an_echo_frees_beyond_the_detection_range_only_weakly():
    """A no-echo reading along +x (15 deg half-angle, 3 m): within the detection range (1.5 m) its
    misses count fully; beyond it a cell falls at most to one miss, and one echo there makes it
    occupied again."""
    res = 0.25
    cell = lambda x, y, z: tuple(int(v) for v in np.floor((np.array([x, y, z]) - ORIGIN) / res))  # noqa: E731
    near, far = cell(1.0, 0.0, 1.5), cell(2.6, 0.0, 1.5)
    rays = np.stack([_cone(np.array([1.0, 0.0, 0.0]), 2)])
    origin = np.array([0.0, 0.0, 1.5])
    fp = _fp(res=res, detection=1.5)
    no_echo = (np.array([3.0]), np.array([3.0]), np.array([K.NO_ECHO], dtype=np.int8))
    dense = np.zeros(SHAPE, dtype=np.float32)
    for _ in range(5):
        R.observe_particle(dense, origin, ORIGIN, res, rays, np.zeros((1, 3)), *no_echo, math.nan, fp, False)
    assert dense[near] == pytest.approx(-2.0)  # clamped: seen free, near
    assert dense[far] == pytest.approx(-0.4)  # one miss at most: seen free, from afar
    echo = (np.array([3.0]), np.array([2.5]), np.array([K.ECHO], dtype=np.int8))
    R.observe_particle(dense, origin, ORIGIN, res, rays, np.zeros((1, 3)), *echo, math.nan, fp, False)
    assert dense[far] > 0.0  # one echo and the pillar's cell is occupied again
    paper = _fp(res=res)
    dense = np.zeros(SHAPE, dtype=np.float32)
    for _ in range(5):
        R.observe_particle(
            dense, origin, ORIGIN, res, rays, np.zeros((1, 3)), *no_echo, math.nan, paper, False
        )
    assert dense[far] == pytest.approx(-2.0)  # the paper's model: every miss counts
