"""The floor-echo filter's kernel (``_floor_kernels.floor_echoes``) against its Python twin."""

from __future__ import annotations

import math

import numpy as np

from safeteleop_gym import SensorFrame, SonarStatus
from safeteleop_gym.sensors.presets import load_sensors
from shields.fastslam.floor_echo import FloorEchoFilter


def test_kernel_rejects_what_the_python_rejects():
    layout = load_sensors("paper-sim")[0]
    fast, slow = FloorEchoFilter(layout), FloorEchoFilter(layout)
    slow.use_kernel = False
    probe = FloorEchoFilter(layout)
    rng = np.random.default_rng(7)
    n = layout.n
    rejected = 0
    for _ in range(4000):
        attitude = rng.uniform(-0.6, 0.6, 3)
        if rng.random() < 0.03:
            attitude[rng.integers(2)] = math.nan
        altitude = float(rng.uniform(-0.3, 4.0)) if rng.random() > 0.05 else math.nan
        status = rng.choice(np.array([0, 1, 2], dtype=np.int8), n, p=[0.7, 0.2, 0.1])
        ranges = rng.uniform(0.1, 6.0, n)
        floor = probe.floor_ranges(
            SensorFrame(0.0, ranges, status, altitude, attitude, np.full(3, np.nan), layout)
        )
        for m, i in enumerate(probe._index_list):  # some readings right at the floor's range
            if math.isfinite(floor[m]) and rng.random() < 0.3:
                ranges[i] = floor[m] - probe.tolerance + rng.choice([-1e-12, 0.0, 1e-12])
        ranges[status != SonarStatus.VALID] = math.nan
        frame = SensorFrame(0.0, ranges, status, altitude, attitude, np.full(3, np.nan), layout)
        a, b = fast(frame), slow(frame)
        assert (a is frame) == (b is frame)
        assert a.sonar_status.tobytes() == b.sonar_status.tobytes()
        assert a.sonar_range.tobytes() == b.sonar_range.tobytes()
        rejected += a is not frame
    assert fast.rejected == slow.rejected and 500 < rejected < 3500
