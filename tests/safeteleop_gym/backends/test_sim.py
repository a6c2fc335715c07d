"""The simulator backend over PyBullet: sonar geometry, contacts, clearance, body reuse, rendering."""

from __future__ import annotations

import math
import sys

import numpy as np
import pytest

from safeteleop_gym import SonarStatus
from safeteleop_gym.backends.base import VehicleBackend
from safeteleop_gym.backends.sim import SimBackend
from safeteleop_gym.errors import ActionError, BackendError, ConfigError
from safeteleop_gym.worlds import load_world


def wall_world(x_face: float, *, thickness: float = 0.2, yaw: float = 0.0, z: float = 1.5) -> dict:
    """A wall whose near face is at ``x = x_face`` (for yaw 0), the start at the origin facing +x."""
    return {
        "bounds": {"min": [-10, -10, 0], "max": [40, 10, 6]},
        "boxes": [
            {"center": [x_face + thickness / 2, 0, 3], "half_extents": [thickness / 2, 8, 3], "yaw": yaw}
        ],
        "start": {"position": [0, 0, z], "yaw": 0.0},
    }


def open_world(z: float) -> dict:
    return {"bounds": {"min": [-50, -50, 0], "max": [50, 50, 30]}, "start": {"position": [0, 0, z]}}


@pytest.fixture
def closing():
    made = []

    def make(*args, **kwargs):
        b = SimBackend(*args, **kwargs)
        made.append(b)
        return b

    yield make
    for b in made:
        b.close()


def test_sim_backend_is_a_vehicle_backend(closing):
    b = closing("room")
    assert isinstance(b, VehicleBackend)
    frame = b.reset(seed=0)
    assert frame.layout is b.layout and frame.t == 0.0


@pytest.mark.parametrize("d", [0.8, 2.5, 4.6])
def test_sonar_facing_a_wall_reads_its_distance(closing, d):
    b = closing(wall_world(x_face=0.2 + d))  # the front sonar sits 0.2 m ahead of the centre
    frame = b.reset(seed=1)
    front = b.layout.names.index("front")
    assert frame.sonar_status[front] == SonarStatus.VALID
    sigma = b.sensor_config.noise_std[front]
    assert abs(frame.sonar_range[front] - d) < 4 * sigma


def test_open_space_reads_no_echo(closing):
    b = closing(open_world(z=12.0))
    frame = b.reset(seed=2)
    assert np.all(frame.sonar_status == SonarStatus.NO_ECHO)
    np.testing.assert_array_equal(frame.sonar_range, b.layout.max_range)
    assert math.isnan(frame.altitude)  # 12 m is beyond the 10 m altimeter too


def test_altimeter_reads_height_and_nan_out_of_range(closing):
    near = closing(open_world(z=1.5))
    assert near.reset(seed=0).altitude == pytest.approx(1.45, abs=0.08)  # sensor 5 cm below the centre
    down = near.layout.names.index("down")
    frame = near.reset(seed=0)
    assert frame.sonar_status[down] == SonarStatus.VALID
    assert frame.sonar_range[down] == pytest.approx(1.44, abs=0.08)  # sonar 6 cm below the centre


def test_dropout_reads_invalid(closing):
    b = closing(wall_world(2.0), sensors={"preset": "paper-sim", "defaults": {"dropout": 1.0}})
    frame = b.reset(seed=0)
    assert np.all(frame.sonar_status == SonarStatus.INVALID)
    assert np.all(np.isnan(frame.sonar_range))


def test_specular_loss_against_an_oblique_wall(closing):
    sensors = {"preset": "paper-real", "defaults": {"dropout": 0.0}}
    square = closing(wall_world(2.0), sensors=sensors)
    assert square.reset(seed=0).sonar_status[0] == SonarStatus.VALID
    # The same wall turned 70 deg about z: every ray of the front cone meets it beyond 45 deg.
    oblique = closing(wall_world(2.0, thickness=0.2, yaw=math.radians(70)), sensors=sensors)
    assert oblique.reset(seed=0).sonar_status[0] == SonarStatus.NO_ECHO
    no_loss = closing(
        wall_world(2.0, yaw=math.radians(70)),
        sensors={**sensors, "defaults": {"dropout": 0.0, "specular_deg": None}},
    )
    assert no_loss.reset(seed=0).sonar_status[0] == SonarStatus.VALID


