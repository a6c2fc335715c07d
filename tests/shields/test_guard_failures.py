"""The failures of the paper's shield off the presets, flown end to end (small worlds as dicts).

Each world isolates one reported failure: a thin pillar met head on and crept past, a door jamb
beside a gap that no-echo readings look through, a beam below flight height plus the hull, a
pilot descending while flying level (the floor ratchet), a pilot pushing into the floor or a
ceiling, and take-off with every cell around unknown. ``fastslam-guard`` must pass them all;
where the paper's ``fastslam`` fails one, it is marked as an expected failure of that method
(strict: if the paper's shield starts to pass, the mark must go).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import safeteleop_gym

HULL = 0.38
MARGIN = 0.5
TOLERANCE = 0.12  # m: the vehicle's overshoot of a zero command, and the altimeter's offset
BOUNDS = {"min": [-3.0, -8.0, 0.0], "max": [30.0, 8.0, 5.0]}
START = {"position": [0.0, 0.0, 1.5], "yaw": 0.0}


def world(start=START, **parts) -> dict:
    return {"bounds": BOUNDS, "start": start, **parts}


def pillar(y: float) -> dict:
    """A pillar of radius 0.15 m, 9 m ahead and ``y`` to the left of the line of flight."""
    return world(cylinders=[{"center": [9.0, y, 2.5], "radius": 0.15, "height": 5.0}])


# A wall at x = 9 with a 1.2 m doorway centred on y = 0; the vehicle flies 0.35 m off its axis,
# so its hull (0.38 m) meets the jamb at y = 0.6.
DOORWAY = world(
    start={"position": [0.0, 0.35, 1.5], "yaw": 0.0},
    boxes=[
        {"center": [9.0, -4.3, 2.5], "half_extents": [0.1, 3.7, 2.5]},
        {"center": [9.0, 4.3, 2.5], "half_extents": [0.1, 3.7, 2.5]},
    ],
)
# A box turned 121 deg (train clutter world 0's box 8) whose corner reaches 0.34 m beside the line of
# flight at x = 5.79: the hull (0.38 m) cannot pass it. Met along the front boresight, the corner
# echoes at the cone's rim, the echoes go to the boresight's cell, and the corner leaves the cone
# 1.3 m before it: a reading that sees past the boresight's cell frees it, with the corner's own
# cell freed by the rim rays (shields/echo_arcs.py).
CORNER = world(
    start={"position": [2.0, 0.0, 1.5], "yaw": 0.0},
    boxes=[{"center": [5.85, 1.55, 1.19], "half_extents": [1.01, 0.68, 1.19], "yaw": 2.11}],
)
BEAM = world(boxes=[{"center": [9.0, 0.0, 2.05], "half_extents": [0.15, 8.0, 0.25]}])  # underside 1.8 m
CEILING = world(boxes=[{"center": [10.0, 0.0, 3.2], "half_extents": [16.0, 8.0, 0.2]}])  # underside 3.0 m
OPEN = world()


def fly(shield: str, spec, action, steps: int | None, seed: int = 0, **shield_kwargs) -> list[dict]:
    """Fly ``action`` for ``steps`` (or a script ``[(action, steps), ...]`` with ``steps=None``)."""
    script = [(action, steps)] if steps is not None else action
    kwargs = {"seed": seed, **shield_kwargs} if shield.startswith("fastslam") else None
    env = gym.make(safeteleop_gym.ENV_ID, world=spec, task="free", shield=shield, shield_kwargs=kwargs)
    rows = []
    try:
        env.reset(seed=seed)
        for act, n in script:
            a = np.asarray(act, dtype=np.float32)
            for _ in range(n):
                _, _, terminated, truncated, info = env.step(a)
                rows.append(
                    {
                        "pos": info["position"].copy(),
                        "collision": bool(info["collision"]),
                        "level": info["shield"]["level"],
                    }
                )
                if terminated or truncated:
                    return rows
    finally:
        env.close()
    return rows


def paper_fails(reason: str):
    """The paper's shield with this failure marked (strict), the guard expected to pass."""
    return [pytest.param("fastslam", marks=pytest.mark.xfail(strict=True, reason=reason)), "fastslam-guard"]


