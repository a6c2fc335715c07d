"""The soak benchmark (``safeteleop perf soak``): its measurements, and the hour itself (a benchmark)."""

from __future__ import annotations

import argparse
import mmap

import numpy as np
import pytest

from safeteleop_gym.perf import soak


def _args(**kw) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    soak.add_arguments(parser)
    args = parser.parse_args([])
    for k, v in kw.items():
        setattr(args, k, v)
    return args


def test_rss_reads_proc_and_sees_an_allocation():
    # Fresh anonymous pages, each touched: a malloc'd block can come from memory the process
    # already holds (in a pytest-xdist worker at 850 MB, RSS did not move for 40 MB of np.ones).
    size = 40 * 2**20
    before = soak.rss_mb()
    with mmap.mmap(-1, size) as block:
        for offset in range(0, size, mmap.PAGESIZE):
            block[offset] = 1
        after = soak.rss_mb()
    assert 10 < before < 1e5 and after - before > 30


def _series(rss, cpu):
    pairs = enumerate(zip(rss, cpu, strict=True))
    return [{"minute": i + 1, "rss_mb": r, "cpu_ms_mean": c, "step_ms_mean": c} for i, (r, c) in pairs]


def test_verdict_tells_flat_from_growing():
    flat = soak._verdict(_series([200.0] * 60, [0.5] * 60), 20.0, 0.25)
    assert flat["flat_memory"] and flat["flat_time"] and abs(flat["rss_slope_mb_per_hour"]) < 1e-6
    leak = soak._verdict(_series(list(200.0 + np.arange(60.0)), list(0.5 + 0.01 * np.arange(60))), 20.0, 0.25)
    assert not leak["flat_memory"] and not leak["flat_time"]
    assert leak["rss_slope_mb_per_hour"] == pytest.approx(60.0)
    assert soak._verdict(_series([1.0] * 5, [1.0] * 5), 20, 0.25)["flat_memory"] is None


def test_a_short_soak_writes_its_series(tmp_path):
    args = _args(hours=20.0 / 3600, sample_every=5.0, out=str(tmp_path), no_plot=True)
    result = soak.soak(args, echo=lambda *a: None)
    paths = soak.write(result, tmp_path, plot=False)
    assert [p.name for p in paths] == ["soak.json", "soak.csv"]
    s = result["series"]
    assert [r["sim_time_s"] for r in s] == pytest.approx([5.0, 10.0, 15.0, 20.0])
    assert all(r["rss_mb"] > 0 and r["step_ms_mean"] > 0 and r["map_mb"] > 0 and r["tiles"] > 0 for r in s)
    assert (tmp_path / "soak.csv").read_text().count("\n") == 5


def test_soak_flies_the_sensor_suite_it_is_given(monkeypatch, tmp_path):
    import gymnasium as gym

    made = []
    real_make = gym.make
    monkeypatch.setattr(gym, "make", lambda *a, **kw: made.append(kw) or real_make(*a, **kw))
    args = _args(hours=5.0 / 3600, sample_every=5.0, sensors="multiranger", shield="fastslam-guard")
    result = soak.soak(args, echo=lambda *a: None)
    assert made[0]["sensors"] == "multiranger"
    assert result["settings"]["sensors"] == "multiranger"
    assert result["series"][0]["dead_reckoning_drift_m"] is not None
    assert _args().sensors == "paper-sim"


@pytest.mark.benchmark
def test_soak_one_simulated_hour_memory_and_step_time_flat(tmp_path):
    """One simulated hour of fastslam-shielded flight (``safeteleop perf soak``): a few minutes."""
    args = _args(out=str(tmp_path))
    result = soak.soak(args)
    soak.write(result, tmp_path, plot=False)
    v = result["verdict"]
    assert len(result["series"]) == 60
    assert v["flat_memory"], v
    assert v["flat_time"], v
