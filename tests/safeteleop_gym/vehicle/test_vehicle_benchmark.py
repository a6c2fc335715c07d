"""Speed of one control period of the vehicle (run with ``pytest -m benchmark``)."""

from __future__ import annotations

import time

import numpy as np
import pytest

from safeteleop_gym.vehicle import Quadrotor


@pytest.mark.benchmark
def test_step_of_one_control_period_is_well_under_30_us():
    quad = Quadrotor()
    quad.reset((0.0, 0.0, 1.5))
    command = np.array([3.0, 1.0, 0.2, 0.5])
    for _ in range(200):  # compile and warm up
        quad.step(command, 0.05)
    best = np.inf
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(2000):
            quad.step(command, 0.05)
        best = min(best, (time.perf_counter() - t0) / 2000)
    print(f"Quadrotor.step(command, 0.05): {best * 1e6:.1f} us (50 physics substeps)")
    assert best < 30e-6
