"""A user's own shield and pilot in ``safeteleop bench``: ``package.module:Name``, a ``.zip`` from
``safeteleop train``, ``--shield-kwargs``/``--pilot-kwargs``; and the README's instructions for
it, run as written."""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import textwrap

import gymnasium as gym
import pytest
from conftest import REPO_ROOT

import safeteleop_gym  # noqa: F401  (registers the ids)
from safeteleop_gym import cli
from safeteleop_gym.bench.cli import per_name_kwargs, plan
from safeteleop_gym.bench.matrix import EpisodeSpec, row_key
from safeteleop_gym.errors import ConfigError

USER_SHIELD = textwrap.dedent(
    '''
    import numpy as np

    from shields.base import Decision, ShieldBase
    from shields.decision.config import DecisionConfig


    class HalfShield(ShieldBase):
        """Halve the pilot's command."""

        name = "half"

        def __init__(self, layout, config: DecisionConfig | None = None, gain: float = 0.5):
            super().__init__(layout, DecisionConfig() if config is None else config)
            self.gain = gain

        def reset(self, frame):
            self.last_frame, self.last_decision = frame, None

        def step(self, frame, pilot_action):
            command = self.scales.pilot(pilot_action)
            applied = np.array(command.clipped, dtype=np.float32) * self.gain
            decision = Decision(level="slow", overridden=True, pilot_action=command.given,
                                applied_action=applied, fault=command.fault, shield=self.name)
            return self._remember(frame, decision)


    class SlowStraight:
        """A pilot of the user's own: straight ahead at ``speed``."""

        def __init__(self, speed: float = 0.2, seed=None):
            self.speed = speed

        def reset(self, seed=None):
            pass

        def act(self, obs, info):
            return np.array([self.speed, 0, 0, 0], dtype=np.float32)
    '''
)


@pytest.fixture
def user_module(tmp_path, monkeypatch):
    """``usermod.py`` in a directory on ``sys.path``, as a user's module in the working directory."""
    (tmp_path / "usermod.py").write_text(USER_SHIELD)
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.chdir(tmp_path)
    yield tmp_path
    sys.modules.pop("usermod", None)


def _args(argv: list[str]) -> argparse.Namespace:
    return cli.build_parser(["bench", *argv]).parse_args(["bench", *argv])


def test_a_target_is_a_name_everywhere_a_registered_name_is(user_module):
    from agents import make_pilot

    env = gym.make("SafeTeleop/Quadrotor-v0", world="paper-wall", task="free", shield="usermod:HalfShield")
    try:
        env.reset(seed=0)
        _, _, _, _, info = env.step([1.0, 0.0, 0.0, 0.0])
        assert info["shield"]["applied_action"][0] == pytest.approx(0.5)
    finally:
        env.close()
    assert make_pilot("usermod:SlowStraight", speed=0.3).act(None, {})[0] == pytest.approx(0.3)


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--shields", "nomod:Thing"], r"^shields: 'nomod:Thing': no module named 'nomod'"),
        (
            ["--shields", "usermod:Nope"],
            r"^shields: 'usermod:Nope': module 'usermod' has no attribute 'Nope'",
        ),
        (["--pilots", "nomod:Thing"], r"^pilots: 'nomod:Thing': no module named 'nomod'"),
        (["--pilots", "missing.zip"], r"^pilots: no model file 'missing.zip'"),
        (
            ["--shields", "none,reactive", "--shield-kwargs", '{"gain": 2}'],
            r"^shield-kwargs: 'gain' .* 'reactive'",
        ),
        (
            ["--shields", "fastslam", "--shield-kwargs", '{"margn": 1}'],
            r"'margn' is not a parameter .*'margin'",
        ),
        (["--pilots", "straight", "--pilot-kwargs", '{"sped": 1}'], r"^straight: unknown argument 'sped'"),
        (["--shields", "none", "--shield-kwargs", '{"none": {"x": 1}}'], r"none shield takes no parameters"),
    ],
)
def test_bad_parts_and_parameters_are_one_line_errors(user_module, argv, message):
    with pytest.raises(ConfigError, match=message):
        plan(_args(["--worlds", "room", "--episodes", "1", *argv]))


def test_parameters_are_part_of_the_key_and_the_row(user_module):
    base = [
        "--pilots",
        "usermod:SlowStraight",
        "--shields",
        "none,usermod:HalfShield",
        "--worlds",
        "paper-wall",
    ]
    plain, *_ = plan(_args([*base, "--episodes", "1"]))
    kw = ["--shield-kwargs", '{"gain": 0.25}', "--pilot-kwargs", '{"speed": 0.1}']
    tuned, *_ = plan(_args([*base, "--episodes", "1", *kw]))
    assert {s.shield_kwargs for s in tuned} == {"", '{"gain":0.25}'}  # the none shield gets none
    assert {s.pilot_kwargs for s in tuned} == {'{"speed":0.1}'}
    assert not {s.key for s in plain} & {s.key for s in tuned}
    spec = next(s for s in tuned if s.shield != "none")
    row = {**spec.to_dict(), "world_key": spec.world_key}
    assert row_key(row) == spec.key  # a row without its key is keyed the same way


