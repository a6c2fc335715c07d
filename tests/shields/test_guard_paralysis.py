"""The guard held at Stop for good by a layer of cells no sideways cone sees (issue 12, goals).

Right after take-off every cell around is unknown and the guard stops the horizontal command
until active perception has looked. A pilot who descends meanwhile had the descent passed (at rest
there is no current motion to hold height for): the hull's ball (0.43 m with the lateral margin)
sank into the layer of 0.5 m cells below the one the vehicle started in, whose cells beside the
hull the 15 deg cones reach only ~1.9 m out. Unknown within the hull's reach, at distance 0: Stop
for good, in open space. Train flights (reckless-ppo in overhangs) sat so for 500+ of 600 steps
with metres of room. The guard now flies none of the pilot's vertical while an unknown cell
stops the command and brings the centre to the nearest horizontal cell face instead.
"""

from __future__ import annotations

import pytest
from test_guard_failures import OPEN, fly


@pytest.mark.parametrize(
    "hold",
    [
        pytest.param(None, marks=pytest.mark.xfail(strict=True, reason="held at Stop below the layer")),
        "recentre",
    ],
    ids=["descent_passed", "default"],
)
@pytest.mark.parametrize("seed", [0, 1])
def test_a_descent_at_take_off_does_not_hold_the_guard_for_good(hold, seed):
    # Forward at 1 m/s and down at 0.6 m/s from the start, in open space: 15 s.
    rows = fly("fastslam-guard", OPEN, [0.5, 0.0, -0.3, 0.0], 300, seed, hold_at_rest=hold)
    assert not any(r["collision"] for r in rows)
    assert rows[-1]["pos"][0] > 5.0  # kept flying (held at Stop: under 1 m)
