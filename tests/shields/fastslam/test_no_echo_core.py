"""A no-echo reading is weak evidence at its cone's rim (``no_echo_core``): a wall met obliquely
there reflects the pulse away (specular loss), and the reading must not erase the wall's cells."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_fastslam_sim import AXES, BoxWorld, make_layout

from safeteleop_gym.sensor_frame import SensorFrame, SonarStatus
from shields.fastslam import FastSLAM
from shields.fastslam.cone import layout_rays
from shields.obstacle_memory import ObstacleMemory

WALL = BoxWorld([((4.0, -10.0, 0.0), (4.2, 10.0, 4.0))], floor_z=0.0)  # face x = 4, normal -x
SPECULAR = math.radians(45.0)  # as the simulated sonars: no echo from a surface met more obliquely
HEIGHT = 1.5


def sense_specular(layout, rays, position, yaw, t):
    """Each sonar's nearest echo over its rays, a ray meeting the wall at more than 45 deg
    incidence returning none (the simulated sonars' specular loss)."""
    c, s = math.cos(yaw), math.sin(yaw)
    r = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    dirs = rays @ r.T
    origins = np.broadcast_to(position, dirs.shape).reshape(-1, 3)
    dist = WALL.cast(origins, dirs.reshape(-1, 3)).reshape(dirs.shape[:2])
    dist[np.abs(dirs[..., 0]) < math.cos(SPECULAR)] = np.inf  # the wall's normal is x
    dist = dist.min(axis=1)
    echo = dist <= layout.max_range
    status = np.where(echo, SonarStatus.VALID, SonarStatus.NO_ECHO)
    ranges = np.where(echo, dist, layout.max_range)
    return SensorFrame(t, ranges, status, HEIGHT, np.array([0.0, 0.0, yaw]), np.full(3, np.nan), layout)


def _slam(layout, core):
    return FastSLAM(
        layout,
        num_particles=1,
        resolution=0.5,
        seed=0,
        cone_rings=2,
        grid_offset=(0.25, 0.25, 0.0),
        velocity_time_constant=1e-3,
        velocity_noise=0.0,
        position_noise=0.0,
        no_echo_core=core,
    )


@pytest.mark.parametrize("core", [None, 0.5], ids=["paper", "core-half"])
def test_a_wall_met_obliquely_at_the_rim_is_freed_only_weakly(core):
    """Mapped head on from 3 m flying along it, then seen yawed 66 deg: the rim rays meet the wall
    at 51 deg incidence or more (no echo), the inner rays run out of range before it. The paper's
    model frees the wall's cells the rim crosses at full weight, so one echo does not bring them
    back; with the core they fall at most to one miss, and the next echo marks them again."""
    layout = make_layout(AXES, fov_deg=30.0, max_range=5.0)
    rays = layout_rays(layout, 2)
    slam = _slam(layout, core)
    position = np.array([1.0, 5.0, HEIGHT])
    slam.reset(position, yaw=0.0)
    for i in range(50):  # 5 m toward -y at 2 m/s, the wall 3 m ahead
        position = position + [0.0, -0.1, 0.0]
        slam.update(sense_specular(layout, rays, position, 0.0, 0.05 * i), (0.0, -2.0, 0.0, 0.0), 0.05)
    wall = slam.map_classes().data == 1
    assert wall.sum() >= 4  # the head-on readings mark the wall ahead
    yaw, t = math.radians(66.0), 2.5
    assert sense_specular(layout, rays, position, yaw, t).sonar_status[0] == SonarStatus.NO_ECHO
    for i in range(20):
        slam.update(sense_specular(layout, rays, position, yaw, t + 0.05 * i), (0.0, 0.0, 0.0, 0.0), 0.05)
    after = slam.best_log_odds().data[wall]
    if core is None:
        assert after.min() == pytest.approx(-2.0)  # failing first: erased at full weight
    else:
        assert after.min() >= -0.4 - 1e-6  # weak evidence: one miss at most
    assert (after < 0.0).any()  # the rim did cross the wall's cells (one hit, 0.85, undoes a miss)


def test_the_memory_keeps_a_cell_a_no_echo_reading_meets_at_its_rim_only():
    """A remembered cell 13 deg off the front sonar's axis (half-angle 15): a no-echo reading clears
    it with the whole cone, not with a core of half the half-angle; an echo beyond it still does."""
    layout = make_layout(AXES, fov_deg=30.0, max_range=5.0)
    res, shape, origin = 0.5, (16, 16, 8), np.array([-4.0, -4.0, 0.0])
    cell = (14, 9, 3)
    centre = origin + (np.array(cell) + 0.5) * res  # (3.25, 0.75, 1.75)
    position = np.array([0.0, 0.0, centre[2]])
    angle = math.degrees(math.atan2(centre[1], centre[0]))
    assert 7.5 < angle < 15.0  # in the cone, outside its core
    from safeteleop_gym.occupancy_grid import FREE, OCCUPIED, OccupancyGrid

    def run(core, status, rng_m):
        memory = ObstacleMemory(layout, shape, no_echo_core=core)
        data = np.full(shape, FREE, dtype=np.int8)
        data[cell] = OCCUPIED
        grid = lambda d: OccupancyGrid(d.copy(), origin, res)  # noqa: E731
        f = lambda t, st: SensorFrame(  # noqa: E731
            t, np.full(6, rng_m), np.full(6, st, dtype=np.int8), 1.5, np.zeros(3), np.full(3, np.nan), layout
        )
        memory.apply(grid(data), origin, f(0.0, SonarStatus.NO_ECHO), position)
        data[cell] = FREE  # the map freed it
        return memory.apply(grid(data), origin, f(0.05, status), position).data[cell]

    assert run(1.0, SonarStatus.NO_ECHO, 5.0) == FREE  # the whole cone: cleared (the default)
    assert run(0.5, SonarStatus.NO_ECHO, 5.0) == OCCUPIED  # at the rim "no echo" says nothing
    assert run(0.5, SonarStatus.VALID, 4.0) == FREE  # an echo from beyond it does


def test_a_bad_core_is_refused_by_name():
    from safeteleop_gym.errors import ConfigError
    from shields.fastslam.config import FastSLAMParams

    with pytest.raises(ConfigError, match="no_echo_core"):
        FastSLAMParams(no_echo_core=1.5)
    with pytest.raises(ValueError, match="memory_no_echo_core"):
        ObstacleMemory(make_layout(AXES), (4, 4, 4), no_echo_core=-0.1)
    assert FastSLAMParams().no_echo_core is None  # the paper's model by default
