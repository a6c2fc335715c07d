"""The OctoMap yardstick of ``safeteleop perf slam --octomap``: the same rays, one map."""

from __future__ import annotations

import numpy as np
import pytest

from safeteleop_gym import SonarStatus
from safeteleop_gym.perf.octomap_anchor import frame_clouds, time_octomap
from safeteleop_gym.perf.slam import Flight

octomap = pytest.importorskip("octomap")


def _flight(make_frame) -> Flight:
    # paper-sim: front, left, back, right, up, down. Front echoes at 2 m, back is INVALID.
    status = [SonarStatus.VALID, SonarStatus.NO_ECHO, SonarStatus.INVALID] + [SonarStatus.NO_ECHO] * 3
    frame = make_frame([2.0, 5.0, np.nan, 5.0, 5.0, 5.0], status, altitude=1.5)
    return Flight([frame], np.zeros((1, 4)), np.array([[0.0, 0.0, 1.5]]), 0.05, np.array([0.0, 0.0, 1.5]))


def test_the_clouds_are_the_filters_rays_to_the_echo_or_to_max_range(make_frame):
    (per_sonar,) = frame_clouds(_flight(make_frame), rings=1)
    assert len(per_sonar) == 5  # the INVALID back sonar carries no evidence
    front_points, front_origin, front_maxrange = per_sonar[0]
    assert front_points.shape == (7, 3) and front_maxrange == -1.0
    np.testing.assert_allclose(np.linalg.norm(front_points - front_origin, axis=1), 2.0)
    left_points, left_origin, left_maxrange = per_sonar[1]
    assert left_maxrange == 5.0
    assert np.all(np.linalg.norm(left_points - left_origin, axis=1) > 5.0)


def test_inserted_echo_is_occupied_and_the_cones_free(make_frame):
    (per_sonar,) = frame_clouds(_flight(make_frame), rings=1)
    tree = octomap.OcTree(0.25)
    for points, origin, maxrange in per_sonar:
        tree.insertPointCloud(points, origin, maxrange=maxrange)
    front_origin = per_sonar[0][1]
    assert tree.isNodeOccupied(tree.search(front_origin + np.array([2.0, 0.0, 0.0])))
    assert not tree.isNodeOccupied(tree.search(front_origin + np.array([1.0, 0.0, 0.0])))
    left_origin = per_sonar[1][1]
    assert not tree.isNodeOccupied(tree.search(left_origin + np.array([0.0, 4.5, 0.0])))


def test_time_octomap_reports_a_median_per_frame(make_frame):
    r = time_octomap(_flight(make_frame), 0.25, rings=1)
    assert r["frames"] == 1 and r["rays_per_frame"] == 35
    assert r["median_us"] > 0 and r["nodes"] > 0
