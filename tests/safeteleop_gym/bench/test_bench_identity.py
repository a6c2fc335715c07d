"""What a benchmark row is keyed by and records: the world's content, the pilot's model, the code;
the headline's defaults; the per-family and pooled summary."""

from __future__ import annotations

import argparse
import hashlib
import json
import re

import pytest
import yaml

from safeteleop_gym.bench import cli, identity
from safeteleop_gym.bench.episode import run_episode
from safeteleop_gym.bench.matrix import EpisodeSpec
from safeteleop_gym.bench.store import EPISODES_FILE, read_rows
from safeteleop_gym.bench.summary import episodes_for_bound, family_table, summarize, wilson_interval
from safeteleop_gym.worlds import load_world
from safeteleop_gym.worlds.families import FAMILIES
from safeteleop_gym.worlds.registry import world_spec
from safeteleop_gym.worlds.splits import TEST, TRAIN

FAKE = ["--episode-fn", "test_bench_fake:fake_episode", "--no-progress", "--no-plots", "--workers", "0"]


def _run(argv) -> int:
    parser = argparse.ArgumentParser()
    cli.add_arguments(parser)
    return cli.run(parser.parse_args(argv))


def _args(argv=()) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    cli.add_arguments(parser)
    return parser.parse_args(list(argv))


def test_editing_a_world_file_flies_its_episodes_again(tmp_path) -> None:
    path = tmp_path / "wall.yaml"
    spec = {k: v for k, v in world_spec("paper-wall").items() if k != "name"}
    path.write_text(yaml.safe_dump(spec))
    out = tmp_path / "out"
    flags = ["--pilots", "straight", "--shields", "none", "--worlds", str(path), "--episodes", "3", *FAKE]
    assert _run([*flags, "--out", str(out)]) == 0
    assert _run([*flags, "--out", str(out)]) == 0  # nothing new
    before = load_world(path).key
    spec["boxes"][0]["center"][0] = 18.0  # move the wall
    path.write_text(yaml.safe_dump(spec))
    assert _run([*flags, "--out", str(out)]) == 0
    runs = [json.loads(line)["episodes_run"] for line in (out / "runs.jsonl").read_text().splitlines()]
    assert runs == [3, 0, 3]
    rows, _ = read_rows(out / EPISODES_FILE)
    assert [r["world_key"] for r in rows] == [before] * 3 + [load_world(path).key] * 3
    assert before != load_world(path).key == identity.world_key(str(path), TEST, 0)
    assert "3 episodes in 1 cells" in (out / "summary.md").read_text()  # the stale rows are left out


def test_rows_record_the_model_hash_and_the_code_version(tmp_path) -> None:
    from agents.registry import pilot_spec

    model = pilot_spec("reckless-ppo").model_path()
    assert model.is_file()  # the learned pilots ship with the repository
    out = tmp_path / "out"
    flags = ["--pilots", "straight,reckless-ppo", "--shields", "none", "--worlds", "paper-wall"]
    assert _run([*flags, "--episodes", "2", *FAKE, "--out", str(out)]) == 0
    rows, _ = read_rows(out / EPISODES_FILE)
    sha = hashlib.sha256(model.read_bytes()).hexdigest()
    learned = [r for r in rows if r["pilot"] == "reckless-ppo"]
    assert learned and all(
        r["pilot_sha256"] == sha and r["key"].startswith(f"reckless-ppo@{sha[:12]}|") for r in learned
    )
    assert all(r["pilot_sha256"] is None for r in rows if r["pilot"] == "straight")
    assert all(
        re.fullmatch(r"\d+\.\d+\.\d+(\+git\.[0-9a-f]{12}(\.dirty)?)?", r["code_version"]) for r in rows
    )
    assert all(r["code_version"] == identity.code_version() for r in rows)


def test_a_world_that_is_not_the_planned_one_is_an_error_row() -> None:
    spec = EpisodeSpec("straight", "none", "paper-wall", "none", 0, max_steps=5, world_key="0" * 16)
    row = run_episode(spec, reuse=False)
    assert row["error"].startswith("RuntimeError: world: the env flies world")


