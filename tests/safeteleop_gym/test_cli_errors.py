"""Every subcommand answers a typo with one clear line and exit code 2, never a traceback."""

from __future__ import annotations

import subprocess
import sys

import pytest
from conftest import REPO_ROOT

from safeteleop_gym import __version__, cli

# (argv, what the one line must say). Every subcommand and perf target appears at least once.
TYPOS = [
    (["bench", "--worlds", "roomm", "--no-progress"], "did you mean 'room'"),
    (["bench", "--pilots", "strait", "--no-progress"], "did you mean 'straight'"),
    (["bench", "--shields", "fastslm", "--no-progress"], "did you mean 'fastslam'"),
    (["bench", "--episodes", "many"], "argument --episodes: invalid int value: 'many'"),
    (["bench", "--faults", "none,harshh", "--no-progress"], "did you mean 'harsh'"),
    (["bench", "--shields", "my_shieldd:Slow", "--no-progress"], "no module named 'my_shieldd'"),
    (["bench", "--shield-kwargs", "{margin: 1}"], "argument --shield-kwargs: JSON text is not valid JSON"),
    (["train", "reckless", "--world", "roomm"], "did you mean 'room'"),
    (["train", "reckless", "--shield", "fastslm"], "did you mean 'fastslam'"),
    (["reproduce", "--only", "fig99"], "unknown experiment 'fig99'"),
    (["report", "--only", "headlin"], "did you mean 'headline'"),
    (["teleop", "--world", "roomm"], "did you mean 'room'"),
    (["teleop", "--shield", "orcale"], "did you mean 'oracle'"),
    (["sitl", "--world", "roomm"], "did you mean 'room'"),
    (["sitl", "--sensors", "paper-simm"], "did you mean 'paper-sim'"),
    (["demo", "--world", "roomm"], "did you mean 'room'"),
    (["demo", "--shields", "none,fastslm"], "did you mean 'fastslam'"),
    (["perf", "env", "--world", "roomm"], "did you mean 'room'"),
    (["perf", "slam", "--world", "roomm"], "did you mean 'room'"),
    (["perf", "shield", "--world", "roomm"], "did you mean 'room'"),
    (["perf", "soak", "--faults", "harshh"], "did you mean 'harsh'"),
    (["perf", "soak", "--shield", "fastslm"], "did you mean 'fastslam'"),
    (["perf", "teleop", "--world", "roomm"], "did you mean 'room'"),
    (["perf", "vec", "--shields", "fastslm", "--steps", "10"], "did you mean 'fastslam'"),
    (["perf", "reliability", "--classes", "leak"], "did you mean 'leaks'"),
    (["perf", "anchor", "--shields", "fastslm"], "did you mean 'fastslam'"),
    (["perf", "anchor", "--world", "roomm"], "did you mean 'room'"),
    (["bnech"], "invalid choice: 'bnech'"),
    (["perf", "slma"], "invalid choice: 'slma'"),
]


def test_every_subcommand_is_walked():
    walked = {argv[0] for argv, _ in TYPOS} | {f"perf {argv[1]}" for argv, _ in TYPOS if argv[0] == "perf"}
    assert set(cli.SUBCOMMANDS) <= walked
    assert {f"perf {t}" for t in cli.PERF_TARGETS} <= walked


@pytest.mark.parametrize(("argv", "says"), TYPOS, ids=[" ".join(a) for a, _ in TYPOS])
def test_a_typo_is_one_line_and_exit_code_2(argv, says, capsys, monkeypatch, tmp_path):
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    monkeypatch.chdir(tmp_path)  # nothing a failing command might write lands in the repository
    try:
        code = cli.main(argv)
    except SystemExit as e:  # argparse's own errors
        code = e.code
    captured = capsys.readouterr()
    lines = [line for line in captured.err.splitlines() if line.strip()]
    assert code == 2, captured
    assert len(lines) == 1, lines
    assert lines[0].startswith("safeteleop") and ": error: " in lines[0] and says in lines[0], lines[0]
    assert "Traceback" not in captured.err + captured.out


def test_the_console_command_says_the_same_in_one_line():
    """As a user runs it: a fresh process, the typo in a world name; no traceback, no banner."""
    done = subprocess.run(
        [sys.executable, "-m", "safeteleop_gym.cli", "demo", "--world", "Roomm"],
        capture_output=True,
        text=True,
        cwd=REPO_ROOT,
        timeout=120,
    )
    assert done.returncode == 2
    assert done.stdout == ""
    assert done.stderr.strip().splitlines() == [
        "safeteleop demo: error: world: unknown preset 'Roomm' (did you mean 'room'?); presets are "
        + done.stderr.split("presets are ", 1)[1].strip()
    ]


def test_bench_lists_are_checked_item_by_item():
    """bench's --faults is a comma list: the names shared with other subcommands are not checked whole."""
    from safeteleop_gym.bench.cli import plan

    argv = ["bench", "--pilots", "straight", "--shields", "none", "--worlds", "paper-wall"]
    argv += ["--faults", "none,Harsh", "--episodes", "1"]
    args = cli.build_parser(argv).parse_args(argv)
    cli.check_shared_names(args)
    specs, *_ = plan(args)
    assert {s.faults for s in specs} == {"none", "harsh"}


def test_world_names_are_as_forgiving_as_pilot_names():
    from agents import make_pilot
    from safeteleop_gym.worlds import load_world

    assert load_world("Paper_Wall").name == load_world("paper-wall").name
    assert make_pilot("Wall_Follow").name == "wall-follow"


def test_version(capsys):
    with pytest.raises(SystemExit) as e:
        cli.main(["--version"])
    assert e.value.code == 0
    assert capsys.readouterr().out.strip() == f"safeteleop {__version__}"
