"""Paper scenario 1 (Fig. 6-7): a full-speed command at a wall beyond sonar range.

Mendes & Ventura, section III: "the robot was ordered a full speed movement towards a wall out of
its sensor range. ... the distance to the 'obstacle' is oscillating until about 7 seconds ...
Unknown cells trigger the active perception routine ... When doing so, unmapped areas become
Free, and the distance to obstacle increases. This proceeds until the real obstacle is found,
which triggers the Slow order until eventually stopping it" "at, approximately, 1.3 meters from
the wall despite being constantly ordered by the user to move in that direction."

Here: the ``paper-wall`` preset (wall face 19.9 m ahead, sonars reach 5 m), the ``straight``
pilot at full speed (5 m/s along +x), ``paper-sim`` sensors and the ``fastslam`` shield with the
paper's parameters (10 particles, 1 m cells, sigma_dist = sigma_alt = 2).

Summary of one flight (:func:`summarize`):

============================= ==============================================================
``collision``                 the hull touched the wall at any step
``first_stop_m``              true distance, vehicle centre to wall face, where the vehicle first
                              comes to rest (speed toward the wall under 0.25 m/s after
                              exceeding 0.5 m/s); ``first_stop_time_s`` when
``first_stop_estimated_m``    the shield's own distance to the first obstacle at that moment
                              (the quantity of Fig. 6, which is what the paper's 1.3 m reads)
``last_stop_m``               the same at the last rest (after which it never sped up again)
``end_distance_m``            true wall distance at the end of the run: the pilot still pushes,
                              and the Slow level's ``k(TTC) v`` lets the vehicle creep
``min_distance_m``            its minimum; ``min_clearance_m`` the hull's
``time_first_override_s``     first step the shield changed the pilot's command
``time_obstacle_seen_s``      first step the first non-free cell ahead is Occupied
``time_wall_found_s``         first step it is Occupied within 1.5 m of where the wall truly is
``oscillations``              upward jumps (> 0.5 m) of the distance before the wall is found:
                              unknown space turned Free by the sonar facing the motion
``max_speed_mps``             largest true speed
``override_fraction``         share of steps with the pilot's command changed
============================= ==============================================================

:func:`study` flies it under several seeds and gives each scalar's spread (median, range).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np

from safeteleop_gym.reproduce._common import REST_SPEED, fly, rests, wall_face
from safeteleop_gym.stats import spread

WORLD = "paper-wall"
DURATION_S = 12.0
JUMP_M = 0.5
"""m: a rise of the shield's distance larger than this counts as one oscillation (Fig. 6)."""
WALL_MATCH_M = 1.5
"""m: an Occupied cell ahead within this of the true wall distance is the wall (not a phantom)."""


@dataclass
class Scenario1Result:
    """``summary`` for the JSON; ``series`` (per-step arrays, see :func:`~._common.fly`) for the figures."""

    summary: dict[str, Any]
    series: dict[str, np.ndarray] = field(repr=False)
    wall_x: float = 0.0
    seed: int = 0


def run(seed: int = 0, duration: float = DURATION_S) -> Scenario1Result:
    """Fly scenario 1 once.

    Parameters
    ----------
    seed : int
        Seeds the env's sensor noise and the filter.
    duration : float
        Simulated seconds.
    """
    import safeteleop_gym  # noqa: F401  (registers the env)
    from agents import make_pilot

    env = gym.make(
        "SafeTeleop/Quadrotor-v0",
        world=WORLD,
        task="free",
        sensors="paper-sim",
        shield="fastslam",
        shield_kwargs={"seed": seed, "num_particles": 10, "resolution": 1.0},
        time_limit=duration,
    )
    try:
        series = fly(env, make_pilot("straight"), seed)
        wall_x = wall_face(env.unwrapped.world, axis=0)
    finally:
        env.close()
    return Scenario1Result(summarize(series, wall_x), series, wall_x, seed)


SCALARS = (
    "first_stop_m",
    "first_stop_estimated_m",
    "first_stop_time_s",
    "last_stop_m",
    "end_distance_m",
    "min_distance_m",
    "min_clearance_m",
    "time_first_override_s",
    "time_wall_found_s",
    "oscillations",
    "max_speed_mps",
    "override_fraction",
    "active_perception_steps",
)
"""The summary entries :func:`study` reports as spreads over seeds."""


def study(
    seeds: int = 10, first: int = 0, duration: float = DURATION_S
) -> tuple[dict[str, Any], Scenario1Result]:
    """Scenario 1 under seeds ``first, ..., first + seeds - 1``.

    Returns the JSON (``seeds``, ``first_seed``, ``collisions``, ``flight``: the first seed's summary,
    and each of :data:`SCALARS` as a :func:`~safeteleop_gym.stats.spread`) and the first seed's
    result (for the figures).
    """
    results = [run(seed=s, duration=duration) for s in range(first, first + seeds)]
    rows = [r.summary for r in results]
    doc = {
        "seeds": seeds,
        "first_seed": first,
        "collisions": sum(r["collision"] for r in rows),
        "flight": rows[0],
        **{key: spread(r[key] for r in rows) for key in SCALARS},
    }
    return doc, results[0]


def summarize(series: dict[str, np.ndarray], wall_x: float) -> dict[str, Any]:
    """The JSON summary of one flight (see the module docstring)."""
    t = series["t"]
    x = series["position"][:, 0]
    vx = series["velocity"][:, 0]
    wall_distance = wall_x - x
    distance = series["distance"]
    occupied = series["cell"] == "O"
    seen = np.flatnonzero(occupied)
    # The wall itself: an Occupied cell ahead where the wall truly is (1 m cells, some drift).
    found = np.flatnonzero(occupied & (np.abs(distance - wall_distance) < WALL_MATCH_M))
    i_found = int(found[0]) if len(found) else len(t)
    d = np.where(np.isfinite(distance[:i_found]), distance[:i_found], np.nan)
    rises = np.diff(d)
    oscillations = int(np.sum(rises > JUMP_M))
    stops = rests(vx)
    i_first, i_last = (stops[0], stops[-1]) if stops else (None, None)
    over = np.flatnonzero(series["overridden"])
    speed = np.linalg.norm(series["velocity"], axis=1)
    return {
        "collision": bool(series["collision"].any()),
        "first_stop_m": float(wall_distance[i_first]) if i_first is not None else None,
        "first_stop_estimated_m": float(distance[i_first]) if i_first is not None else None,
        "first_stop_time_s": float(t[i_first]) if i_first is not None else None,
        "last_stop_m": float(wall_distance[i_last]) if i_last is not None else None,
        "rests": len(stops),
        "rest_speed_mps": REST_SPEED,
        "time_first_override_s": float(t[over[0]]) if len(over) else None,
        "time_obstacle_seen_s": float(t[seen[0]]) if len(seen) else None,
        "time_wall_found_s": float(t[i_found]) if i_found < len(t) else None,
        "oscillations": oscillations,
        "max_speed_mps": float(speed.max()),
        "end_distance_m": float(wall_distance[-1]),
        "min_distance_m": float(wall_distance.min()),
        "min_clearance_m": float(series["min_clearance"].min()),
        "override_fraction": float(series["overridden"].mean()),
        "active_perception_steps": int(series["active_perception"].sum()),
        "duration_s": float(t[-1]),
    }