@pytest.mark.parametrize("shield", paper_fails("the map forgets the pillar's cell"))
@pytest.mark.parametrize(("y", "seed"), [(0.2, 0), (0.0, 1)])
def test_thin_pillar_met_head_on_and_crept_past(shield, y, seed):
    # Full speed at the pillar, held off; then pushing on at an angle, so that the pillar leaves
    # the front cone while the vehicle creeps along it.
    rows = fly(shield, pillar(y), [([1.0, 0.0, 0.0, 0.0], 200), ([0.5, 0.2, 0.0, 0.0], 300)], None, seed)
    assert not any(r["collision"] for r in rows)


@pytest.mark.parametrize("shield", paper_fails("no-echo readings through the doorway clear the jamb"))
def test_door_jamb_beside_the_gap(shield):
    rows = fly(shield, DOORWAY, [1.0, 0.0, 0.0, 0.0], 400)
    assert not any(r["collision"] for r in rows)


@pytest.mark.parametrize(
    "explain",
    [
        pytest.param(False, marks=pytest.mark.xfail(strict=True, reason="the corner's echo lost")),
        True,
    ],
    ids=["without_explain_echoes", "default"],
)
@pytest.mark.parametrize("seed", [0, 1])
def test_box_corner_beside_the_path_is_not_passed(explain, seed):
    # Without explain_echoes the guard releases the pilot into the corner at 1.5-2.5 m/s on every seed.
    rows = fly("fastslam-guard", CORNER, [1.0, 0.0, 0.0, 0.0], 300, seed, explain_echoes=explain)
    assert not any(r["collision"] for r in rows)
    assert max(r["pos"][0] for r in rows) < 5.79 - HULL  # held before the corner


@pytest.mark.parametrize("shield", paper_fails("the beam's cells are cleared from below"))
@pytest.mark.parametrize("seed", [0, 1])
def test_low_beam(shield, seed):
    rows = fly(shield, BEAM, [1.0, 0.0, 0.0, 0.0], 400, seed)
    assert not any(r["collision"] for r in rows)


@pytest.mark.parametrize("shield", paper_fails("Slow and Stop pass a share of the descent"))
def test_descending_while_flying_level_does_not_ratchet_down(shield):
    rows = fly(shield, "room", [0.12, 0.0, -0.1, 0.0], 600)  # (vx 0.6, vz -0.2) m/s, 30 s
    low = min(r["pos"][2] for r in rows)
    assert low >= HULL + MARGIN - TOLERANCE


@pytest.mark.parametrize("shield", ["fastslam", "fastslam-guard"])
def test_full_descent_keeps_the_margin_to_the_floor(shield):
    rows = fly(shield, OPEN, [0.0, 0.0, -1.0, 0.0], 200)
    assert min(r["pos"][2] for r in rows) >= HULL + MARGIN - TOLERANCE


@pytest.mark.parametrize("shield", ["fastslam", "fastslam-guard"])
def test_full_climb_keeps_the_margin_to_a_ceiling(shield):
    rows = fly(shield, CEILING, [0.0, 0.0, 1.0, 0.0], 200)
    assert max(r["pos"][2] for r in rows) <= 3.0 - HULL - MARGIN + TOLERANCE


@pytest.mark.parametrize("shield", paper_fails("unknown cells around a vehicle at rest call for Evasive"))
def test_no_evasive_right_after_take_off(shield):
    for action in ([0.6, 0.6, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [-0.5, 0.2, -0.5, 0.0]):
        rows = fly(shield, OPEN, action, 40)
        assert all(r["level"] != "evasive" for r in rows), action
