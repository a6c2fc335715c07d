"""``safeteleop teleop`` headless: SDL's dummy video driver, synthetic key events, the real simulator."""

from __future__ import annotations

import os
import re
import subprocess
import sys

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")

import numpy as np
import pytest

pygame = pytest.importorskip("pygame")  # the teleop extra

from safeteleop_gym.cli import main  # noqa: E402


def teleop(capsys, *argv: str, keys=()) -> tuple[int, str, np.ndarray | None]:
    """Run ``safeteleop teleop ARGV`` in this process with ``keys`` already pressed."""
    pygame.display.init()
    pygame.event.clear()
    for key in keys:
        pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=key, mod=0))
    rc = main(["teleop", "--no-realtime", *argv])
    out = capsys.readouterr().out
    m = re.search(r"displacement \(([-+\d.]+), ([-+\d.]+), ([-+\d.]+)\) m", out)
    return rc, out, None if m is None else np.array([float(g) for g in m.groups()])


def test_w_held_flies_forward_without_a_shield(capsys):
    rc, out, moved = teleop(
        capsys, "--max-steps", "20", "--world", "paper-wall", "--shield", "none", keys=[pygame.K_w]
    )
    assert rc == 0 and "teleop: 20 steps" in out
    assert moved[0] > 1.0 and abs(moved[1]) < 0.2  # 1 s at up to 5 m/s along +x


def test_no_key_hovers(capsys):
    rc, out, moved = teleop(capsys, "--max-steps", "20", "--shield", "none", "--no-camera")
    assert rc == 0 and np.all(np.abs(moved) < 0.1)


def test_escape_ends_the_session(capsys):
    rc, out, _ = teleop(capsys, "--max-steps", "500", "--shield", "none", keys=[pygame.K_ESCAPE])
    assert rc == 0 and "teleop: 1 steps" in out


def test_default_is_the_fastslam_shield_and_it_flies(capsys):
    rc, out, moved = teleop(capsys, "--max-steps", "20", "--world", "paper-wall", keys=[pygame.K_w])
    assert rc == 0 and "shield fastslam" in out and "teleop: 20 steps" in out
    assert moved[0] > 0.3  # the open space ahead is flown into, if more carefully


def test_console_command_headless():
    env = dict(os.environ, SDL_VIDEODRIVER="dummy", SDL_AUDIODRIVER="dummy")
    cmd = [sys.executable, "-m", "safeteleop_gym.cli", "teleop", "--max-steps", "20", "--no-realtime"]
    done = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert "teleop: 20 steps" in done.stdout and "shield fastslam" in done.stdout
