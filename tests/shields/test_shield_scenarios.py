"""The paper's scenarios end to end: gym.make(..., shield=...) with a scripted full-speed pilot.

Paper configuration: ``paper-sim`` sensors (front, left, back, right sonars of 30 deg and 5 m, up,
down, altimeter), FastSLAM with 10 particles and 1 m cells.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from safeteleop_gym.reproduce.scripted import MEMORY, WALL, blind_toward, fly, memory_summary, phase
from safeteleop_gym.sensors.presets import load_sensors

WALL_X = 19.9  # face of the paper-wall wall
FOLLOW_WALL_Y = 8.9  # face of the paper-wall-follow wall
SEEDS = (0, 1, 2)
"""The seeds every scenario claim is checked over (a claim true at one seed only is not made)."""
PAPER_SIM = load_sensors("paper-sim")[0]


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
    flights = {seed: fly("fastslam", "paper-wall", WALL, seed) for seed in SEEDS}
    assert all(
        len(rows) == sum(steps for _, steps, _ in WALL) for rows in flights.values()
    )  # flown to the end
    return flights


@pytest.mark.parametrize("seed", SEEDS)
def test_paper_wall_fastslam_comes_to_rest_short_of_the_wall(paper_wall_fastslam, seed):
    rows = paper_wall_fastslam[seed]
    approach = phase(rows, "approach")
    assert not any(r["collision"] for r in rows)
    gap = WALL_X - approach[-1]["pos"][0]
    assert 0.5 <= gap <= 2.5  # the paper: about 1.3 m
    assert WALL_X - max(r["pos"][0] for r in approach) >= 0.5  # never closer on the way
    speeds = [np.linalg.norm(r["vel"]) for r in approach[-40:]]
    assert np.mean(speeds) < 0.25  # at rest although the pilot still pushes at full speed
    assert approach[-1]["level"] in ("slow", "stop", "evasive") and approach[-1]["cell"] == "O"


@pytest.mark.parametrize("seed", SEEDS)
def test_paper_wall_fastslam_flies_back_at_full_speed(paper_wall_fastslam, seed):
    back = phase(paper_wall_fastslam[seed], "back")
    assert min(r["vel"][0] for r in back) < -4.5  # known-free cells: full speed (5 m/s) away
    assert sum(r["level"] == "none" for r in back) >= 0.9 * len(back)


@pytest.mark.parametrize("seed", SEEDS)
def test_paper_wall_distance_and_velocity_oscillate_while_mapping_ahead(paper_wall_fastslam, seed):
    """Fig. 6-7: far from the wall, unknown space ahead keeps entering the threshold and being
    mapped free, so the reported distance saws up and down, Slow and No action alternate, and
    the speed rises and falls instead of settling."""
    approach = phase(paper_wall_fastslam[seed], "approach")
    far = [r for r in approach if r["pos"][0] < 14.0]  # the wall beyond the 5 m range
    assert len(far) > 40  # precondition: long enough out of range to see the pattern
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
    assert len(again) == 120  # precondition: every phase flown to its end
    assert 0.5 <= FOLLOW_WALL_Y - approach[-1]["pos"][1] <= 2.5
    assert follow[-1]["pos"][0] - follow[0]["pos"][0] > 5.0  # it does follow the wall
    assert max(r["pos"][1] for r in follow) < FOLLOW_WALL_Y - 0.5
    assert separate[-1]["pos"][1] < FOLLOW_WALL_Y - 5.0  # beyond sonar range of the wall
    assert 0.5 <= FOLLOW_WALL_Y - again[-1]["pos"][1] <= 2.5
    assert max(r["pos"][1] for r in again) < FOLLOW_WALL_Y - 0.5


# --------------------------------------------------------------------------- memory

MEMORY_SEEDS = range(5)


@pytest.fixture(scope="module", params=["fastslam", "reactive"])
def memory_pushes(request):
    shield = request.param
    return shield, [memory_summary(fly(shield, "paper-wall", MEMORY, s), PAPER_SIM) for s in MEMORY_SEEDS]


def test_memory_stops_a_push_along_a_blind_direction(memory_pushes):
    """The paper's central claim: after the wall has been seen, fastslam remembers it and stops a
    push along a direction no sonar covers; the reactive baseline, without memory, collides.

    Preconditions, stated and checked per seed: no contact before the push, no sonar facing the
    wall when it starts, and (for fastslam) the wall Occupied in its map along the push. A seed
    where they fail says nothing of memory (at a rest 1.5 m or more from the wall the cell ahead
    can still be Unknown, and active perception turns a sonar to it: a stop, but not from
    memory); the claim needs at least three seeds where they hold, and fastslam never collides.
    """
    shield, pushes = memory_pushes
    assert not any(p["contact_before_push"] for p in pushes)
    assert all(p["blind_at_push"] for p in pushes), pushes  # the turn always leaves the wall unseen
    if shield == "fastslam":
        assert not any(p["collision"] for p in pushes)
        tested = [p for p in pushes if p["mapped_at_push"]]
        assert len(tested) >= 3, pushes
        assert all(p["from_memory"] and p["push_closest_m"] >= 0.4 for p in tested), tested
    else:
        assert all(p["collision"] for p in pushes), pushes


def test_blind_toward_reads_the_cones():
    assert not blind_toward(PAPER_SIM, 0.0)  # the front cone faces +x
    assert blind_toward(PAPER_SIM, math.radians(45.0))  # between the front and the left cones
    assert not blind_toward(PAPER_SIM, math.radians(90.0))  # the right sonar faces +x
    assert not blind_toward(PAPER_SIM, math.radians(10.0))  # inside the front cone's 15 deg


# --------------------------------------------------------------------------- active perception


def test_active_perception_yaws_until_a_sonar_faces_the_motion():
    direction = math.radians(35.0)  # between the front (0 deg) and left (90 deg) cones
    action = [math.cos(direction), math.sin(direction), 0, 0]
    rows = fly("fastslam", "paper-wall", [("go", 80, action)])
    assert len(rows) == 80  # precondition: nothing ended the flight
    assert rows[0]["ap"] and rows[0]["cell"] == "U"  # right after take-off: blind and unknown
    first_off = next(i for i, r in enumerate(rows) if not r["ap"])
    assert first_off < 40
    yaw = rows[first_off]["yaw"]
    assert abs(yaw - direction) < math.radians(15.0)  # the front sonar now faces the motion
    assert not any(r["ap"] for r in rows[first_off + 10 :])  # and keeps facing it
    assert np.linalg.norm(rows[-1]["vel"][:2]) > 1.5  # the pilot's velocity was applied
    v = rows[-1]["vel"][:2] / np.linalg.norm(rows[-1]["vel"][:2])
    assert v @ np.array(action[:2]) > math.cos(math.radians(10))
