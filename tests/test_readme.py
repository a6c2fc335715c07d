"""The README as a newcomer reads it: every Python block runs as written, in order, and the quick
start's benchmark is the matrix the README describes."""

from __future__ import annotations

import os
import re
import subprocess
import sys

from conftest import REPO_ROOT

README = (REPO_ROOT / "README.md").read_text()


def test_every_python_block_runs_as_written(tmp_path):
    blocks = re.findall(r"```python\n(.*?)```", README, re.S)
    assert len(blocks) >= 5
    script = "\n".join(["import gymnasium as gym", *blocks])
    done = subprocess.run(
        [sys.executable, "-c", script],
        cwd=tmp_path,
        env={**os.environ, "SDL_VIDEODRIVER": "dummy", "MPLBACKEND": "Agg"},
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    level, ttc, clearance = done.stdout.split()[:3]  # the first block's print
    assert level in ("none", "slow", "stop", "evasive") and float(clearance) > 0
    assert "pybullet build time" not in done.stdout


def test_the_quick_start_benchmark_is_the_matrix_the_readme_describes():
    from safeteleop_gym import cli
    from safeteleop_gym.bench.cli import plan

    quick_start = README.split("## Quick start", 1)[1].split("\n## ", 1)[0]
    assert "bash scripts/setup.sh && .venv/bin/safeteleop bench " in quick_start
    flights = int(re.search(r"headline\.episodes -->(\d+)<!-- /value --> flights", quick_start).group(1))
    args = cli.build_parser(["bench"]).parse_args(["bench"])
    specs, out, notes, order = plan(args)
    assert str(out) == "runs/headline" and "runs/headline/summary.md" in quick_start
    assert len(specs) == flights and {s.split for s in specs} == {"test"}
    shields = order["shield"]
    assert all(sum(s.shield == sh for s in specs) == flights // len(shields) for sh in shields)
    table = quick_start.split("| shield |", 1)[1]
    assert [row.split("|")[1].split()[0] for row in table.splitlines()[2:] if row.startswith("|")] == shields
    assert len(order["world"]) == 5 and len(order["pilot"]) == 6  # "five world families", "six pilots"
