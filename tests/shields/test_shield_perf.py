"""Speed targets of issue 4, as benchmarks (``pytest -m benchmark``; excluded from the default run).

Same measurements as ``safeteleop perf shield``. The env target is checked on the process's CPU
time (simulated seconds per CPU second), which equals the wall-clock figure on a quiet machine
and does not count the time other jobs on a shared machine hold the cores.
"""

from __future__ import annotations

import pytest

from safeteleop_gym.perf.shield import TARGET_BLOCK_US, TARGET_RTF, measure_block, measure_env

pytestmark = pytest.mark.benchmark


def test_decision_block_within_50_us_per_step():
    r = measure_block(iterations=20000)
    assert r["median_us"] <= TARGET_BLOCK_US, r


def test_shielded_env_paper_configuration_at_least_120x_real_time():
    r = measure_env("fastslam", world="room", steps=4000)
    assert r["rtf_cpu"] >= TARGET_RTF, r
