"""FastSLAM's must-show measurements: accuracy against dead reckoning, map agreement, speed, memory.

The benchmarks run with ``.venv/bin/python -m pytest -m benchmark -s
tests/shields/fastslam/test_fastslam_benchmark.py``: a 60 s flight round the pillars of ``room``
in the simulator, replayed through the filter: accuracy against dead reckoning with the same motion
model (``measurement_update=False``) and map agreement with ground truth, then the speed and
memory targets. Numbers are recorded in docs/performance.md. A CI-sized version of the accuracy
claim (a 30 s flight, five seeds) runs on every change.
"""

from __future__ import annotations

import numpy as np
import pytest

from safeteleop_gym.perf.slam import accuracy_run, record_env_flight, time_filter
from safeteleop_gym.worlds import load_world

SEEDS = range(3)
CI_SEEDS = range(5)


def test_filter_beats_dead_reckoning_ci_sized():
    """The first 30 s of the benchmark's flight, five seeds each. Measured: the filter 0.18 m mean
    error (0.12-0.24 per seed), dead reckoning with the same motion model 0.22 m (0.19-0.28);
    per seed the two overlap, so the claim is the mean over the seeds, as in the benchmark."""
    flight = record_env_flight("room", seconds=30.0, seed=0)
    world = load_world("room")
    slam = [accuracy_run(flight, world, 30, 0.25, s, True)["mean_error_m"] for s in CI_SEEDS]
    dead = [accuracy_run(flight, world, 30, 0.25, s, False)["mean_error_m"] for s in CI_SEEDS]
    assert min(dead) > 0.1  # precondition: dead reckoning does drift in 30 s (else nothing to beat)
    assert np.mean(slam) < np.mean(dead), (slam, dead)


@pytest.fixture(scope="module")
def flight():
    return record_env_flight("room", seconds=60.0, seed=0)


@pytest.fixture(scope="module")
def world():
    return load_world("room")


@pytest.mark.benchmark
def test_filter_beats_dead_reckoning_at_30_particles_and_quarter_metre(flight, world):
    slam = [accuracy_run(flight, world, 30, 0.25, s, True) for s in SEEDS]
    dead = [accuracy_run(flight, world, 30, 0.25, s, False) for s in SEEDS]
    mean_slam = np.mean([r["mean_error_m"] for r in slam])
    mean_dead = np.mean([r["mean_error_m"] for r in dead])
    print(f"30 @ 0.25 m: filter {mean_slam:.3f} m, dead reckoning {mean_dead:.3f} m")
    assert mean_slam < mean_dead
    assert min(r["agreement"] for r in slam) >= 0.85


@pytest.mark.benchmark
@pytest.mark.parametrize("particles", [10, 30])
def test_map_agreement_at_one_metre(flight, world, particles):
    runs = [accuracy_run(flight, world, particles, 1.0, s, True) for s in SEEDS]
    agreement = [r["agreement"] for r in runs]
    print(f"{particles} @ 1 m: agreement {np.round(agreement, 3)}")
    assert np.mean(agreement) >= 0.85


@pytest.mark.benchmark
def test_paper_configuration_speed(flight):
    tm = time_filter(flight, 10, 1.0)
    print(tm)
    assert tm.cpu_median_us <= 100.0


@pytest.mark.benchmark
def test_hundred_particles_at_quarter_metre_speed_and_memory(flight):
    tm = time_filter(flight, 100, 0.25)
    print(tm)
    assert tm.cpu_median_us <= 3000.0
    assert tm.map_mb <= 400.0
