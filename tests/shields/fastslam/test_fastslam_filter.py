"""FastSLAM as a user sees it: maps, bad input, determinism, motion models, parameters."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_fastslam_sim import AXES, lag_step, make_layout, paper_sim_layout, room, sense

from safeteleop_gym import OccupancyGrid, SensorFrame, SonarStatus
from safeteleop_gym.errors import ActionError, ConfigError
from shields.fastslam import FREE, OCCUPIED, UNKNOWN, FastSLAM
from shields.fastslam.cone import layout_rays

HOVER = (0.0, 0.0, 0.0, 0.0)


def still(**kw) -> dict:
    """Parameters of a filter that trusts its motion model completely."""
    return {"velocity_noise": 0.0, "position_noise": 0.0, "map_size": (16.0, 16.0, 8.0), **kw}


def one_sonar(direction=(1.0, 0.0, 0.0), fov_deg=10.0, max_range=5.0):
    return make_layout([direction], fov_deg=fov_deg, max_range=max_range, altimeter=False)


def frame_of(layout, ranges, status, attitude=(0.0, 0.0, 0.0), altitude=math.nan):
    return SensorFrame(0.0, ranges, status, altitude, attitude, np.full(3, np.nan), layout)


def cell(slam: FastSLAM, point) -> int:
    return int(slam.map_classes().value_at(np.asarray(point, dtype=float)))


def test_a_wall_ahead_is_occupied_and_the_space_before_it_free():
    lay = one_sonar()
    slam = FastSLAM(lay, num_particles=3, resolution=0.25, seed=0, **still())
    slam.reset((0.125, 0.125, 1.125))
    slam.update(frame_of(lay, [2.0 - 0.125], [SonarStatus.VALID]), HOVER, 0.05)
    for x in np.arange(0.125, 1.8, 0.25):
        assert cell(slam, (x, 0.125, 1.125)) == FREE
    assert cell(slam, (2.125, 0.125, 1.125)) == OCCUPIED
    assert cell(slam, (2.625, 0.125, 1.125)) == UNKNOWN  # beyond the echo: untouched
    assert cell(slam, (0.125, 0.125, 2.125)) == UNKNOWN  # outside the cone
    grid = slam.map_classes()
    assert isinstance(grid, OccupancyGrid) and grid.data.dtype == np.int8
    assert set(np.unique(grid.data)) <= {int(FREE), int(UNKNOWN), int(OCCUPIED)}


def test_no_echo_clears_the_cone_and_marks_nothing():
    lay = one_sonar(max_range=3.0)
    slam = FastSLAM(lay, num_particles=2, resolution=0.25, seed=0, **still())
    slam.reset((0.125, 0.125, 1.125))
    slam.update(frame_of(lay, [3.0], [SonarStatus.NO_ECHO]), HOVER, 0.05)
    data = slam.map_classes().data
    assert not np.any(data == OCCUPIED)
    for x in np.arange(0.125, 2.9, 0.25):
        assert cell(slam, (x, 0.125, 1.125)) == FREE
    # It also clears an obstacle seen before.
    slam.reset((0.125, 0.125, 1.125))
    slam.update(frame_of(lay, [1.875], [SonarStatus.VALID]), HOVER, 0.05)
    assert cell(slam, (2.125, 0.125, 1.125)) == OCCUPIED
    for _ in range(4):
        slam.update(frame_of(lay, [3.0], [SonarStatus.NO_ECHO]), HOVER, 0.05)
    assert cell(slam, (2.125, 0.125, 1.125)) == FREE


@pytest.mark.parametrize(
    "ranges, status, attitude",
    [
        ([2.0], [SonarStatus.INVALID], (0.0, 0.0, 0.0)),
        ([np.nan], [SonarStatus.VALID], (0.0, 0.0, 0.0)),
        ([np.inf], [SonarStatus.VALID], (0.0, 0.0, 0.0)),
        ([-1.0], [SonarStatus.VALID], (0.0, 0.0, 0.0)),
        ([7.0], [SonarStatus.VALID], (0.0, 0.0, 0.0)),  # beyond max_range
        ([2.0], [SonarStatus.VALID], (0.0, np.nan, 0.0)),  # attitude unknown
        ([np.nan], [SonarStatus.NO_ECHO], (np.inf, 0.0, 0.0)),
    ],
)
def test_readings_without_evidence_leave_the_map_and_weights_untouched(ranges, status, attitude):
    lay = one_sonar()
    slam = FastSLAM(lay, num_particles=4, resolution=0.25, seed=1, sigma_dist=0.1)
    slam.reset((0.125, 0.125, 1.125))
    slam.update(frame_of(lay, [1.875], [SonarStatus.VALID]), HOVER, 0.05)
    before = [slam.best_log_odds(particle=p).data.copy() for p in range(4)]
    weights = slam.weights
    slam.update(frame_of(lay, ranges, status, attitude), HOVER, 0.05)
    for p in range(4):
        np.testing.assert_array_equal(slam.best_log_odds(particle=p).data, before[p])
    np.testing.assert_array_equal(slam.weights, weights)
    assert np.all(np.isfinite(slam.particles))


def test_noise_free_flight_maps_exactly_the_ground_truth():
    """Noise-free single-ray sonars (no echo margin) and exact motion in a grid-aligned world: every
    observed cell of the map equals ground truth."""
    world = room()
    dirs = np.vstack([AXES, [[1, 1, 0], [1, -1, 0.4], [-1, 1, -0.5], [-1, -1, 0.2], [0.3, 1, 1]]])
    lay = make_layout(dirs, positions=0.1 * dirs / np.linalg.norm(dirs, axis=1)[:, None], max_range=4.0)
    res, tau, dt = 0.5, 0.4, 0.05
    slam = FastSLAM(
        lay,
        num_particles=3,
        resolution=res,
        seed=2,
        cone_rings=0,
        ground_z=0.0,
        echo_margin=0.0,
        velocity_time_constant=tau,
        **still(map_size=(12.0, 10.0, 6.0)),
    )
    x, v = np.array([0.3, 0.1, 1.4]), np.zeros(3)
    slam.reset(x)
    for i in range(240):
        t = i * dt
        u = np.array([1.2 * math.cos(0.4 * t), 0.9 * math.sin(0.5 * t) - 0.3, 0.3 * math.cos(0.7 * t)])
        x, v = lag_step(x, v, u, dt, tau)
        att = (0.1 * math.sin(t), -0.08 * math.cos(0.8 * t), 0.6 * t)
        slam.update(sense(world, lay, x, att, t=t), (*u, 0.6), dt)
    np.testing.assert_allclose(slam.pose(), x, atol=1e-9)
    grid = slam.map_classes()
    truth = world.occupied(grid.origin, res, grid.shape)
    seen = grid.data != UNKNOWN
    assert seen.sum() > 600 and (grid.data == OCCUPIED).sum() > 100
    np.testing.assert_array_equal(grid.data[seen] == OCCUPIED, truth[seen])


def test_noise_free_narrow_cones_map_exactly_from_cell_centres():
    """Several rays per cone (narrow cones) at cell centres, turning on the spot: still exact."""
    world = room()
    lay = make_layout(AXES, fov_deg=0.2, max_range=4.0)
    res = 0.5
    slam = FastSLAM(
        lay, num_particles=2, resolution=res, seed=3, cone_rings=2, ground_z=0.0, echo_margin=0.0, **still()
    )
    rays = layout_rays(lay, 2)
    for centre in [(0.25, 0.25, 1.25), (-2.75, 1.75, 0.75), (2.75, -1.75, 2.25)]:
        slam.reset(centre)
        for yaw in (0.0, math.pi / 2, math.pi, -math.pi / 2):
            slam.update(sense(world, lay, centre, (0.0, 0.0, yaw), rays=rays), HOVER, 1e-3)
        grid = slam.map_classes()
        seen = grid.data != UNKNOWN
        assert seen.sum() >= 20 and (grid.data == OCCUPIED).sum() >= 3
        truth = world.occupied(grid.origin, res, grid.shape)
        np.testing.assert_array_equal(grid.data[seen] == OCCUPIED, truth[seen])


def run(seed, steps=30, **kw):
    world = room()
    lay = paper_sim_layout()
    slam = FastSLAM(
        lay, num_particles=8, resolution=0.5, seed=seed, sigma_dist=0.3, map_size=(12.0, 10.0, 6.0), **kw
    )
    slam.reset((0.0, 0.0, 1.5))
    rng = np.random.default_rng(100)
    x = np.array([0.0, 0.0, 1.5])
    for i in range(steps):
        u = np.array([0.5, 0.3 * math.sin(0.2 * i), 0.0])
        x = x + u * 0.05
        slam.update(sense(world, lay, x, (0.0, 0.0, 0.05 * i), noise=0.02, rng=rng), (*u, 1.0), 0.05)
    return slam


def test_same_seed_same_result_other_seed_other_result():
    a, b, c = run(7), run(7), run(8)
    np.testing.assert_array_equal(a.particles, b.particles)
    np.testing.assert_array_equal(a.weights, b.weights)
    np.testing.assert_array_equal(a.map_classes().data, b.map_classes().data)
    assert not np.array_equal(a.particles, c.particles)


def test_resampling_shares_tiles_instead_of_copying_maps():
    world = room()
    lay = paper_sim_layout()
    slam = FastSLAM(
        lay,
        num_particles=8,
        resolution=0.25,
        seed=9,
        sigma_dist=0.2,
        velocity_noise=0.5,
        map_size=(12.0, 10.0, 6.0),
    )
    x = np.array([0.0, 0.0, 1.5])
    slam.reset(x)
    assert slam.resample_source is None
    rng = np.random.default_rng(0)
    for i in range(200):
        x = x + [0.025, 0.01, 0.0]
        frame = sense(world, lay, x, (0.0, 0.0, 0.05 * i), noise=0.02, rng=rng)
        slam.update(frame, (0.5, 0.2, 0.0, 1.0), 0.05)
        if slam.resample_count:
            break
        assert slam.resample_source is None
    assert slam.resample_count == 1
    slam.maps.check()
    tables = slam.maps.tables
    twins = [(a, b) for a in range(8) for b in range(a) if np.array_equal(tables[a], tables[b])]
    assert twins  # a drawn-twice particle holds the very same tiles, not a copy
    source = slam.resample_source  # who holds whose map: the copies name their origin
    assert sorted(set(source)) != list(range(8))
    for i, j in enumerate(source):
        np.testing.assert_array_equal(tables[i], tables[j])
    held = sum(np.count_nonzero(t >= 0) for t in tables)
    assert slam.maps.tiles_in_use < held
    a, b = twins[0]
    before = slam.maps.log_odds(b)
    slam.update(sense(world, lay, x, (0.0, 0.0, 0.05 * i), noise=0.02, rng=rng), (0.5, 0.2, 0.0, 1.0), 0.05)
    slam.maps.check()
    assert not np.array_equal(tables[a], tables[b])  # the first write copied the tiles it touched
    assert not np.array_equal(slam.maps.log_odds(b), before)


def test_dead_reckoning_never_weights_or_resamples():
    slam = run(10, measurement_update=False)
    assert slam.resample_count == 0
    np.testing.assert_array_equal(slam.weights, np.full(8, 1 / 8))
    assert slam.best_index == 0
    assert slam.map_classes().data.any()  # it still maps what it sees


def test_command_model_velocity_follows_the_command_through_the_lag():
    lay = one_sonar()
    slam = FastSLAM(lay, num_particles=5, resolution=1.0, seed=0, velocity_time_constant=0.5, **still())
    slam.reset((0.0, 0.0, 1.0))
    nothing = frame_of(lay, [np.nan], [SonarStatus.INVALID])
    slam.update(nothing, (2.0, -1.0, 0.5, 0.0), 0.5)  # one time constant
    np.testing.assert_allclose(slam.velocity(), np.array([2.0, -1.0, 0.5]) * (1 - math.exp(-1)))
    for _ in range(20):
        slam.update(nothing, (2.0, -1.0, 0.5, 0.0), 0.5)
    np.testing.assert_allclose(slam.velocity(), [2.0, -1.0, 0.5], atol=1e-3)
    np.testing.assert_allclose(slam.pose()[:2], [0.0, 0.0] + np.array([2.0, -1.0]) * (10.5 - 0.5), atol=1e-2)


def test_random_walk_spreads_particles_as_eq_8_says():
    lay = one_sonar()
    slam = FastSLAM(
        lay,
        num_particles=400,
        resolution=1.0,
        seed=1,
        motion_model="random-walk",
        measurement_update=False,
        sigma_x=0.3,
        sigma_y=0.1,
        sigma_z=0.0,
    )
    slam.reset((1.0, 2.0, 3.0))
    nothing = frame_of(lay, [np.nan], [SonarStatus.INVALID])
    for _ in range(4):
        slam.update(nothing, (5.0, 5.0, 5.0, 0.0), 0.05)  # the command is ignored
    p = slam.particles
    np.testing.assert_allclose(p.mean(axis=0), [1.0, 2.0, 3.0], atol=0.1)
    np.testing.assert_allclose(p.std(axis=0), [0.6, 0.2, 0.0], rtol=0.12, atol=1e-12)


def test_the_altimeter_pins_the_height():
    """Particles drift in z only; altimeter readings of the true height keep the best one close."""
    lay = paper_sim_layout()
    kw = dict(
        num_particles=40,
        resolution=0.5,
        sigma_alt=0.05,
        ground_z=0.0,
        velocity_noise=(0.0, 0.0, 1.0),
        position_noise=0.0,
        map_size=(8.0, 8.0, 8.0),
    )
    slam = FastSLAM(lay, seed=5, **kw)
    blind = FastSLAM(lay, seed=5, measurement_update=False, **kw)
    nothing = np.full(6, np.nan)
    for f in (slam, blind):
        f.reset((0.0, 0.0, 1.5))
        for i in range(60):
            frame = SensorFrame(0.05 * i, nothing, np.full(6, 2), 1.5, np.zeros(3), np.zeros(3), lay)
            f.update(frame, HOVER, 0.05)
    assert abs(slam.pose()[2] - 1.5) < 0.05
    assert np.std(blind.particles[:, 2]) > 0.2 and slam.resample_count > 5


def fly(measure: bool, seed: int) -> float:
    """Mean position error over a 10 s loop in the box room, pushed by a gust the model knows nothing of."""
    world = room()
    lay = paper_sim_layout()
    slam = FastSLAM(
        lay,
        num_particles=20,
        resolution=0.25,
        seed=seed,
        measurement_update=measure,
        velocity_time_constant=0.4,
        velocity_noise=0.3,
        position_noise=0.02,
        ground_z=0.0,
        map_size=(12.0, 10.0, 6.0),
    )
    x, v = np.array([0.0, -1.5, 1.5]), np.zeros(3)
    slam.reset(x)
    rng = np.random.default_rng(seed)
    phase = rng.uniform(0, 2 * math.pi, 3)
    errors = []
    for i in range(200):
        t = 0.05 * i
        u = np.array([-1.5 * math.sin(0.5 * t), 1.2 * math.cos(0.5 * t), 0.2 * math.sin(t)])
        gust = 0.4 * np.sin(0.7 * t + phase) * [1.0, 1.0, 0.3]
        x, v = lag_step(x, v, u + gust, 0.05, 0.4)
        slam.update(sense(world, lay, x, (0.0, 0.0, 0.3 * t), noise=0.02, rng=rng, t=t), (*u, 0.3), 0.05)
        errors.append(np.linalg.norm(slam.pose() - x))
    return float(np.mean(errors))


def test_the_filter_beats_dead_reckoning_with_the_same_model():
    slam = [fly(True, s) for s in range(3)]
    dead = [fly(False, s) for s in range(3)]
    assert np.mean(slam) < 0.85 * np.mean(dead), (slam, dead)


def test_window_is_a_cube_of_the_full_map_and_unknown_outside():
    slam = run(11)
    full = slam.map_classes()
    centre = slam.pose()
    win = slam.map_classes(window=(centre, 1.2))
    m = math.ceil(1.2 / 0.5)
    assert win.data.shape == (2 * m + 1,) * 3 and win.resolution == 0.5
    lo = np.floor((centre - full.origin) / 0.5).astype(int) - m
    np.testing.assert_array_equal(win.origin, full.origin + lo * 0.5)  # numpy's arithmetic, bit for bit
    np.testing.assert_array_equal(
        win.data, full.data[lo[0] : lo[0] + 2 * m + 1, lo[1] : lo[1] + 2 * m + 1, lo[2] : lo[2] + 2 * m + 1]
    )
    assert win.data.any()
    far = slam.map_classes(window=(full.upper + 3.0, 2.0))
    assert not far.data.any()  # beyond the mapped extent: unknown
    lo_odds = slam.best_log_odds(window=(centre, 1.2))
    np.testing.assert_array_equal(np.sign(lo_odds.data).astype(np.int8), win.data)


def test_window_kernel_equals_the_python_window():
    """``map_classes(window=...)`` (one kernel) against ``_window`` + ``maps.classes``, its twin."""
    slam = run(11)
    rng = np.random.default_rng(4)
    centres = [slam.pose(), *(slam.pose() + rng.uniform(-40.0, 40.0, (300, 3)))]
    for centre in centres:
        for half in (0.3, 1.2, 2.6, 7.5):
            for particle in (None, 3):
                win = slam.map_classes(window=(centre, half), particle=particle)
                lo, shape, corner = slam._window((centre, half))
                p = slam.best_index if particle is None else particle
                assert win.origin.dtype == np.float64 and win.origin.tobytes() == corner.tobytes()
                assert win.data.dtype == np.int8 and win.resolution == slam.resolution
                np.testing.assert_array_equal(win.data, slam.maps.classes(p, lo, shape))
                assert win.data.shape == shape and win.data.flags.c_contiguous
    assert type(slam.map_classes(window=(slam.pose(), 1.0)).resolution) is float


def test_reset_forgets_the_map_and_places_particles():
    slam = run(12)
    slam.reset((1.0, -2.0, 0.5), yaw=0.3)
    assert not slam.map_classes().data.any()
    np.testing.assert_array_equal(slam.particles, np.tile([1.0, -2.0, 0.5], (8, 1)))
    np.testing.assert_array_equal(slam.velocity(), 0.0)
    np.testing.assert_allclose(slam.weights, 1 / 8)
    assert slam.maps.tiles_in_use == 0


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"num_particles": 0}, "num_particles"),
        ({"num_particles": 2.5}, "num_particles"),
        ({"resolution": -1.0}, "resolution"),
        ({"resolution": float("nan")}, "resolution"),
        ({"resolution": 0.001}, "resolution"),  # tables too big
        ({"motion_model": "teleport"}, "motion_model"),
        ({"sigma_dist": 0.0}, "sigma_dist"),
        ({"sigma_alt": -2.0}, "sigma_alt"),
        ({"sigma_x": -0.1}, "sigma_x"),
        ({"log_odds_hit": -0.85}, "log_odds_hit"),
        ({"log_odds_miss": 0.4}, "log_odds_miss"),
        ({"log_odds_min": 1.0}, "log_odds_min"),
        ({"log_odds_max": float("inf")}, "log_odds_max"),
        ({"velocity_noise": (0.1, -0.1, 0.1)}, "velocity_noise"),
        ({"position_noise": "lots"}, "position_noise"),
        ({"velocity_time_constant": 0.0}, "velocity_time_constant"),
        ({"map_size": (10.0, 10.0)}, "map_size"),
        ({"cone_rings": 1.5}, "cone_rings"),
        ({"cone_rings": 9}, "cone_rings"),
        ({"resample_threshold": 1.5}, "resample_threshold"),
        ({"echo_margin": -0.01}, "echo_margin"),
        ({"ground_z": float("nan")}, "ground_z"),
        ({"sigma_dits": 2.0}, "sigma_dits"),  # a typo is an error, not ignored
    ],
)
def test_bad_parameters_raise_config_errors_naming_the_field(kwargs, field):
    with pytest.raises(ConfigError, match=f"^{field}:"):
        FastSLAM(one_sonar(), **kwargs)


def test_bad_update_arguments_raise_naming_the_field():
    lay = one_sonar()
    slam = FastSLAM(lay)
    f = frame_of(lay, [1.0], [SonarStatus.VALID])
    with pytest.raises(ActionError, match="^control:"):
        slam.update(f, (1.0, 0.0, np.nan, 0.0), 0.05)
    with pytest.raises(ActionError, match="^control:"):
        slam.update(f, (1.0, 0.0), 0.05)
    with pytest.raises(ValueError, match="^dt:"):
        slam.update(f, HOVER, 0.0)
    other = make_layout(AXES[:2])
    with pytest.raises(ValueError, match="^frame.layout:"):
        slam.update(frame_of(other, [1.0, 1.0], [0, 0]), HOVER, 0.05)
    with pytest.raises(ValueError, match="^position:"):
        slam.reset((0.0, np.inf, 0.0))
    with pytest.raises(ValueError, match="^window:"):
        slam.map_classes(window=((0.0, 0.0, 0.0), -1.0))
    with pytest.raises(ConfigError, match="^layout:"):
        FastSLAM("paper-sim")


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"sigma_dist": -5}, "^sigma_dist: must be a positive number"),
        ({"cone_rings": 99}, r"^cone_rings: must be an integer in \[0, 6\]"),
        ({"motion_model": "teleport"}, "^motion_model: must be one of"),
        ({"map_size": (64.0, 0.0, 16.0)}, "^map_size: every entry must be > 0"),
        ({"log_odds_miss": 0.4}, "^log_odds_miss: must be < 0"),
    ],
)
def test_fastslam_params_validate_on_construction(kwargs, message):
    from shields.fastslam import FastSLAMParams

    with pytest.raises(ConfigError, match=message):
        FastSLAMParams(**kwargs)