def test_same_world_reuses_bodies_and_new_clutter_rebuilds(closing):
    room = closing("room")
    for seed in range(4):
        room.reset(seed=seed)
    assert room.geometry.builds == 1
    clutter = closing("clutter")
    keys = set()
    for seed in range(3):
        clutter.reset(seed=seed)
        keys.add(clutter.world.geometry_key)
    assert len(keys) == 3 and clutter.geometry.builds == 3
    clutter.reset(seed=1)
    again = clutter.world.geometry_key
    clutter.reset(seed=1)
    assert clutter.world.geometry_key == again and clutter.geometry.builds == 5 - 1  # the repeat kept them


def test_clearance_matches_the_exact_distance(closing):
    b = closing("room")
    b.reset(seed=0)
    world = b.world
    rng = np.random.default_rng(0)
    pts = rng.uniform(world.bounds_min + 0.5, world.bounds_max - 0.5, size=(300, 3))
    pts = pts[world.distance(pts) > 0]  # hull centres outside every obstacle
    exact = world.distance(pts) - b.params.hull_radius
    got = np.array([b._query(p, 1.0)[0] for p in pts])
    np.testing.assert_allclose(got, exact, atol=2e-3)


def test_every_obstacle_of_a_large_world_answers_rays_and_clearance(closing):
    # PyBullet keeps only 16 children per compound shape: obstacles beyond must not vanish.
    pillars = [{"center": [2.0 * i, 3.0, 2.0], "radius": 0.3, "height": 4.0} for i in range(24)]
    boxes = [{"center": [2.0 * i + 1.0, -3.0, 2.0], "half_extents": [0.2, 0.2, 2.0]} for i in range(20)]
    world = {
        "bounds": {"min": [-5, -10, 0], "max": [60, 10, 5]},
        "cylinders": pillars,
        "boxes": boxes,
        "start": {"position": [-2, 0, 1.5]},
    }
    b = closing(world)
    b.reset(seed=0)
    xs = np.array([c["center"][0] for c in pillars] + [c["center"][0] for c in boxes])
    side = np.array([1.0] * len(pillars) + [-1.0] * len(boxes))
    starts = np.stack([xs, np.zeros_like(xs), np.full_like(xs, 1.5)], axis=1)
    ends = starts + np.stack([np.zeros_like(xs), 6.0 * side, np.zeros_like(xs)], axis=1)
    fraction, _ = b.geometry.cast(starts, ends)
    expected = np.where(side > 0, 3.0 - 0.3, 3.0 - 0.2) / 6.0
    np.testing.assert_allclose(fraction, expected, atol=1e-3)
    # Clearance next to the last pillar and the last box.
    for x, y in ((xs[len(pillars) - 1], 2.0), (xs[-1], -2.0)):
        point = np.array([x, y, 1.5])
        exact = b.world.distance(point[None])[0] - b.params.hull_radius
        assert b._query(point, 1.0)[0] == pytest.approx(exact, abs=2e-3)


def _fly_into(b: SimBackend, command, seconds: float):
    xs, collided = [], []
    for _ in range(round(seconds / b.dt)):
        b.send_command(np.asarray(command, dtype=float))
        b.read_frame()
        g = b.ground_truth()
        xs.append(g.position[0])
        collided.append(g.collision)
    return np.array(xs), np.array(collided)


