"""A real benchmark (the simulator, the fastslam shield, fault profiles) killed with SIGKILL mid-run
and restarted completes every episode exactly once, with every row parseable.

``tests/safeteleop_gym/bench/test_bench_kill.py`` holds the store's machinery to this on a fake env;
here the episodes are real ones, with the fault-profile axis, the worker processes and their PyBullet clients.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[3]
SEEDS = 8
CELLS = [(shield, faults) for shield in ("none", "fastslam") for faults in ("none", "harsh")]
TOTAL = SEEDS * len(CELLS)


def _cmd(out: Path) -> list[str]:
    return [
        sys.executable,
        "-m",
        "safeteleop_gym.cli",
        "bench",
        "--pilots",
        "straight",
        "--shields",
        "none,fastslam",
        "--worlds",
        "paper-wall",
        "--faults",
        "none,harsh",
        "--episodes",
        str(SEEDS),
        "--max-time",
        "3",
        "--workers",
        "2",
        "--no-progress",
        "--no-plots",
        "--out",
        str(out),
    ]


def _lines(path: Path) -> list[bytes]:
    return path.read_bytes().splitlines() if path.exists() else []


def test_sigkill_mid_run_then_rerun_completes_every_episode_exactly_once(tmp_path):
    out = tmp_path / "bench"
    path = out / "episodes.jsonl"
    proc = subprocess.Popen(
        _cmd(out), cwd=ROOT, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and len(_lines(path)) < 4 and proc.poll() is None:
        time.sleep(0.02)
    os.killpg(proc.pid, signal.SIGKILL)  # the parent and its workers, mid-episode
    proc.wait()
    before = {}
    for raw in _lines(path):
        try:
            row = json.loads(raw)
        except json.JSONDecodeError:  # a line cut by the kill: the rerun must drop and redo it
            continue
        before[row["key"]] = row
    assert 4 <= len(before) < TOTAL, f"the kill did not land mid-run ({len(before)} of {TOTAL} rows)"

    done = subprocess.run(_cmd(out), cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    assert f"running {TOTAL - len(before)} " in done.stderr, done.stderr[-2000:]

    text = path.read_text(encoding="utf-8")
    rows = [json.loads(line) for line in text.splitlines()]  # every line parses
    assert text.endswith("\n") and "\n\n" not in text
    keys = [r["key"] for r in rows]
    assert len(keys) == len(set(keys)) == TOTAL  # every episode, exactly once
    assert {(r["shield"], r["faults"]) for r in rows} == set(CELLS)
    assert sorted(r["seed"] for r in rows) == sorted(list(range(SEEDS)) * len(CELLS))
    assert all(r["error"] is None and r["steps"] > 0 for r in rows), [r["error"] for r in rows if r["error"]]
    after = {r["key"]: r for r in rows}
    for key, row in before.items():  # no finished episode lost or flown again
        assert after[key] == row
