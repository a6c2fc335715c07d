"""Not bought with paralysis: ``fastslam-guard`` flies past what is not in the way.

Along a wall 1.2 m beside the path and through a 2 m gap in a wall, at 2 m/s commanded, the guard
keeps at least 80 % of the commanded speed over the stretch that passes them (with 5 m sonars the
unknown space ahead caps any sensor shield near full speed; 2 m/s is under that cap).
"""

from __future__ import annotations

import numpy as np
import pytest
from test_guard_failures import fly, pillar, world

WALL_ALONGSIDE = world(boxes=[{"center": [15.0, 1.3, 2.5], "half_extents": [20.0, 0.1, 2.5]}])  # face y = 1.2
GAP = world(
    boxes=[
        {"center": [10.0, -4.5, 2.5], "half_extents": [0.1, 3.5, 2.5]},
        {"center": [10.0, 4.5, 2.5], "half_extents": [0.1, 3.5, 2.5]},
    ]
)  # the gap: y in [-1, 1] at x = 10

# The guard's option that passes a pillar in the way and keeps the wall passage (docs/shield.md): off
# by default, because on train seeds it collided more (a beam's underside flown along, a tree from
# the blind wedge between cones).
PASSING = {"slide": True}
# The figures' options by name: the slide, and a no-echo reading weak at its cones' rims (off).
OPTIONS = {"slide": PASSING, "rim": {"no_echo_core": 0.5}}


def kept_speed(rows, x0=3.0, x1=14.0) -> float:
    """Mean speed along x between ``x0`` and ``x1`` (the stretch past the wall or through the gap), m/s."""
    x = np.array([r["pos"][0] for r in rows])
    assert x.max() > x1, f"the vehicle got no further than x = {x.max():.2f} m"
    i0, i1 = int(np.argmax(x > x0)), int(np.argmax(x > x1))
    return float((x[i1] - x[i0]) / ((i1 - i0) * 0.05))


@pytest.mark.parametrize("spec", [WALL_ALONGSIDE, GAP], ids=["wall-1.2m-off", "gap-2m"])
def test_keeps_80_percent_of_the_commanded_speed(spec):
    rows = fly("fastslam-guard", spec, [0.4, 0.0, 0.0, 0.0], 260)  # 2 m/s along +x
    assert not any(r["collision"] for r in rows)
    assert kept_speed(rows) >= 0.8 * 2.0


@pytest.mark.benchmark
@pytest.mark.parametrize(
    "shield", ["fastslam-guard", "fastslam-guard+slide", "fastslam-guard+rim", "fastslam", "oracle"]
)
@pytest.mark.parametrize("speed", [2.0, 5.0])
@pytest.mark.parametrize("spec", [world(), WALL_ALONGSIDE, GAP], ids=["open", "wall-1.2m-off", "gap-2m"])
def test_kept_speed_figures(shield, speed, spec):
    """The figures of docs/shield.md: share of the commanded speed kept, seeds 0 and 1."""
    name, _, option = shield.partition("+")
    kwargs = OPTIONS.get(option, {})
    for seed in (0, 1):
        rows = fly(name, spec, [speed / 5.0, 0.0, 0.0, 0.0], 300, seed, **kwargs)
        assert not any(r["collision"] for r in rows)
        x_max = max(r["pos"][0] for r in rows)
        kept = f"{100 * kept_speed(rows) / speed:.0f} %" if x_max > 14.0 else f"stopped at x = {x_max:.1f} m"
        print(f"{shield} {speed} m/s seed {seed}: {kept}")


@pytest.mark.parametrize("spec", [WALL_ALONGSIDE, GAP], ids=["wall-1.2m-off", "gap-2m"])
def test_with_the_slide_it_keeps_80_percent(spec):
    rows = fly("fastslam-guard", spec, [0.4, 0.0, 0.0, 0.0], 260, **PASSING)
    assert not any(r["collision"] for r in rows)
    assert kept_speed(rows) >= 0.8 * 2.0


@pytest.mark.parametrize(
    "shield",
    [
        pytest.param("fastslam", marks=pytest.mark.xfail(strict=True, reason="hovers before the pillar")),
        pytest.param(
            "fastslam-guard",
            marks=pytest.mark.xfail(strict=True, reason="hovers before the pillar: the slide is off"),
        ),
    ],
)
def test_a_pillar_in_the_way_is_passed(shield):
    # A pillar (r 0.15 m) 9 m ahead, 0.3 m off the line of flight, pushed at with 2 m/s: the paper's
    # block holds the vehicle before it for as long as the pilot pushes, and so does the guard by
    # default. Failing first: the mark goes when the guard passes it.
    rows = fly(shield, pillar(0.3), [0.4, 0.0, 0.0, 0.0], 300)
    assert not any(r["collision"] for r in rows)
    assert max(r["pos"][0] for r in rows) > 11.0


@pytest.mark.parametrize("offset", [0.3, -0.3, 0.0])
def test_with_the_slide_a_pillar_in_the_way_is_passed(offset):
    # The slide turns the push past the pillar; when the map moves the pillar's cell under the
    # turn, the vehicle, stopped within the clearance of the face ahead, steps sideways until a
    # turn passes it (docs/shield.md).
    rows = fly("fastslam-guard", pillar(offset), [0.4, 0.0, 0.0, 0.0], 300, **PASSING)
    assert not any(r["collision"] for r in rows)
    assert max(r["pos"][0] for r in rows) > 11.0
