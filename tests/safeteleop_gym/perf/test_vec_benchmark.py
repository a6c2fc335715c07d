"""The vector env's targets, as benchmarks (``pytest -m benchmark``; excluded from the default run).

Same measurements as ``safeteleop perf vec``. Two sub-envs in two processes must deliver at least
1.6x the single env's env-steps per wall-clock second, and in one process at least 0.95x: wall
time, because the question is whether the second core is used. So run these on an idle machine
(load average below 1.5 on 2 cores); other jobs holding the cores fail them for want of a core.
"""

from __future__ import annotations

import statistics

import pytest

from safeteleop_gym.perf.vec import TARGET_ASYNC, TARGET_SYNC, measure

pytestmark = pytest.mark.benchmark


def _ratio(mode: str, shield: str | None, rounds: int = 3) -> float:
    """Median over interleaved rounds of the mode's env-steps/s over the single env's."""
    ratios = []
    for r in range(rounds):
        single = measure("single", shield=shield, steps=1500, warmup=150, seed=r)
        vector = measure(mode, workers=2, shield=shield, steps=1500, warmup=150, seed=r)
        ratios.append(vector["env_steps_per_s"] / single["env_steps_per_s"])
    return statistics.median(ratios)


@pytest.mark.parametrize("shield", [None, "fastslam"])
@pytest.mark.parametrize("mode", ["native", "sb3"])
def test_two_processes_at_least_1_6x_one_env(mode, shield):
    assert _ratio(mode, shield) >= TARGET_ASYNC


@pytest.mark.parametrize("shield", [None, "fastslam"])
def test_one_process_at_least_0_95x_one_env(shield):
    assert _ratio("native-sync", shield) >= TARGET_SYNC
