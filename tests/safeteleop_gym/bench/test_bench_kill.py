"""A benchmark killed with SIGKILL mid-run, then restarted, completes every episode exactly once."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from safeteleop_gym.bench.store import EPISODES_FILE, read_rows

TESTS = Path(__file__).resolve().parent


def _cmd(out: Path) -> list[str]:
    return [
        sys.executable,
        "-m",
        "safeteleop_gym.cli",
        "bench",
        "--pilots",
        "straight,random",
        "--shields",
        "none,fastslam",
        "--worlds",
        "paper-wall",
        "--episodes",
        "30",
        "--workers",
        "2",
        "--no-progress",
        "--no-plots",
        "--episode-fn",
        "test_bench_fake:fake_paced_episode",
        "--out",
        str(out),
    ]


def test_sigkill_mid_run_then_rerun_completes_every_episode_once(tmp_path):
    out = tmp_path / "killed"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(TESTS), os.environ.get("PYTHONPATH", "")])}
    proc = subprocess.Popen(_cmd(out), env=env, start_new_session=True, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 60
    path = out / EPISODES_FILE
    while time.monotonic() < deadline:  # wait for some rows, then kill parent and workers at once
        if path.exists() and len(path.read_bytes().splitlines()) >= 20:
            break
        time.sleep(0.01)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    n_before = len(read_rows(path)[0])
    assert 20 <= n_before < 120
    done = subprocess.run(_cmd(out), env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    rows, bad = read_rows(path)
    assert bad == 0 and not path.read_text().endswith("\n\n")
    keys = [r["key"] for r in rows]
    assert len(keys) == len(set(keys)) == 120
    assert f"{120 - n_before} on 2 worker processes" in done.stderr or n_before == 120
