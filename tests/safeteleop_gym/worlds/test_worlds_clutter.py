"""Procedural worlds: determinism, variety, clear zones, spacing and reachability."""

from __future__ import annotations

import numpy as np
import pytest

from safeteleop_gym.worlds import World, load_world
from safeteleop_gym.worlds.clutter import _box_footprint, _cylinder_footprint, _footprint_distance

SEEDS = range(20)


@pytest.fixture(scope="module")
def template() -> World:
    return load_world("clutter")


@pytest.fixture(scope="module")
def realized(template: World) -> list[World]:
    return [template.realize(s) for s in SEEDS]


def test_same_seed_same_world(template: World) -> None:
    a, b = template.realize(3), template.realize(3)
    assert a is not b
    assert a.key == b.key and a.to_dict() == b.to_dict()
    assert template.realize(np.random.default_rng(3)).key == a.key


def test_different_seeds_differ(realized: list[World]) -> None:
    assert len({w.key for w in realized}) == len(realized)
    assert len({w.geometry_key for w in realized}) == len(realized)


def test_realized_is_concrete(template: World, realized: list[World]) -> None:
    assert template.is_procedural and template.key != realized[0].key
    for w in realized:
        assert w.procedural is None and not w.is_procedural
        assert w.realize(5) is w
        assert w.name == "clutter"
        np.testing.assert_array_equal(w.start.position, template.start.position)


def test_non_procedural_realize_returns_self() -> None:
    w = load_world("room")
    assert w.realize(0) is w


def test_counts_within_settings(template: World, realized: list[World]) -> None:
    cfg = template.procedural
    for w in realized:
        assert len(w.boxes) <= cfg["boxes"]["count"][1]
        assert len(w.cylinders) <= cfg["cylinders"]["count"][1]
        # The open volume is far from crowded: every drawn obstacle finds a place.
        assert len(w.boxes) >= cfg["boxes"]["count"][0]
        assert len(w.cylinders) >= cfg["cylinders"]["count"][0]


def test_obstacles_stand_on_floor_inside_region(template: World, realized: list[World]) -> None:
    gap = template.procedural["min_gap"]
    lo, hi = template.bounds_min[:2] + gap, template.bounds_max[:2] - gap
    for w in realized:
        for b in w.boxes:
            assert b.center[2] - b.half_extents[2] == pytest.approx(w.floor_z)
        for c in w.cylinders:
            assert c.center[2] - c.height / 2 == pytest.approx(w.floor_z)
            assert np.all(c.center[:2] - c.radius >= lo - 1e-9) and np.all(
                c.center[:2] + c.radius <= hi + 1e-9
            )
        # Dense points of each footprint stay in the shrunk region too (yawed boxes included).
        g = w.occupancy_grid(0.25)
        ij = np.argwhere(g.data[:, :, 1:].any(axis=2))  # above the ground layer
        centres = g.origin[:2] + (ij + 0.5) * g.resolution
        assert np.all(centres >= lo - 0.25) and np.all(centres <= hi + 0.25)


def test_min_gap_between_footprints(template: World, realized: list[World]) -> None:
    gap = template.procedural["min_gap"]
    for w in realized:
        fps = [_box_footprint(b)[0] for b in w.boxes] + [_cylinder_footprint(c)[0] for c in w.cylinders]
        for i in range(len(fps)):
            for j in range(i):
                assert _footprint_distance(fps[i], fps[j]) >= gap - 1e-9


def test_footprint_distance_exact() -> None:
    from safeteleop_gym.worlds.world import Box, Cylinder

    a = _box_footprint(Box([0, 0, 1], [1, 1, 1]))[0]
    b = _box_footprint(Box([3, 0, 1], [1, 1, 1], yaw=np.pi / 4))[
        0
    ]  # diamond whose left tip is at x = 3 - sqrt 2
    assert _footprint_distance(a, b) == pytest.approx(2 - np.sqrt(2))
    cross = _box_footprint(Box([0, 0, 1], [0.1, 3, 1]))[0]
    bar = _box_footprint(Box([0, 0, 1], [3, 0.1, 1]))[0]
    assert _footprint_distance(cross, bar) == 0.0  # a plus sign: no vertex inside the other, yet overlapping
    disk = _cylinder_footprint(Cylinder([0, 3, 1], 0.5, 2))[0]
    assert _footprint_distance(a, disk) == pytest.approx(1.5)


def test_start_and_goal_free_and_clear(template: World, realized: list[World]) -> None:
    clear = template.procedural["clear_radius"]
    for w in realized:
        assert load_world(w.to_dict()).key == w.key  # start and goal pass validation (free, in bounds)
        # The clear zone is measured from the obstacles, so drop the floor out of the way.
        no_floor = World(w.name, w.bounds_min - [0, 0, 100], w.bounds_max, w.boxes, w.cylinders)
        d = no_floor.distance(np.stack([w.start.position, w.goal.position]))
        assert np.all(d > clear)


def _reachable(w: World, radius: float, res: float = 0.25) -> bool:
    """Flood fill at the start's height over cells whose centre has clearance > radius."""
    lo, hi = w.bounds_min[:2], w.bounds_max[:2]
    xs = np.arange(lo[0] + res / 2, hi[0], res)
    ys = np.arange(lo[1] + res / 2, hi[1], res)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    pts = np.stack([gx, gy, np.full_like(gx, w.start.position[2])], axis=-1)
    free = w.distance(pts) > radius
    idx = lambda p: (int((p[0] - lo[0]) // res), int((p[1] - lo[1]) // res))  # noqa: E731
    seen = np.zeros_like(free)
    seen[idx(w.start.position)] = True
    while True:
        grown = seen.copy()
        grown[1:] |= seen[:-1]
        grown[:-1] |= seen[1:]
        grown[:, 1:] |= seen[:, :-1]
        grown[:, :-1] |= seen[:, 1:]
        grown &= free
        if np.array_equal(grown, seen):
            break
        seen = grown
    return bool(seen[idx(w.goal.position)])


def test_goal_reachable(realized: list[World]) -> None:
    # A vehicle of 0.6 m diameter (well under the 1.5 m gap) reaches the goal in every seed.
    assert all(_reachable(w, radius=0.3) for w in realized)


def test_reachability_check_can_fail() -> None:
    wall = load_world(
        {
            "bounds": {"min": [0, -10, 0], "max": [30, 10, 4]},
            "boxes": [{"center": [15, 0, 2], "half_extents": [0.2, 10, 2]}],
            "start": {"position": [2, 0, 1.5]},
            "goal": {"position": [28, 0, 1.5]},
        }
    )
    assert not _reachable(wall, radius=0.3)


def test_crowded_region_places_fewer(template: World) -> None:
    d = template.to_dict()
    d["procedural"]["region"] = {"min": [5.0, -4.0], "max": [12.0, 4.0]}
    d["procedural"]["boxes"]["count"] = 50
    d["procedural"]["max_attempts"] = 20
    w = load_world(d).realize(0)
    assert 0 < len(w.boxes) < 50
    assert load_world(d).realize(0).key == w.key


def test_bad_seed(template: World) -> None:
    with pytest.raises(ValueError, match="seed"):
        template.realize(-1)
    with pytest.raises(ValueError, match="seed"):
        template.realize(1.5)  # type: ignore[arg-type]
