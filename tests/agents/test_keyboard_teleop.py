"""``safeteleop teleop`` headless: SDL's dummy video driver, synthetic key events, the real simulator."""

from __future__ import annotations

import argparse
import json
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


def test_keys_fly_the_body_frame_by_default(capsys):
    """Yaw a quarter turn left with Q, then W: the vehicle flies where its nose points (+y), not +x."""
    pygame.display.init()
    from agents import teleop as T
    from agents.pilots.keyboard import KeyboardPilot

    views = T._Views(pygame)
    args = argparse.Namespace(
        world="paper-wall",
        shield="none",
        backend="sim",
        backend_kwargs=None,
        sensors=None,
        seed=0,
        max_steps=60,
        realtime=False,
        camera_every=2,
    )
    plan = [("K_q",)] * 18 + [()] * 2 + [("K_w",)] * 40  # 0.9 s at 1.75 rad/s ~ 90 degrees

    for frame, along in (("body", 1), ("world", 0)):
        pilot = KeyboardPilot(window=False, pump_events=False, frame=frame)
        env = T.make_env(args, None)
        try:
            keys = T.scripted_keys(pygame, lambda step: plan[min(step, len(plan) - 1)])
            counts, _ = T.fly(env, pilot, views, args, events=keys)
        finally:
            env.close()
        moved = np.asarray(counts["end"]) - np.asarray(counts["start"])
        assert abs(moved[along]) > 3 * abs(moved[1 - along]) and moved[along] > 0.5, (frame, moved)
    pygame.display.quit()


def test_the_window_shows_the_key_help_and_a_banner_that_agrees(monkeypatch):
    from agents import teleop as T
    from shields.base import Decision

    pygame.display.init()
    views = T._Views(pygame)
    hover = Decision(
        level="stop", overridden=False, pilot_action=np.zeros(4), distance=0.4, ttc=51.2
    ).as_info()
    status, text, level = T._status(3.0, {"shield": hover}, 0.0, "fastslam")
    assert "STOP" not in status and "TTC" not in status and "hover" in text and level == "none"
    views.draw(None, np.zeros((320, 320, 3), np.uint8), status, text, level)
    surf = pygame.surfarray.array3d(views.surface)  # (width, height, 3)
    help_rows = surf[:, T.PANEL_HEIGHT + 30 :, :]
    assert (help_rows.max(axis=2) > 120).any()  # the key help is drawn in the window
    pygame.display.quit()


def test_perf_teleop_reports_every_part(tmp_path):
    out = tmp_path / "teleop.json"
    rc = main(["perf", "teleop", "--seconds", "0.5", "--no-realtime", "--shield", "none", "--json", str(out)])
    r = json.loads(out.read_text())
    assert rc in (0, 1) and r["sim_time_s"] == pytest.approx(0.5)
    assert {p for p, f in r["parts"].items() if f["n"]} == {"step", "live_view", "camera", "draw", "period"}
    assert r["parts"]["live_view"]["cpu_mean_ms"] > 0 and r["cpu_load"] > 0
