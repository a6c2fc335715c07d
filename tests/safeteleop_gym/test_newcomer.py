"""What a newcomer meets first: install metadata, help, banners, error texts, flag checks, JSON worlds."""

from __future__ import annotations

import argparse
import subprocess
import sys
import warnings

import gymnasium as gym
import pytest
import tomllib
from conftest import REPO_ROOT

import safeteleop_gym
from safeteleop_gym import cli
from safeteleop_gym.errors import ConfigError
from safeteleop_gym.worlds import load_world


def test_torch_is_a_range_in_the_metadata_and_pinned_by_the_setup_script():
    deps = tomllib.loads((REPO_ROOT / "pyproject.toml").read_text())["project"]["dependencies"]
    torch = [d for d in deps if d.replace(" ", "").startswith("torch")]
    assert torch and all("==" not in d for d in torch), torch
    assert '"torch==2.13.0"' in (REPO_ROOT / "scripts" / "setup.sh").read_text()


def _bench_args(argv: list[str]) -> argparse.Namespace:
    return cli.build_parser(["bench", *argv]).parse_args(["bench", *argv])


def test_bench_offers_no_pilot_it_refuses(capsys):
    with pytest.raises(SystemExit):
        cli.main(["bench", "--help"])
    options = capsys.readouterr().out.split("options:")[1]
    pilots_help = options.split("--pilots PILOTS")[1].split("--shields")[0]
    assert "straight" in pilots_help and "keyboard" not in pilots_help
    from safeteleop_gym.bench.cli import plan

    with pytest.raises(ConfigError, match="strait") as e:
        plan(_bench_args(["--pilots", "strait"]))
    assert "keyboard" not in str(e.value)
    with pytest.raises(ConfigError, match="'keyboard' cannot be benchmarked: it needs a person"):
        plan(_bench_args(["--pilots", "keyboard"]))


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--out", ""], "^out: an empty directory name"),
        (["--out", "  "], "^out: an empty directory name"),
        (["--workers", "0", "--episode-timeout", "5"], r"^episode-timeout: .*\(--workers 0 cannot\)"),
        (["--ray", "--episode-timeout", "5"], r"^episode-timeout: .*\(--ray cannot\)"),
        (["--workers", "2", "--episode-timeout", "-1"], "^episode-timeout: expected a number of wall-clock"),
    ],
)
def test_bench_flags_that_used_to_be_silently_ignored(argv, message):
    from safeteleop_gym.bench.cli import plan

    with pytest.raises(ConfigError, match=message):
        plan(_bench_args(["--pilots", "straight", "--shields", "none", "--worlds", "room", *argv]))


def test_no_banner_on_import_or_make():
    code = (
        "import gymnasium as gym, safeteleop_gym\n"
        "env = gym.make('SafeTeleop/Quadrotor-v0', world='room')\n"
        "env.reset(seed=0); env.close()\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO_ROOT, timeout=300
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout == "" and done.stderr == ""


def test_the_goal_clip_is_said_once():
    far = {
        "bounds": {"min": [-5, -5, 0], "max": [160, 5, 4]},
        "start": {"position": [0, 0, 1.5]},
        "goal": {"position": [150, 0, 1.5]},
    }
    env = gym.make(safeteleop_gym.ENV_ID, world=far)
    try:
        with pytest.warns(UserWarning, match=r"clipped to \+-100 m"):
            obs, info = env.reset(seed=0)
        assert obs[env.unwrapped.obs_layout["goal"]][0] == 100.0 and info["goal"][0] == 150.0
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            env.reset(seed=1)  # said once
    finally:
        env.close()
    env = gym.make(safeteleop_gym.ENV_ID, world="warehouse")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            env.reset(seed=0)  # the presets fit
    finally:
        env.close()


def test_json_world_text_is_one_rule_for_gym_make_and_sitl():
    text = '{"bounds": {"min": [-2, -3, 0], "max": [8, 3, 3]}, "start": {"position": [0, 0, 1]}}'
    world = load_world(text)
    assert world.bounds_max.tolist() == [8.0, 3.0, 3.0]
    env = gym.make(safeteleop_gym.ENV_ID, world=text, task="free")
    try:
        _, info = env.reset(seed=0)
        assert info["position"].tolist() == pytest.approx([0.0, 0.0, 1.0], abs=0.05)
    finally:
        env.close()
    with pytest.raises(ConfigError, match=r"^world: JSON text is not valid JSON"):
        load_world('{"bounds": ')
    args = cli.build_parser(["sitl", "--world", text]).parse_args(["sitl", "--world", text])
    cli.check_shared_names(args)  # what sitl reads is what load_world reads


def test_a_fastslam_typo_lists_every_parameter():
    from safeteleop_gym.sensors.presets import load_sensors
    from shields import make_shield

    layout = load_sensors("paper-sim")[0]
    with pytest.raises(ConfigError, match=r"^num_partcles: .*did you mean 'num_particles'") as e:
        make_shield("fastslam", layout, num_partcles=20)
    accepted = str(e.value).split("accepted: ")[1].split(", ")
    for name in ("num_particles", "resolution", "margin", "sigma_dist", "measurement_update", "map_window"):
        assert name in accepted


def test_demo_shows_the_shield_at_work(capsys):
    assert cli.main(["demo"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert "without" not in out[0] or "fastslam" in out[0]
    outcome = next(line for line in out if line.strip().startswith("outcome")).split()
    # Unshielded, the pilot meets the pillar; the same flight through the paper's shield does not.
    assert outcome[1] == "collision" and "no collision" in " ".join(outcome[2:])


def test_code_and_docs_cite_only_what_the_repository_holds():
    suffixes = {".py", ".md", ".toml", ".sh", ".yaml", ".yml"}
    here = [
        p
        for p in REPO_ROOT.rglob("*")
        if p.suffix in suffixes and ".venv" not in p.parts and "runs" not in p.parts
    ]
    this = __file__.rsplit("/", 1)[-1]
    offenders = [
        str(p.relative_to(REPO_ROOT))
        for p in here
        if p.name != this and "DESIGN.md" in p.read_text(errors="ignore")
    ]
    assert offenders == []
