"""safeteleop reproduce: one quick end-to-end run (two seeds each), its JSON and what it must show.

Every claim is checked at every seed of the run, with its precondition stated (a rest to measure,
a second stop to compare); the statistics the docs quote are checked against the per-seed values
they summarise, so a summary that drifts from its flights fails here.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from safeteleop_gym.cli import main
from safeteleop_gym.reproduce import PAPER
from safeteleop_gym.reproduce.cli import QUICK, RESULTS_FILE
from safeteleop_gym.reproduce.table1 import CHECKS, matches

FIGURES = [f"fig{i}.png" for i in range(6, 14)] + ["table1_sweep.png"]
SEEDS = QUICK["flight_seeds"]


@pytest.fixture(scope="module")
def reproduced(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce")
    assert main(["reproduce", "--out", str(out), "--quick"]) == 0
    return out, json.loads((out / RESULTS_FILE).read_text())


def values(spread: dict) -> list:
    """The per-seed values of a spread, every one present (the precondition of a claim over seeds)."""
    assert spread["missing"] == 0, spread
    return spread["values"]


def test_writes_every_figure_and_the_json(reproduced):
    out, doc = reproduced
    for name in FIGURES:
        path = out / name
        assert path.stat().st_size > 10_000, name
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    sections = {"scenario1", "scenario2", "real_world", "table1", "table1_hand_placed", "paper", "meta"}
    assert set(doc) == sections
    assert doc["paper"] == json.loads(json.dumps(PAPER))
    assert doc["meta"]["flight_seeds"] == SEEDS and doc["meta"]["runs"] == QUICK["runs"]


def test_spreads_summarise_their_seeds(reproduced):
    s1 = reproduced[1]["scenario1"]
    for key in ("first_stop_m", "end_distance_m", "time_wall_found_s"):
        v = values(s1[key])
        assert len(v) == SEEDS
        assert (s1[key]["min"], s1[key]["max"]) == (min(v), max(v))
        assert s1[key]["median"] == pytest.approx(float(np.median(v)), abs=1e-4)
    assert values(s1["first_stop_m"])[0] == pytest.approx(s1["flight"]["first_stop_m"], abs=1e-4)


def test_scenario1_comes_to_rest_short_of_the_wall_at_every_seed(reproduced):
    s = reproduced[1]["scenario1"]
    assert s["seeds"] == SEEDS and s["collisions"] == 0
    first, end = values(s["first_stop_m"]), values(s["end_distance_m"])
    assert all(0.5 <= d <= 2.5 for d in first), first  # the paper: about 1.3 m
    # The pilot keeps pushing after the first rest and the Slow level lets it creep: the end is
    # never farther than the first rest, and never touching (the hull's clearance stays positive).
    assert all(e <= f + 0.05 for e, f in zip(end, first, strict=True)), (first, end)
    assert min(values(s["min_clearance_m"])) > 0.0
    # Full speed is commanded and flown until the wall is found; the rest comes after it.
    assert min(values(s["max_speed_mps"])) > 2.5
    found, stop = values(s["time_wall_found_s"]), values(s["first_stop_time_s"])
    assert all(0.0 < f < t for f, t in zip(found, stop, strict=True)), (found, stop)
    assert min(values(s["oscillations"])) >= 1  # Fig. 6: the distance saws while mapping ahead


def test_scenario2_stops_twice_without_collision(reproduced):
    s = reproduced[1]["scenario2"]
    assert s["seeds"] == SEEDS and s["collisions"] == 0
    farther = s["second_farther"]
    # Every seed either has two stops to compare or is counted as having no second one.
    assert farther["n"] + s["no_second_stop"] == SEEDS
    diffs = [d for d in s["second_minus_first_m"]["values"] if d is not None]
    assert len(diffs) == farther["n"] and farther["k"] == sum(d > 0 for d in diffs)
    first = values(s["first_stop_m"])
    assert all(0.4 < d < 3.5 for d in first), first
    # The map puts the wall where it is, to a cell and the drift of the estimate (Fig. 9).
    assert max(abs(e) for e in values(s["map_wall_error_m"])) <= 1.5
    assert min(values(s["min_clearance_m"])) > 0.0


def test_real_world_beats_its_yardstick(reproduced):
    r = reproduced[1]["real_world"]
    assert r["runs"] == QUICK["runs"] and (r["sigma_x"], r["sigma_y"], r["sigma_z"]) == (0.3, 0.3, 0.0)
    errors, positions = np.array(r["errors_m"]), np.array(r["positions"])
    assert errors.shape == (QUICK["runs"], len(positions)) and len(positions) >= 8
    assert np.all(np.isfinite(errors))
    assert r["mean_error_m"] == pytest.approx(errors.mean(), abs=1e-3)
    assert values(r["run_mean_error_m"]) == pytest.approx(list(errors.mean(axis=1)), abs=1e-3)
    # The yardstick integrates the same inputs without noise: the carried vehicle commands nothing,
    # so its estimate stays at the start and its error is each pose's distance from the start.
    travelled = np.linalg.norm(positions - positions[0], axis=1)
    assert r["yardstick_errors_m"] == pytest.approx(list(travelled), abs=1e-6)
    # The filter localises: every run beats the yardstick and the random walk without update.
    assert max(values(r["run_mean_error_m"])) < r["yardstick_mean_error_m"]
    assert r["run_mean_error_m"]["median"] < r["random_walk_mean_error_m"]["median"]
    assert errors[:, 0].max() < 1.5  # the start is known
    # About half the known cells of the flight layer agree with the true-pose map (0.4-0.6 over ten
    # runs): a drifting estimate draws the walls a cell off. Chance among three classes is a third.
    assert 0.4 <= min(values(r["map_agreement"])) <= 1.0


def test_table1_sweep_shares_count_the_drawn_poses(reproduced):
    t = reproduced[1]["table1"]
    seeds, trials = QUICK["sweep_seeds"], QUICK["sweep_trials"]
    assert (t["seeds"], t["trials"]) == (seeds, trials) and len(t["runs"]) == seeds
    flat = [rows for mine in t["runs"] for rows in mine]
    assert len(flat) == seeds * trials and all(len(rows) == 5 for rows in flat)
    checks = [matches(rows) for rows in flat]
    for check in CHECKS:
        for k in range(5):
            assert t["position"][check][k]["k"] == sum(m[check][k] for m in checks)
            assert t["position"][check][k]["n"] == len(flat)
        assert t["overall"][check]["n"] == 5 * len(flat)
    # The poses are drawn, not placed: the true distances to the wall differ between draws.
    walls = [rows[4]["wall_m"] for rows in flat]
    assert len({round(w, 3) for w in walls}) == len(walls)
    for rows in flat:
        assert [r["position"] for r in rows] == [1, 2, 3, 4, 5]
        assert all(r["class"] in ("U", "O") and r["decision"] in ("User", "Override") for r in rows)
        assert all(0 < r["d_mapping"] < 8 for r in rows)
        assert all(r["d_reactive"] is None or r["d_reactive"] > 0 for r in rows)


def test_table1_hand_placed_is_the_papers_at_the_first_seeds(reproduced):
    """The hand-placed poses are built to give the paper's rows (labelled so in the docs; 19 of 20
    seeds do): a regression check of the stages at seeds 0 and 1, not evidence."""
    h = reproduced[1]["table1_hand_placed"]
    assert h["seeds"] == QUICK["hand_placed_seeds"]
    assert h["classes"] == [PAPER["table1"]["class"]] * h["seeds"]
    assert h["decisions"] == [PAPER["table1"]["decision"]] * h["seeds"]
    assert h["rows_match"]["reactive"]["k"] == h["seeds"]


def test_only_and_bad_flags(tmp_path, capsys):
    argv = ["reproduce", "--out", str(tmp_path), "--only", "table1", "--sweep-seeds", "1"]
    assert main([*argv, "--sweep-trials", "1", "--no-figures"]) == 0
    doc = json.loads((tmp_path / RESULTS_FILE).read_text())
    assert set(doc) == {"table1", "paper", "meta"} and doc["table1"]["trials"] == 1
    assert not list(tmp_path.glob("*.png"))
    # Bad input: one line on stderr and exit code 2 (safeteleop_gym.cli), not a traceback.
    assert main(["reproduce", "--out", str(tmp_path), "--only", "scenario9"]) == 2
    assert "error: --only: unknown experiment 'scenario9'" in capsys.readouterr().err
    assert main(["reproduce", "--out", str(tmp_path), "--runs", "0"]) == 2
    assert "error: --runs" in capsys.readouterr().err


def test_json_has_no_nan(reproduced):
    text = (reproduced[0] / RESULTS_FILE).read_text()
    assert "NaN" not in text and "Infinity" not in text
    assert not math.isnan(reproduced[1]["scenario1"]["flight"]["end_distance_m"])