def test_kwargs_by_name_or_for_every_name():
    names = ["none", "fastslam", "reactive"]
    assert per_name_kwargs("k", {"margin": 1}, names) == {
        "none": "",
        "fastslam": '{"margin":1}',
        "reactive": '{"margin":1}',
    }
    by_name = per_name_kwargs("k", {"fastslam": {"margin": 1}}, names)
    assert by_name == {"none": "", "fastslam": '{"margin":1}', "reactive": ""}
    assert per_name_kwargs("k", None, names) == dict.fromkeys(names, "")
    with pytest.raises(ConfigError, match=r"\|"):
        per_name_kwargs("k", {"a": "x|y"}, names)
    with pytest.raises(ConfigError, match="pilot_kwargs"):
        EpisodeSpec("p", "s", "room", "none", 0, 10, pilot_kwargs="not json")


def test_a_user_shield_with_parameters_flies_in_workers(user_module):
    """Through the CLI, in a worker process: the module is found from the working directory."""
    env = {**os.environ, "SDL_VIDEODRIVER": "dummy", "MPLBACKEND": "Agg"}
    env.pop("PYTHONPATH", None)
    out = subprocess.run(
        [str(REPO_ROOT / ".venv/bin/safeteleop"), "bench", "--pilots", "usermod:SlowStraight"]
        + ["--shields", "none,usermod:HalfShield", "--shield-kwargs", '{"gain": 0.5}']
        + ["--worlds", "paper-wall", "--episodes", "1", "--max-time", "2", "--workers", "1"]
        + ["--no-plots", "--no-progress", "--out", str(user_module / "out")],
        capture_output=True,
        text=True,
        cwd=user_module,
        env=env,
        timeout=600,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    rows = [json.loads(line) for line in (user_module / "out/episodes.jsonl").read_text().splitlines()]
    half = next(r for r in rows if r["shield"] == "usermod:HalfShield")
    plain = next(r for r in rows if r["shield"] == "none")
    assert half["error"] is None and half["shield_kwargs"] == '{"gain":0.5}'
    assert half["intervention_rate"] == 1.0 and plain["intervention_rate"] == 0.0
    assert half["mean_speed_mps"] < plain["mean_speed_mps"]
    assert "| usermod:HalfShield |" in out.stdout


def _readme_section(title: str) -> str:
    text = (REPO_ROOT / "README.md").read_text()
    return text.split(f"## {title}\n", 1)[1].split("\n## ", 1)[0]


def test_the_readme_puts_a_trained_pilot_and_a_users_shield_in_the_benchmark(tmp_path):
    """Follow the README's section alone: save its module, run its commands, read the tables."""
    section = _readme_section("Your own shield and pilot in the benchmark")
    module = re.search(r"```python\n# (\w+\.py)\n(.*?)```", section, re.S)
    commands = re.search(r"```bash\n(.*?)```", section, re.S).group(1)
    (tmp_path / module.group(1)).write_text(module.group(2))
    env = {**os.environ, "SDL_VIDEODRIVER": "dummy", "MPLBACKEND": "Agg"}
    env["PATH"] = f"{REPO_ROOT / '.venv/bin'}{os.pathsep}{env['PATH']}"
    env.pop("PYTHONPATH", None)
    out = subprocess.run(
        ["bash", "-euo", "pipefail", "-c", commands],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env=env,
        timeout=1200,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    pilot = re.search(r"--pilots ([^,\s]+\.zip)", commands).group(1)
    shield = re.search(r"(\w+:\w+)", commands.split("--shields", 1)[1]).group(1)
    by_pilot = out.stdout.split("by pilot")[1]
    assert f"| {shield} |" in by_pilot.splitlines()[2], by_pilot  # a column of the pilot table
    assert f"| {pilot} (n=" in by_pilot
    assert f"| {shield} |" in out.stdout.split("by world")[1]
    summary = (tmp_path / "runs/mine-bench/summary.md").read_text()
    assert "model card runs/mine/reckless-ppo.md" in summary
    rows = [json.loads(r) for r in (tmp_path / "runs/mine-bench/episodes.jsonl").read_text().splitlines()]
    assert rows and all(r["error"] is None for r in rows)
    assert {r["pilot_sha256"] is not None for r in rows if r["pilot"] == pilot} == {True}
