"""FastSLAM's Must-show measurements (issue 3), as benchmarks.

Run with ``.venv/bin/python -m pytest -m benchmark -s tests/shields/fastslam/test_fastslam_benchmark.py``.

A 60 s flight round the pillars of ``room`` in the simulator, replayed through the filter:
accuracy against dead reckoning with the same motion model and map agreement with ground truth,
then the speed and memory targets. Numbers are recorded in docs/performance.md.
"""

from __future__ import annotations

import numpy as np
import pytest

from safeteleop_gym.perf.slam import accuracy_run, record_env_flight, time_filter
from safeteleop_gym.worlds import load_world

pytestmark = pytest.mark.benchmark

SEEDS = range(3)


@pytest.fixture(scope="module")
def flight():
    return record_env_flight("room", seconds=60.0, seed=0)


@pytest.fixture(scope="module")
def world():
    return load_world("room")


def test_filter_beats_dead_reckoning_at_30_particles_and_quarter_metre(flight, world):
    slam = [accuracy_run(flight, world, 30, 0.25, s, True) for s in SEEDS]
    dead = [accuracy_run(flight, world, 30, 0.25, s, False) for s in SEEDS]
    mean_slam = np.mean([r["mean_error_m"] for r in slam])
    mean_dead = np.mean([r["mean_error_m"] for r in dead])
    print(f"30 @ 0.25 m: filter {mean_slam:.3f} m, dead reckoning {mean_dead:.3f} m")
    assert mean_slam < mean_dead
    assert min(r["agreement"] for r in slam) >= 0.85


@pytest.mark.parametrize("particles", [10, 30])
def test_map_agreement_at_one_metre(flight, world, particles):
    runs = [accuracy_run(flight, world, particles, 1.0, s, True) for s in SEEDS]
    agreement = [r["agreement"] for r in runs]
    print(f"{particles} @ 1 m: agreement {np.round(agreement, 3)}")
    assert np.mean(agreement) >= 0.85


def test_paper_configuration_speed(flight):
    tm = time_filter(flight, 10, 1.0)
    print(tm)
    assert tm.cpu_median_us <= 100.0


def test_hundred_particles_at_quarter_metre_speed_and_memory(flight):
    tm = time_filter(flight, 100, 0.25)
    print(tm)
    assert tm.cpu_median_us <= 3000.0
    assert tm.map_mb <= 400.0
