"""safeteleop reproduce: one quick end-to-end run, its JSON schema and the physics it must show."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from safeteleop_gym.cli import main
from safeteleop_gym.errors import ConfigError
from safeteleop_gym.reproduce import PAPER
from safeteleop_gym.reproduce.cli import RESULTS_FILE

FIGURES = [f"fig{i}.png" for i in range(6, 13)]


@pytest.fixture(scope="module")
def reproduced(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce")
    assert main(["reproduce", "--out", str(out), "--quick"]) == 0
    return out, json.loads((out / RESULTS_FILE).read_text())


def test_writes_every_figure_and_the_json(reproduced):
    out, doc = reproduced
    for name in FIGURES:
        path = out / name
        assert path.stat().st_size > 10_000, name
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    sections = {
        "scenario1",
        "scenario2",
        "real_world",
        "table1",
        "table1_robustness",
        "paper",
        "meta",
        "scenario1_seeds",
        "scenario2_seeds",
    }
    assert sections <= set(doc)
    assert doc["paper"] == json.loads(json.dumps(PAPER))


def test_scenario1_stops_short_of_the_wall_without_collision(reproduced):
    s = reproduced[1]["scenario1"]
    assert s["collision"] is False
    assert 0.5 <= s["stop_distance_m"] <= 2.5
    assert s["min_distance_m"] > 0.38  # the hull radius: it never touched
    # The shield's own distance at rest is the paper's Fig. 6 quantity: near the truth (1 m cells).
    assert abs(s["stop_distance_estimated_m"] - s["stop_distance_m"]) < 1.0
    # Full speed is commanded; the vehicle really flies fast before the wall is found, then slows.
    assert s["max_speed_mps"] > 2.5
    assert 0.0 < s["time_wall_found_s"] < s["time_stop_s"] <= s["duration_s"]
    assert s["time_first_override_s"] is not None and s["oscillations"] >= 1


def test_flights_under_more_seeds(reproduced):
    s1, s2 = reproduced[1]["scenario1_seeds"], reproduced[1]["scenario2_seeds"]
    assert s1["seeds"] == s2["seeds"] == 2
    assert s1["collisions"] == 0 and s2["collisions"] == 0
    assert all(0.5 <= d <= 2.5 for d in s1["stop_distance_m"])
    assert 0 <= s2["second_farther"] <= 2 and len(s2["second_stop_m"]) == 2


def test_scenario2_both_near_collisions_avoided(reproduced):
    s = reproduced[1]["scenario2"]
    assert s["collision"] is False
    for key in ("first_stop_m", "second_stop_m"):
        assert s[key] is not None and 0.4 < s[key] < 3.5, key
    assert s["first_stop_time_s"] < s["second_stop_time_s"]
    # The map puts the wall where it is, to a cell and the drift of the estimate (Fig. 9).
    assert abs(s["map_wall_y"] - s["wall_y"]) <= 1.5


def test_real_world_schema_and_errors(reproduced):
    r = reproduced[1]["real_world"]
    assert r["runs"] == 2 and (r["sigma_x"], r["sigma_y"], r["sigma_z"]) == (0.3, 0.3, 0.0)
    errors = np.array(r["errors_m"])
    positions = np.array(r["positions"])
    assert errors.shape == (2, len(positions)) and len(positions) >= 8
    assert np.all(errors >= 0) and np.all(np.isfinite(errors))
    assert r["mean_error_m"] == pytest.approx(errors.mean(), abs=1e-3)
    assert np.allclose(r["mean_error_per_position_m"], errors.mean(axis=0), atol=1e-3)
    # sigma_z = 0 and no altimeter: the height never changes, so errors are horizontal and bounded
    # by the room; the start is known, so the first error is small.
    assert errors[:, 0].max() < 1.5 and errors.max() < 10.0
    assert 0.0 < r["map_agreement"] <= 1.0


def test_table1_five_stages(reproduced):
    rows = reproduced[1]["table1"]
    assert [r["position"] for r in rows] == [1, 2, 3, 4, 5]
    for r in rows:
        assert {"position", "d_reactive", "d_mapping", "class", "decision"} <= set(r)
        assert r["d_reactive"] is None or (isinstance(r["d_reactive"], float) and r["d_reactive"] > 0)
        assert isinstance(r["d_mapping"], float) and 0 < r["d_mapping"] < 8
        assert r["class"] in ("U", "O") and r["decision"] in ("User", "Override")
    # The stages come out of the sensors, the map and the classifier as in the paper.
    assert [r["class"] for r in rows] == PAPER["table1"]["class"]
    assert [r["decision"] for r in rows] == PAPER["table1"]["decision"]
    assert [r["d_reactive"] is None for r in rows] == [v is None for v in PAPER["table1"]["d_reactive"]]
    # Position 1 sees no echo within the 3 m range; 4 sees the wall; the map's distances shrink
    # toward the unknown region (1 -> 3) and toward the wall (4 -> 5).
    assert rows[0]["d_reactive"] == pytest.approx(3.0)
    assert rows[0]["d_mapping"] > rows[1]["d_mapping"] > rows[2]["d_mapping"]
    assert rows[3]["d_mapping"] > rows[4]["d_mapping"]
    # The level poses are the ones after an Override (and the start): attitude follows the decisions.
    assert [r["pitch_deg"] == 0.0 for r in rows] == [True, False, False, True, False]
    rb = reproduced[1]["table1_robustness"]
    assert rb["seeds"] == 3 and 0 <= rb["all"] <= 3


def test_only_and_bad_flags(tmp_path):
    assert (
        main(
            [
                "reproduce",
                "--out",
                str(tmp_path),
                "--only",
                "table1",
                "--robustness-seeds",
                "0",
                "--no-figures",
            ]
        )
        == 0
    )
    doc = json.loads((tmp_path / RESULTS_FILE).read_text())
    assert "table1" in doc and "scenario1" not in doc and "table1_robustness" not in doc
    assert not list(tmp_path.glob("*.png"))
    with pytest.raises(ConfigError, match="--only"):
        main(["reproduce", "--out", str(tmp_path), "--only", "scenario9"])
    with pytest.raises(ConfigError, match="--runs"):
        main(["reproduce", "--out", str(tmp_path), "--runs", "0"])


def test_json_has_no_nan(reproduced):
    text = (reproduced[0] / RESULTS_FILE).read_text()
    assert "NaN" not in text and "Infinity" not in text
    assert not math.isnan(reproduced[1]["scenario1"]["final_distance_m"])
