"""The worked example of docs/architecture.md: a new shield, pilot and world preset, one module each.

The three code blocks of the "Worked example" section are written, as they are, into folders that
extend the packages they name (``shields``, ``agents.pilots``, ``safeteleop_gym.worlds``), in a
fresh interpreter; nothing else is added or changed. The registries find them by themselves and
the public names fly them.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

from conftest import REPO_ROOT

DOC = REPO_ROOT / "docs" / "architecture.md"
PACKAGES = {
    "shields": "shields",
    "agents/pilots": "agents.pilots",
    "safeteleop_gym/worlds": "safeteleop_gym.worlds",
}

FLY = """
import sys
from pathlib import Path
import importlib
import numpy as np
import gymnasium as gym

root = Path(sys.argv[1])
for folder, package in {packages!r}.items():
    importlib.import_module(package).__path__.append(str(root / folder))

import safeteleop_gym, shields, agents
from safeteleop_gym.bench.cli import known_names
from safeteleop_gym.errors import ConfigError
from safeteleop_gym.worlds import world_names
from safeteleop_gym.sensors import load_sensors

assert "cautious" in shields.shield_names() and "cautious" in known_names("shields")
assert "circle" in agents.pilot_names() and "circle" in known_names("pilots")
assert "atrium" in world_names() and "atrium" in known_names("worlds")
try:
    shields.make_shield("cautious", load_sensors("paper-sim")[0], fractoin=0.1)
    raise SystemExit("an unknown parameter was accepted")
except ConfigError as e:
    assert str(e).startswith("fractoin: not a parameter of the 'cautious' shield") and "fraction" in str(e)

kwargs = {{"fraction": 0.3}}
env = gym.make("SafeTeleop/Quadrotor-v0", world="atrium", shield="cautious", shield_kwargs=kwargs)
pilot = agents.make_pilot("circle", speed=0.8)
obs, info = env.reset(seed=0)
pilot.reset(seed=0)
levels = set()
for _ in range(40):
    obs, reward, terminated, truncated, info = env.step(pilot.act(obs, info))
    s = info["shield"]
    assert s["shield"] == "cautious" and np.all(np.abs(s["applied_action"]) <= 0.3 + 1e-6)
    levels.add(s["level"])
    if terminated or truncated:
        break
assert env.unwrapped.world.name == "atrium" and "slow" in levels
env.close()
print("flew")
"""


def _example_modules() -> dict[str, str]:
    text = DOC.read_text()
    section = text.split("## Worked example", 1)[1]
    blocks = re.findall(r"```python\n(# (\S+\.py)\n.*?)```", section, flags=re.S)
    return {path: code for code, path in blocks}


def test_the_worked_example_adds_three_parts_with_one_module_each(tmp_path):
    modules = _example_modules()
    assert sorted(modules) == [
        "agents/pilots/circle.py",
        "safeteleop_gym/worlds/atrium.py",
        "shields/cautious.py",
    ]
    for path, code in modules.items():
        assert not (REPO_ROOT / path).exists(), f"{path}: the example must be a new module"
        folder = Path(path).parent.as_posix()
        assert folder in PACKAGES, f"{path}: not in a package whose registry discovers modules"
        (tmp_path / path).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / path).write_text(code)
    env = {**os.environ, "PYTHONPATH": str(REPO_ROOT), "SDL_VIDEODRIVER": "dummy", "MPLBACKEND": "Agg"}
    done = subprocess.run(
        [sys.executable, "-c", FLY.format(packages=PACKAGES), str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=300,
        env=env,
        cwd=REPO_ROOT,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    assert done.stdout.strip().endswith("flew")
