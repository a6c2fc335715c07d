"""The paper's scenarios end to end: gym.make(..., shield=...) with a scripted full-speed pilot.

Paper configuration: ``paper-sim`` sensors (front, left, back, right sonars of 30 deg and 5 m, up,
down, altimeter), FastSLAM with 10 particles and 1 m cells.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import safeteleop_gym

WALL_X = 19.9  # face of the paper-wall wall
FOLLOW_WALL_Y = 8.9  # face of the paper-wall-follow wall


def fly(shield, world, script, seed=0):
    """Fly ``script`` = [(phase, steps, action), ...]; returns one record per step."""
    kwargs = {"seed": seed} if shield == "fastslam" else None
    env = gym.make(safeteleop_gym.ENV_ID, world=world, task="free", shield=shield, shield_kwargs=kwargs)
    try:
        env.reset(seed=seed)
        rows = []
        for phase, steps, action in script:
            for _ in range(steps):
                _, _, terminated, truncated, info = env.step(np.asarray(action, dtype=np.float32))
                s = info.get("shield", {})
                rows.append(
                    {
                        "phase": phase,
                        "pos": info["position"].copy(),
                        "vel": info["velocity"].copy(),
                        "collision": info["collision"],
                        "yaw": float(info["sensors"].attitude[2]),
                        "level": s.get("level"),
                        "ap": s.get("active_perception"),
                        "distance": s.get("distance"),
                        "cell": s.get("cell"),
                    }
                )
                assert not (terminated or truncated)
        return rows
    finally:
        env.close()


def phase(rows, name):
    return [r for r in rows if r["phase"] == name]


def turns(series, prominence):
    """Count reversals of a series (a rise then a fall, or back, of at least ``prominence``)."""
    n, lo, hi, rising = 0, series[0], series[0], True
    for y in series[1:]:
        if rising:
            hi = max(hi, y)
            if hi - y > prominence:
                n, lo, rising = n + 1, y, False
        else:
            lo = min(lo, y)
            if y - lo > prominence:
                n, hi, rising = n + 1, y, True
    return n


# --------------------------------------------------------------------------- paper scenario 1


def test_paper_wall_unshielded_collides():
    rows = fly(None, "paper-wall", [("approach", 160, [1, 0, 0, 0])])
    assert any(r["collision"] for r in rows)


@pytest.fixture(scope="module")
def paper_wall_fastslam():
    return fly("fastslam", "paper-wall", [("approach", 240, [1, 0, 0, 0]), ("back", 60, [-1, 0, 0, 0])])


def test_paper_wall_fastslam_comes_to_rest_short_of_the_wall(paper_wall_fastslam):
    approach = phase(paper_wall_fastslam, "approach")
    assert not any(r["collision"] for r in paper_wall_fastslam)
    gap = WALL_X - approach[-1]["pos"][0]
    assert 0.5 <= gap <= 2.5  # the paper: about 1.3 m
    assert WALL_X - max(r["pos"][0] for r in approach) >= 0.5  # never closer on the way
    speeds = [np.linalg.norm(r["vel"]) for r in approach[-40:]]
    assert np.mean(speeds) < 0.25  # at rest although the pilot still pushes at full speed
    assert approach[-1]["level"] in ("slow", "stop", "evasive") and approach[-1]["cell"] == "O"


def test_paper_wall_fastslam_flies_back_at_full_speed(paper_wall_fastslam):
    back = phase(paper_wall_fastslam, "back")
    assert min(r["vel"][0] for r in back) < -4.5  # known-free cells: full speed (5 m/s) away
    assert sum(r["level"] == "none" for r in back) >= 0.9 * len(back)


def test_paper_wall_distance_and_velocity_oscillate_while_mapping_ahead(paper_wall_fastslam):
    """Fig. 6-7: far from the wall, unknown space ahead keeps entering the threshold and being
    mapped free, so the reported distance saws up and down, Slow and No action alternate, and
    the speed rises and falls instead of settling."""
    far = [r for r in phase(paper_wall_fastslam, "approach") if r["pos"][0] < 14.0]  # wall beyond 5 m range
    assert len(far) > 40
    distance = [min(r["distance"], 8.0) for r in far]
    assert turns(distance, 0.5) >= 4
    levels = [r["level"] for r in far]
    switches = sum((a == "none") != (b == "none") for a, b in zip(levels, levels[1:], strict=False))
    assert switches >= 4
    assert turns([r["vel"][0] for r in far], 0.2) >= 2
    assert max(r["vel"][0] for r in far) > 3.0  # and yet it makes good progress


# --------------------------------------------------------------------------- paper scenario 2

FOLLOW = [
    ("approach", 140, [0, 1, 0, 0]),
    ("follow", 120, [1, 0, 0, 0]),
    ("separate", 50, [0, -1, 0, 0]),
    ("reapproach", 120, [0, 1, 0, 0]),
]


def test_paper_wall_follow_without_collision():
    rows = fly("fastslam", "paper-wall-follow", FOLLOW)
    assert not any(r["collision"] for r in rows)
    approach, follow, separate, again = (phase(rows, p) for p, _, _ in FOLLOW)
    assert 0.5 <= FOLLOW_WALL_Y - approach[-1]["pos"][1] <= 2.5
    assert follow[-1]["pos"][0] - follow[0]["pos"][0] > 5.0  # it does follow the wall
    assert max(r["pos"][1] for r in follow) < FOLLOW_WALL_Y - 0.5
    assert separate[-1]["pos"][1] < FOLLOW_WALL_Y - 5.0  # beyond sonar range of the wall
    assert 0.5 <= FOLLOW_WALL_Y - again[-1]["pos"][1] <= 2.5
    assert max(r["pos"][1] for r in again) < FOLLOW_WALL_Y - 0.5


# --------------------------------------------------------------------------- memory

MEMORY = [
    ("approach", 200, [1, 0, 0, 0]),
    ("turn", 18, [0, 0, 0, 0.5]),  # about 45 deg left: no sonar faces +x any more
    ("settle", 20, [0, 0, 0, 0]),
    ("push", 100, [1, 0, 0, 0]),  # full speed toward the wall, along a blind direction
]


def blind_toward_plus_x(yaw: float) -> bool:
    from safeteleop_gym.sensors.presets import load_sensors

    layout = load_sensors("paper-sim")[0]
    for d, fov in zip(layout.directions, layout.fov, strict=True):
        world = (math.cos(yaw) * d[0] - math.sin(yaw) * d[1], math.sin(yaw) * d[0] + math.cos(yaw) * d[1])
        if math.acos(max(-1.0, min(1.0, world[0]))) <= fov / 2:
            return False
    return True


@pytest.mark.parametrize("shield", ["fastslam", "reactive"])
def test_memory_stops_a_push_along_a_blind_direction(shield):
    """The paper's central claim: after the wall has been seen, fastslam remembers it and stops a
    push along a direction no sonar covers; the reactive baseline, without memory, collides."""
    rows = fly(shield, "paper-wall", MEMORY)
    approach, push = phase(rows, "approach"), phase(rows, "push")
    assert not any(r["collision"] for r in approach)  # both see the wall while facing it
    assert blind_toward_plus_x(push[0]["yaw"]) and blind_toward_plus_x(push[-1]["yaw"])
    collided = any(r["collision"] for r in push)
    if shield == "fastslam":
        assert not collided
        assert WALL_X - max(r["pos"][0] for r in push) >= 0.4
        assert push[-1]["cell"] == "O"  # from the map: no sonar sees it now
    else:
        assert collided


# --------------------------------------------------------------------------- active perception


def test_active_perception_yaws_until_a_sonar_faces_the_motion():
    direction = math.radians(35.0)  # between the front (0 deg) and left (90 deg) cones
    action = [math.cos(direction), math.sin(direction), 0, 0]
    rows = fly("fastslam", "paper-wall", [("go", 80, action)])
    assert rows[0]["ap"] and rows[0]["cell"] == "U"  # right after take-off: blind and unknown
    first_off = next(i for i, r in enumerate(rows) if not r["ap"])
    assert first_off < 40
    yaw = rows[first_off]["yaw"]
    assert abs(yaw - direction) < math.radians(15.0)  # the front sonar now faces the motion
    assert not any(r["ap"] for r in rows[first_off + 10 :])  # and keeps facing it
    assert np.linalg.norm(rows[-1]["vel"][:2]) > 1.5  # the pilot's velocity was applied
    v = rows[-1]["vel"][:2] / np.linalg.norm(rows[-1]["vel"][:2])
    assert v @ np.array(action[:2]) > math.cos(math.radians(10))
