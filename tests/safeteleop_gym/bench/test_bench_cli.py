"""``safeteleop bench`` end to end: the small matrix of the issue, resuming, Ray, bad flags.

Runs the real environment when it is importable, else the fake of ``test_bench_fake``.
"""

from __future__ import annotations

import argparse
import json
import time

import pytest

from safeteleop_gym.bench import cli
from safeteleop_gym.bench.store import EPISODES_FILE, read_rows

CONTRACT_KEYS = {
    "pilot",
    "shield",
    "world",
    "faults",
    "seed",
    "collision",
    "success",
    "steps",
    "sim_time_s",
    "min_clearance_m",
    "intervention_rate",
    "mean_speed_mps",
    "collisions_per_min",
    "time_to_goal_s",
    "frac_none",
    "frac_slow",
    "frac_stop",
    "frac_evasive",
    "mean_command_deviation",
    "wall_time_s",
    "error",
}


def _real_env() -> bool:
    try:
        import gymnasium as gym

        import safeteleop_gym  # noqa: F401

        gym.make("SafeTeleop/Quadrotor-v0", world="paper-wall").close()
    except Exception:  # noqa: BLE001
        return False
    return True


REAL = _real_env()
# The small matrix: 2 pilots x 2 shields x 1 world x 10 seeds. Straight at full speed into
# the paper's wall: without a shield it always collides; fastslam stops it.
SMALL = [
    "--pilots",
    "straight,waypoint",
    "--shields",
    "none,fastslam",
    "--worlds",
    "paper-wall",
    "--episodes",
    "10",
    "--max-time",
    "8",
]
if not REAL:  # the fake flies straight or random speeds at a wall; it ignores the world's name
    SMALL = [*SMALL[:8], "--episode-fn", "test_bench_fake:fake_episode"]
    SMALL[1] = "straight,random"


def _run(argv) -> int:
    parser = argparse.ArgumentParser()
    cli.add_arguments(parser)
    return cli.run(parser.parse_args(argv))


def _rows(out):
    rows, bad = read_rows(out / EPISODES_FILE)
    assert bad == 0
    times = ("wall_time_s", "cpu_time_s", "checksum")  # the checksum covers the times
    return {r["key"]: {k: v for k, v in r.items() if k not in times} for r in rows}


@pytest.fixture(scope="module")
def small_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench") / "small"
    t0 = time.monotonic()
    code = _run([*SMALL, "--workers", "2", "--out", str(out), "--no-progress"])
    return out, code, time.monotonic() - t0


def test_small_matrix_writes_rows_summary_and_plots(small_run):
    out, code, _ = small_run
    assert code == 0
    rows, _ = read_rows(out / EPISODES_FILE)
    assert len(rows) == 40 and len(_rows(out)) == 40
    for r in rows:
        assert CONTRACT_KEYS <= set(r), CONTRACT_KEYS - set(r)
        assert r["error"] is None
    header = (out / "summary.csv").read_text().splitlines()[0].split(",")
    assert {"collision_rate", "collision_ci_low", "collision_ci_high", "success_rate"} <= set(header)
    assert len((out / "summary.csv").read_text().splitlines()) == 1 + 4
    md = (out / "summary.md").read_text()
    assert "## Collision rate (%) by shield" in md and "fastslam" in md
    for png in ("collision_rate.png", "clearance.png"):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    if REAL:
        assert (out / "trajectory.png").is_file()


def test_fastslam_collides_less_than_no_shield(small_run):
    out, _, _ = small_run
    import csv

    with (out / "summary.csv").open() as f:
        cells = {(c["pilot"], c["shield"]): c for c in csv.DictReader(f)}
    none, slam = cells[("straight", "none")], cells[("straight", "fastslam")]
    assert float(slam["collision_rate"]) < float(none["collision_rate"])
    # and the intervals separate: the difference is not luck at n = 10
    assert float(slam["collision_ci_high"]) < float(none["collision_ci_low"])