@pytest.mark.parametrize(("dt", "speed"), [(0.05, 5.0), (0.1, 8.0)])
def test_a_thin_wall_cannot_be_tunnelled(closing, dt, speed):
    # 0.2 m wall 15 m ahead: reached at full speed (the vehicle tops out within 3 s).
    b = closing(wall_world(15.0), dt=dt, max_speed=speed)
    b.reset(seed=0)
    xs, collided = _fly_into(b, [speed, 0, 0, 0], 8.0)
    hit = int(np.argmax(collided))
    assert collided.any()
    assert (xs[hit - 1] - xs[hit - 2]) / dt > 0.9 * speed  # at full speed when it struck
    r = b.params.hull_radius
    assert xs.max() <= 15.0 - r + 0.03  # the hull never crossed the face by more than a skin
    assert b.ground_truth().velocity[0] < 0.5  # stopped at the wall, still pushing


def test_contact_stops_the_vehicle_and_it_can_leave(closing):
    b = closing(wall_world(4.0))
    b.reset(seed=0)
    _fly_into(b, [3.0, 0, 0, 0], 4.0)
    assert b.ground_truth().collision and b.ground_truth().min_clearance == 0.0
    xs, collided = _fly_into(b, [-2.0, 0, 0, 0], 2.0)
    assert not collided[-1] and xs[-1] < xs[0] - 1.0 and b.ground_truth().min_clearance > 0.5


def test_floor_contact_is_a_collision(closing):
    b = closing(open_world(z=1.0))
    b.reset(seed=0)
    _, collided = _fly_into(b, [0, 0, -2.0, 0], 3.0)
    g = b.ground_truth()
    assert collided.any() and g.position[2] >= b.params.hull_radius - 0.03


def test_out_of_bounds_is_reported(closing):
    b = closing({"bounds": {"min": [-2, -2, 0], "max": [2, 2, 3]}, "start": {"position": [0, 0, 1.5]}})
    b.reset(seed=0)
    _fly_into(b, [0, 0, 2.0, 0], 2.0)
    g = b.ground_truth()
    assert g.out_of_bounds and not g.collision


def test_same_seed_same_frames(closing):
    a, c = closing("clutter"), closing("clutter")
    fa, fc = a.reset(seed=7), c.reset(seed=7)
    np.testing.assert_array_equal(fa.sonar_range, fc.sonar_range)
    for _ in range(20):
        for b in (a, c):
            b.send_command(np.array([2.0, 0.5, 0.0, 0.3]))
        fa, fc = a.read_frame(), c.read_frame()
        np.testing.assert_array_equal(fa.sonar_range, fc.sonar_range)
        np.testing.assert_array_equal(fa.attitude, fc.attitude)
        np.testing.assert_array_equal(a.ground_truth().position, c.ground_truth().position)


def test_rgb_array_render_is_an_image(closing):
    b = closing("room", render_mode="rgb_array", render_size=(160, 120))
    b.reset(seed=0)
    img = b.render()
    assert img.shape == (120, 160, 3) and img.dtype == np.uint8
    assert img.std() > 5  # not a blank frame
    assert closing("room").render() is None  # no render mode: nothing


def test_bad_input_raises(closing):
    with pytest.raises(ConfigError, match="^dt"):
        SimBackend("room", dt=0.0)
    with pytest.raises(ConfigError, match="^render_mode"):
        SimBackend("room", render_mode="video")
    with pytest.raises(ConfigError, match=r"^vehicle\.mass_kg: unknown field"):
        SimBackend("room", vehicle={"mass_kg": 2})
    with pytest.raises(ConfigError, match=r"^vehicle\.mass: must be positive"):
        SimBackend("room", vehicle={"mass": -1})
    b = closing("room")
    b.reset(seed=0)
    with pytest.raises(ActionError, match="finite"):
        b.send_command(np.array([np.nan, 0, 0, 0]))
    with pytest.raises(ActionError, match="shape"):
        b.send_command(np.zeros(3))


def test_close_twice_is_harmless():
    b = SimBackend(load_world("room"))
    b.reset(seed=0)
    b.close()
    b.close()
    with pytest.raises(RuntimeError, match="closed"):
        b.reset()


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the DISPLAY check is for Linux")
def test_human_mode_without_a_display_raises_instead_of_exiting(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    with pytest.raises(BackendError, match="no display"):
        SimBackend("room", render_mode="human")
