"""Echo attribution across two poses (``echo_consistency``): a wall flown along marks no cell in
front of it; a wall met head-on is attributed as the paper attributes it."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_fastslam_sim import AXES, BoxWorld, make_layout, sense

from shields.fastslam import FastSLAM
from shields.fastslam.cone import layout_rays
from shields.fastslam.echo_history import EchoHistory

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