def test_rerun_into_the_same_out_adds_nothing_and_is_quick(small_run):
    out, _, first = small_run
    before = (out / EPISODES_FILE).read_bytes()
    t0 = time.monotonic()
    assert _run([*SMALL, "--workers", "2", "--out", str(out), "--no-progress", "--no-plots"]) == 0
    assert time.monotonic() - t0 < max(5.0, 0.5 * first)
    assert (out / EPISODES_FILE).read_bytes() == before
    runs = [json.loads(line) for line in (out / "runs.jsonl").read_text().splitlines()]
    assert runs[-1]["episodes_run"] == 0


def test_an_interrupted_run_resumes_exactly_once(small_run, tmp_path, capsys):
    out, _, _ = small_run
    lines = (out / EPISODES_FILE).read_text().splitlines()
    part = tmp_path / "part"
    part.mkdir()
    # 32 rows done, the 33rd cut mid-write by a kill
    (part / EPISODES_FILE).write_text("\n".join(lines[:32]) + "\n" + lines[32][:40])
    assert _run([*SMALL, "--workers", "2", "--out", str(part), "--no-progress", "--no-plots"]) == 0
    assert "set aside 1 unreadable or untrusted line(s) in episodes.rejected.jsonl (line 33: cut short" in (
        capsys.readouterr().err
    )
    assert _rows(part) == _rows(out)
    assert len((part / EPISODES_FILE).read_text().splitlines()) == 40


def test_ray_local_instance_gives_the_rows_of_local_processes(small_run, tmp_path):
    pytest.importorskip("ray")
    out, _, _ = small_run
    ray_out = tmp_path / "ray"
    flags = ["--ray", "--workers", "2", "--out", str(ray_out), "--no-progress", "--no-plots"]
    assert _run([*SMALL, *flags]) == 0
    assert _rows(ray_out) == _rows(out)


@pytest.mark.parametrize(
    ("flags", "message"),
    [
        (["--pilots", "straight,nobody"], "pilots: unknown name 'nobody'"),
        (["--pilots", "keyboard"], "cannot be benchmarked"),
        (["--shields", "fastslam,magic"], "shields: unknown name 'magic'"),
        (["--worlds", "atlantis"], "worlds: 'atlantis' is neither a preset"),
        (["--faults", "cosmic"], "faults: unknown name 'cosmic'"),
        (["--episodes", "0"], "episodes"),
        (["--max-time", "-1"], "max-time"),
        (["--episodes", str(10**30)], "episodes: expected an integer in 1..1000000, got <an integer of"),
        (["--episodes", "300000", "--shields", "none,reactive,px4,fastslam,oracle"], "split the study"),
        (["--max-time", "nan"], "max-time: expected a number of simulated seconds in (0, 3600]"),
        (["--max-time", "1e308"], "max-time: expected a number of simulated seconds in (0, 3600]"),
        (["--episode-timeout", "0"], "episode-timeout: expected a number of wall-clock seconds"),
        (["--episode-timeout", "nan"], "episode-timeout: expected a number of wall-clock seconds"),
        (["--workers", "1000000"], "workers: expected an integer in 0..1024"),
        (["--seed-offset", str(2**40)], "seed-offset: expected an integer in 0.."),
    ],
)
def test_bad_flags_are_rejected_up_front(flags, message, tmp_path, capsys):
    code = _run(
        [
            "--pilots",
            "straight",
            "--shields",
            "none",
            "--worlds",
            "paper-wall",
            "--episode-fn",
            "test_bench_fake:fake_episode",
            *flags,
            "--out",
            str(tmp_path / "x"),
        ]
    )
    assert code == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "x" / EPISODES_FILE).exists()


@pytest.mark.parametrize("kind", ["dev-null", "regular-file", "under-a-file"])
def test_an_unusable_out_is_one_line(kind, tmp_path, capsys):
    a_file = tmp_path / "a-file"
    a_file.write_text("not a directory")
    out = {"dev-null": "/dev/null", "regular-file": str(a_file), "under-a-file": str(a_file / "out")}[kind]
    flags = ["--pilots", "straight", "--shields", "none", "--worlds", "paper-wall", "--episodes", "1"]
    code = _run([*flags, "--episode-fn", "test_bench_fake:fake_episode", "--out", out])
    err = capsys.readouterr().err
    assert code == 2
    assert f"safeteleop bench: error: out: cannot write results in {out}" in err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert a_file.read_text() == "not a directory"
