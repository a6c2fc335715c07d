"""The benchmark's parts: matrix and keys, episode statistics, the store, Wilson intervals, summary."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from safeteleop_gym.bench.episode import METRIC_KEYS, EpisodeStats, pilot_seed
from safeteleop_gym.bench.matrix import EpisodeSpec, build_matrix, row_key
from safeteleop_gym.bench.store import EPISODES_FILE, EpisodeStore, encode_row, read_rows
from safeteleop_gym.bench.summary import markdown, summarize, wilson_interval
from safeteleop_gym.errors import ConfigError

# --- matrix ----------------------------------------------------------------------------------------


def test_matrix_covers_every_cell_and_seed_once_with_stable_keys():
    specs = build_matrix(
        ["a", "b"], ["none", "fastslam"], ["room"], ["none", "mild"], episodes=3, max_steps=10, seed_offset=5
    )
    assert len(specs) == 2 * 2 * 2 * 3
    keys = [s.key for s in specs]
    assert len(set(keys)) == len(keys)
    assert {s.seed for s in specs} == {5, 6, 7}
    assert specs[0].key == "a|none|room|none|5"
    again = build_matrix(
        ["b", "a"], ["fastslam", "none"], ["room"], ["mild", "none"], episodes=3, max_steps=10, seed_offset=5
    )
    assert set(keys) == {s.key for s in again}  # the key depends on the episode, not on the order
    # consecutive specs share an environment configuration
    configs = [(s.world, s.faults, s.shield) for s in specs]
    assert sum(a != b for a, b in zip(configs, configs[1:], strict=False)) == 3


def test_matrix_rejects_bad_input_naming_the_field():
    with pytest.raises(ConfigError, match="episodes"):
        build_matrix(["a"], ["none"], ["room"], episodes=0, max_steps=10)
    with pytest.raises(ConfigError, match="pilots"):
        build_matrix([" "], ["none"], ["room"], episodes=1, max_steps=10)
    with pytest.raises(ConfigError, match="max_steps"):
        EpisodeSpec("a", "none", "room", "none", 0, max_steps=0)
    with pytest.raises(ConfigError, match="world"):
        EpisodeSpec("a", "none", "ro|om", "none", 0, max_steps=5)


def test_row_key_rebuilds_the_key_of_rows_without_one():
    s = EpisodeSpec("a", "px4", "room", "none", 4, max_steps=5)
    assert row_key({"pilot": "a", "shield": "px4", "world": "room", "seed": 4}) == s.key


def test_pilot_seed_is_deterministic_and_not_the_env_seed():
    assert pilot_seed(7) == pilot_seed(7)
    seeds = [pilot_seed(i) for i in range(100)]
    assert len(set(seeds)) == 100 and all(p != i for i, p in enumerate(seeds))


# --- episode statistics -------------------------------------------------------------------------------


def _shield(level, pa, aa):
    return {
        "level": level,
        "overridden": level != "none",
        "pilot_action": np.array(pa, float),
        "applied_action": np.array(aa, float),
    }


def test_episode_stats_reduce_steps_to_the_row_metrics():
    st = EpisodeStats(dt=0.5)
    st.reset({"min_clearance": 3.0, "position": np.zeros(3)})
    infos = [
        {
            "min_clearance": 2.0,
            "velocity": [3.0, 4.0, 0.0],
            "shield": _shield("none", [1, 0, 0, 0], [1, 0, 0, 0]),
        },
        {
            "min_clearance": 1.0,
            "velocity": [0.0, 1.0, 0.0],
            "shield": _shield("slow", [1, 0, 0, 0], [0.4, 0, 0, 0]),
        },
        {
            "min_clearance": 0.0,
            "velocity": [0.0, 0.0, 0.0],
            "collision": True,
            "shield": _shield("stop", [0, 1, 0, 0], [0, 0, 0, 0]),
        },
        {
            "min_clearance": 0.0,
            "velocity": [0.0, 0.0, 0.0],
            "collision": True,
            "success": True,
            "shield": _shield("evasive", [1, 0, 0, 0], [-1, 0, 0, 0]),
        },
    ]
    for i, info in enumerate(infos):
        st.step(info, terminated=i == 3)
    m = st.metrics()
    assert set(m) == set(METRIC_KEYS)
    assert m["collision"] and m["success"] and m["outcome"] == "collision"
    assert m["steps"] == 4 and m["sim_time_s"] == 2.0
    assert m["min_clearance_m"] == 0.0
    assert m["mean_speed_mps"] == pytest.approx((5 + 1 + 0 + 0) / 4)
    assert m["intervention_rate"] == pytest.approx(0.75)
    assert [m[f"frac_{lv}"] for lv in ("none", "slow", "stop", "evasive")] == [0.25] * 4
    assert m["mean_command_deviation"] == pytest.approx((0 + 0.6 + 1 + 2) / 4)
    # two consecutive collision steps are one collision event: 1 per 2 s = 30 per minute
    assert m["collisions_per_min"] == pytest.approx(30.0)
    assert m["time_to_goal_s"] == pytest.approx(2.0)


def test_episode_stats_without_shield_or_velocity():
    st = EpisodeStats(dt=0.1)
    st.reset({"position": np.zeros(3), "min_clearance": float("nan")})
    for k in range(1, 11):
        st.step({"position": np.array([0.2 * k, 0, 0]), "min_clearance": 5.0}, truncated=k == 10)
    m = st.metrics()
    assert m["mean_speed_mps"] == pytest.approx(2.0)  # from the displacement per period
    assert m["frac_none"] == 1.0 and m["intervention_rate"] == 0.0 and m["mean_command_deviation"] == 0.0
    assert m["outcome"] == "time_limit" and m["time_to_goal_s"] is None and not m["collision"]
    assert m["min_clearance_m"] == 5.0


def test_episode_stats_reject_an_unknown_threat_level():
    st = EpisodeStats(dt=0.1)
    with pytest.raises(ValueError, match="level"):
        st.step({"shield": {"level": "panic"}})


# --- the store ------------------------------------------------------------------------------------


def _row(seed, **kw):
    spec = EpisodeSpec("straight", "none", "room", "none", seed, max_steps=10)
    return {
        "key": spec.key,
        "pilot": "straight",
        "shield": "none",
        "world": "room",
        "faults": "none",
        "seed": seed,
        "collision": bool(seed % 2),
        **kw,
    }


def test_store_appends_durably_and_resumes_by_key(tmp_path):
    with EpisodeStore(tmp_path) as st:
        assert st.append(_row(0)) and st.append(_row(1))
        assert not st.append(_row(1))  # exactly once
    with EpisodeStore(tmp_path) as st:
        assert st.keys == {_row(0)["key"], _row(1)["key"]}
        st.append(_row(2, min_clearance_m=float("nan")))
    lines = (tmp_path / EPISODES_FILE).read_text().splitlines()
    assert len(lines) == 3
    assert json.loads(lines[2])["min_clearance_m"] is None  # strict JSON: NaN is written as null


def test_store_recovers_a_truncated_last_line(tmp_path):
    with EpisodeStore(tmp_path) as st:
        for s in range(3):
            st.append(_row(s))
    path = tmp_path / EPISODES_FILE
    text = path.read_text()
    path.write_text(text + encode_row(_row(3))[:17])  # a run killed mid-write
    with pytest.warns(RuntimeWarning, match="unreadable"):
        st = EpisodeStore(tmp_path)
    with st:
        assert st.recovered_lines == 1 and len(st) == 3
        assert _row(3)["key"] not in st
        st.append(_row(3))
    rows, bad = read_rows(path)
    assert bad == 0 and [r["seed"] for r in rows] == [0, 1, 2, 3]


def test_store_can_drop_error_rows_to_retry_them(tmp_path):
    with EpisodeStore(tmp_path) as st:
        st.append(_row(0))
        st.append(_row(1, error="ValueError: x"))
    with EpisodeStore(tmp_path, retry_errors=True) as st:
        assert st.retried_errors == 1 and _row(1)["key"] not in st
    assert len(read_rows(tmp_path / EPISODES_FILE)[0]) == 1


def test_store_refuses_a_second_writer(tmp_path):
    with EpisodeStore(tmp_path), pytest.raises(ConfigError, match="in use"):
        EpisodeStore(tmp_path)


# --- statistics ------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("k", "n", "low", "high"),
    [
        (0, 10, 0.0, 0.2775),
        (5, 10, 0.2366, 0.7634),
        (10, 10, 0.7225, 1.0),
        (1, 100, 0.00177, 0.05448),
    ],
)
def test_wilson_interval_matches_published_values(k, n, low, high):
    lo, hi = wilson_interval(k, n)
    assert lo == pytest.approx(low, abs=2e-4) and hi == pytest.approx(high, abs=2e-4)


def test_wilson_interval_edge_cases():
    assert wilson_interval(0, 0) == (0.0, 1.0)
    with pytest.raises(ValueError):
        wilson_interval(3, 2)


def _episode(shield, seed, collision, clearance, **kw):
    return {
        **_row(seed),
        "shield": shield,
        "key": f"p|{shield}|w|none|{seed}",
        "pilot": "p",
        "world": "w",
        "collision": collision,
        "success": not collision,
        "sim_time_s": 30.0,
        "min_clearance_m": clearance,
        "mean_speed_mps": 2.0,
        "intervention_rate": 0.1,
        "collisions_per_min": 2.0 * collision,
        "time_to_goal_s": None if collision else 12.0,
        "mean_command_deviation": 0.0,
        "frac_none": 1.0,
        "frac_slow": 0.0,
        "frac_stop": 0.0,
        "frac_evasive": 0.0,
        "error": None,
        **kw,
    }


def test_summary_per_cell_excludes_error_rows():
    rows = [_episode("none", s, s < 8, 0.0 if s < 8 else 1.0) for s in range(10)]
    rows += [_episode("fastslam", s, s == 0, 0.1 * s) for s in range(10)]
    rows.append({**_episode("fastslam", 99, False, None), "error": "ValueError: x", "collision": None})
    cells = summarize(rows)
    by = {c["shield"]: c for c in cells}
    assert by["none"]["collision_rate"] == 0.8 and by["fastslam"]["collision_rate"] == 0.1
    assert by["fastslam"]["n"] == 10 and by["fastslam"]["n_errors"] == 1
    assert (by["fastslam"]["collision_ci_low"], by["fastslam"]["collision_ci_high"]) == wilson_interval(1, 10)
    assert by["fastslam"]["min_clearance_p50_m"] == pytest.approx(0.45)
    assert by["none"]["time_to_goal_s"] == 12.0 and by["none"]["success_rate"] == pytest.approx(0.2)
    # 8 collisions in 10 x 30 s = 5 minutes
    assert by["none"]["collisions_per_min"] == pytest.approx(8 / 5)
    assert [c["shield"] for c in cells] == ["none", "fastslam"]  # baselines first
    md = markdown(cells)
    assert "| w | p | 80 [49–94] | 10 [2–40] |" in md
    assert "1 error rows" in md
    assert not any(isinstance(v, float) and math.isnan(v) for c in cells for v in c.values())


def test_summary_and_plots_survive_a_cell_of_only_error_rows(tmp_path):
    from safeteleop_gym.bench import plots

    rows = [{**_episode("none", s, True, 0.0)} for s in range(3)]
    rows += [
        {
            **_episode("fastslam", s, False, None),
            "error": "WorkerDied: x",
            "collision": None,
            "success": None,
            "sim_time_s": None,
        }
        for s in range(3)
    ]
    cells = summarize(rows)
    bad = next(c for c in cells if c["shield"] == "fastslam")
    assert bad["n"] == 0 and bad["n_errors"] == 3 and bad["collision_rate"] is None
    assert "3 error rows" in markdown(cells)
    assert plots.plot_collision_rates(cells, tmp_path / "c.png").stat().st_size > 0
    assert plots.plot_clearance(rows, tmp_path / "h.png").stat().st_size > 0