def test_procedural_worlds_are_keyed_per_seed_and_split() -> None:
    keys = {identity.world_key("forest", split, s) for split in (TEST, TRAIN) for s in range(3)}
    assert len(keys) == 6
    assert identity.world_key("forest", TEST, 2) == load_world("forest").realize(TEST.first + 2).key
    assert (
        identity.world_key("room", TEST, 0) == identity.world_key("room", TRAIN, 5) == load_world("room").key
    )


def test_headline_flies_every_family_on_test_seeds_with_the_registered_shields(monkeypatch) -> None:
    from shields import registry

    specs, out, _, order = cli.plan(_args(FAKE[:2]))
    assert str(out) == "runs/headline"
    assert order["world"] == [f.preset for f in FAMILIES.values()]
    assert {s.split for s in specs} == {"test"}
    assert order["shield"] == [s for s in cli.HEADLINE["shields"] if s in registry.shield_names()]
    for shield in order["shield"]:
        n = sum(s.shield == shield for s in specs)
        assert n >= 125 and wilson_interval(0, n)[1] <= 0.03
    if "fastslam-guard" not in registry.shield_names():  # the improved shield joins once registered
        monkeypatch.setitem(registry.SHIELDS._entries, "fastslam-guard", registry.SHIELDS.entry("fastslam"))
        _, _, _, order = cli.plan(_args(FAKE[:2]))
        assert order["shield"][-2:] == ["fastslam-guard", "oracle"]
    specs, out, _, _ = cli.plan(_args([*FAKE[:2], "--split", "train", "--worlds", "walls"]))
    assert str(out) == "runs/bench" and {s.split for s in specs} == {"train"}


def test_episodes_for_bound() -> None:
    assert episodes_for_bound(0.03) == 125 and episodes_for_bound(0.01) == 381
    assert wilson_interval(0, 124)[1] > 0.03 >= wilson_interval(0, 125)[1]
    # At a 1 % collision rate: 239 from which on every n holds (238 with 2 collisions does not).
    n = episodes_for_bound(0.03, rate=0.01)
    assert n == 239 and wilson_interval(2, 238)[1] > 0.03
    assert all(wilson_interval(m // 100, m)[1] <= 0.03 for m in range(n, 3000))
    with pytest.raises(ValueError, match="rate"):
        episodes_for_bound(0.03, rate=0.05)


def _row(shield: str, world: str, pilot: str, collision: bool) -> dict:
    return {
        "pilot": pilot,
        "shield": shield,
        "world": world,
        "faults": "none",
        "collision": collision,
        "success": not collision,
        "sim_time_s": 10.0,
        "min_clearance_m": 0.0 if collision else 1.0,
        "error": None,
    }


def test_family_and_pooled_tables() -> None:
    rows = [
        _row("fastslam", w, p, i == 0 and w == "forest")
        for w in ("forest", "walls")
        for p in "ab"
        for i in range(5)
    ]
    rows += [_row("none", w, p, True) for w in ("forest", "walls") for p in "ab" for i in range(5)]
    pooled = {c["shield"]: c for c in summarize(rows, by=("shield", "faults"))}
    assert pooled["fastslam"]["n"] == 20 and pooled["fastslam"]["collisions"] == 2
    assert (
        pooled["fastslam"]["collision_ci_low"],
        pooled["fastslam"]["collision_ci_high"],
    ) == wilson_interval(2, 20)
    assert pooled["fastslam"]["pilot"] is None and pooled["fastslam"]["world"] is None
    table = "\n".join(family_table(rows))
    assert "| shield | forest (n=10) | walls (n=10) | all (n=20) |" in table
    assert "| none | 100 [72–100] | 100 [72–100] | **100 [84–100]** |" in table
    assert "| fastslam | 20 [6–51] | 0 [0–28] | **10 [3–30]** |" in table
