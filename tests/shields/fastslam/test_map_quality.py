"""The map-quality benchmark (``safeteleop perf slam --map-quality``): recall of observed obstacle
cells, agreement and precision of FastSLAM's map against ground truth.

CI-sized: a 30 s loop on the analytic caster (no PyBullet). The full figures (60 s simulator
flight, seeds, both clearing rules, the guard's map) are ``-m benchmark`` and docs/shield.md.
"""

from __future__ import annotations

import math

import pytest

from safeteleop_gym.perf import slam as S


@pytest.fixture(scope="module")
def synthetic_room():
    return S.load_flight("synthetic", "room", 30.0, 0)


def test_paper_configuration_keeps_most_of_what_it_saw(synthetic_room):
    flight, world = synthetic_room
    (row,) = S.map_quality_study(
        flight, world, seeds=range(1), configs=((10, 1.0),), rules=("any",), guard=False
    )
    assert row["recall"] >= 0.8 and row["agreement"] >= 0.9
    assert 0.0 < row["precision"] <= 1.0 and row["observed_obstacle_cells"] > 50


def test_map_quality_counts_what_it_should(synthetic_room):
    flight, world = synthetic_room

    class Truth:  # a map equal to the ground truth on its observed cells scores 1
        def map_classes(self):
            import numpy as np

            from shields.fastslam import FREE, OCCUPIED

            g = world.occupancy_grid(1.0)
            data = np.where(g.data, OCCUPIED, FREE).astype(np.int8)
            return type(g)(data, g.origin, g.resolution)

    q = S.map_quality(Truth(), world)
    assert q["agreement"] == 1.0 and q["recall"] == 1.0 and q["precision"] == 1.0


@pytest.mark.benchmark
def test_map_quality_benchmark_on_the_simulator_flight():
    flight, world = S.load_flight("env", "room", 60.0, 0)
    rows = S.map_quality_study(flight, world, seeds=range(2))
    S.print_map_quality(rows)
    paper = next(
        r for r in rows if (r["particles"], r["resolution"], r["clear_occupied"]) == (10, 1.0, "any")
    )
    assert paper["agreement"] >= 0.85 and paper["recall"] >= 0.7  # measured 0.88 / 0.77, docs/shield.md
    assert all(math.isfinite(r["recall"]) for r in rows)
