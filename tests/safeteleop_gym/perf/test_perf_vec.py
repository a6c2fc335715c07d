"""``safeteleop perf vec``: the table of single / sync / async env-steps per second (CI-sized runs)."""

from __future__ import annotations

import pytest

from safeteleop_gym import cli
from safeteleop_gym.perf.vec import format_table, measure, message_costs, summarize


@pytest.mark.parametrize("mode", ["single", "apart", "native", "native-nospin", "sync", "async", "sb3"])
def test_measure_counts_env_steps_of_every_worker(mode):
    # 80 steps: a worker's CPU time is read from /proc in 10 ms ticks (20 steps of ~0.35 ms read 0).
    r = measure(mode, workers=2, shield=None, steps=80, warmup=2)
    workers = 1 if mode == "single" else 2
    assert r["workers"] == workers and r["steps"] == 80 * workers
    assert r["env_steps_per_s"] == pytest.approx(r["steps"] / r["wall_s"])
    if mode in (
        "apart",
        "native",
        "native-nospin",
        "async",
        "sb3",
    ):  # the workers' CPU time is read from their processes
        assert r["workers_cpu_s"] > 0
    else:
        assert r["workers_cpu_s"] == 0


def test_summary_gives_ratios_to_the_single_env_of_the_same_shield():
    runs = [
        {"shield": s, "mode": m, "workers": w, "env_steps_per_s": v, "cpu_us_per_env_step": 1.0}
        for s, m, w, v in [
            ("none", "single", 1, 100.0),
            ("none", "single", 1, 120.0),
            ("none", "async", 2, 180.0),
            ("fastslam", "single", 1, 50.0),
            ("fastslam", "async", 2, 90.0),
        ]
    ]
    table = summarize(runs)
    assert table[("none", "single", 1)]["median"] == 110.0
    assert table[("none", "async", 2)]["ratio"] == pytest.approx(180.0 / 110.0)
    assert table[("fastslam", "async", 2)]["ratio"] == pytest.approx(1.8)
    text = format_table(table, [2], ["single", "async"])
    assert "| none | 110 (100-120) | 180 |" in text
    assert "| fastslam: ratio to single | 1.00x | 1.80x |" in text


def test_perf_vec_rejects_an_unknown_mode(capsys):
    assert cli.main(["perf", "vec", "--modes", "single,threads"]) == 2
    assert "--modes: unknown 'threads'" in capsys.readouterr().out


def test_message_costs_times_every_part_of_the_crossing():
    costs = message_costs("fastslam", steps=20)
    parts = ("dumps_us", "loads_us", "merge_us", "write_us", "gather_us")
    assert costs["shield"] == "fastslam" and all(costs[p] > 0 for p in parts)


def test_ratios_pair_each_round_with_the_same_rounds_single_env():
    # The machine sped up in round 2 for the single env only: the pairs say 1.5x in two rounds of three.
    rates = {"single": (100.0, 200.0, 400.0), "native": (150.0, 300.0, 200.0)}
    runs = [
        {
            "shield": "none",
            "mode": m,
            "workers": 1 if m == "single" else 2,
            "round": r,
            "env_steps_per_s": v[r],
            "cpu_us_per_env_step": 1.0,
        }
        for m, v in rates.items()
        for r in range(3)
    ]
    table = summarize(runs)
    assert table[("none", "native", 2)]["median"] == table[("none", "single", 1)]["median"] == 200.0
    assert table[("none", "native", 2)]["ratio"] == pytest.approx(1.5)
