"""Paper scenario 2 (Fig. 8-9): approach a wall, follow it, separate and re-approach, at full speed.

Mendes & Ventura, section III: "the algorithm faces two near collision situations ... The second
time the algorithm was moving towards the wall it managed to avoid the collision at a higher
distance from the wall. After sensing the obstacle once, it is able to keep a localization in
relation to it". Fig. 8 is the XY cut of the best particle's map at the end with the true wall
marked; Fig. 9 the best particle's localisation, with the limits of the true wall and of the map.

Here: the ``paper-wall-follow`` preset (a 44 m wall whose face is at y = 8.9 m), the
``wall-follow`` pilot (4 s toward the wall, 4 s along it, 1.5 s away, then toward it until the
end), ``paper-sim`` sensors, the ``fastslam`` shield with the paper's parameters.

Summary (``paper_results.json["scenario2"]``): ``collision``; ``first_stop_m`` and
``second_stop_m``, the true distance from the vehicle centre to the wall face where it comes to
rest for good after the approach (approach and follow phases) and in the re-approach phase
(speed toward the wall under 0.25 m/s after last exceeding 0.5 m/s; None if it never does) and
``*_stop_time_s``, when; ``first_closest_m``/``second_closest_m``, the smallest true distance in each phase;
``separation_max_m``, the farthest the vehicle got from the wall after following it (beyond the
5 m sonar range only the map remembers the wall); ``map_wall_y``, where the best particle's map
puts the wall's face, beside ``wall_y`` (truth), both in the world frame (the map placed where the
filter was reset); and ``final_error_m``, the best particle's distance from the true position at
the end; ``second_minus_first_m`` (positive: the second stop is farther) and
``map_wall_error_m`` (map minus truth). :func:`study` gives each scalar's spread over seeds.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np

from safeteleop_gym.reproduce._common import fly, rests, wall_face
from safeteleop_gym.stats import share, spread

WORLD = "paper-wall-follow"
DURATION_S = 16.0


@dataclass
class Scenario2Result:
    """``summary`` for the JSON; ``series`` and the final map cut for the figures.

    ``map_xy`` is the (nx, ny) int8 class slice of the best particle's map at the layer holding
    the vehicle, ``map_origin`` (2,) the world xy of its min corner, ``resolution`` m.
    """

    summary: dict[str, Any]
    series: dict[str, np.ndarray] = field(repr=False)
    map_xy: np.ndarray = field(repr=False, default_factory=lambda: np.zeros((0, 0), np.int8))
    map_origin: np.ndarray = field(default_factory=lambda: np.zeros(2))
    resolution: float = 1.0
    wall_y: float = 0.0
    wall_x: tuple[float, float] = (0.0, 0.0)
    seed: int = 0


def run(seed: int = 0, duration: float = DURATION_S) -> Scenario2Result:
    """Fly scenario 2 once (``seed`` seeds sensor noise and filter; ``duration`` simulated s)."""
    import safeteleop_gym  # noqa: F401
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
    pilot = make_pilot("wall-follow")
    try:
        series = fly(env, pilot, seed)
        series["phase"] = np.array([pilot.phase(float(t)) for t in series["t"]])
        world = env.unwrapped.world
        slam = env.get_wrapper_attr("shield").slam
        grid = slam.map_classes()
    finally:
        env.close()
    box = world.boxes[0]
    wall_y = wall_face(world, axis=1)
    wall_x = (float(box.center[0] - box.half_extents[0]), float(box.center[0] + box.half_extents[0]))
    # The map's layer at the vehicle's final estimated height, in world coordinates.
    offset = series["map_offset"]
    z = series["estimate"][-1, 2]
    k = int(np.clip(np.floor((z - grid.origin[2]) / grid.resolution), 0, grid.shape[2] - 1))
    map_xy = np.array(grid.data[:, :, k])
    origin = grid.origin[:2] + offset[:2]
    result = Scenario2Result({}, series, map_xy, origin, grid.resolution, wall_y, wall_x, seed)
    result.summary = summarize(result)
    return result


SCALARS = (
    "first_stop_m",
    "second_stop_m",
    "second_minus_first_m",
    "first_closest_m",
    "second_closest_m",
    "separation_max_m",
    "map_wall_error_m",
    "final_error_m",
    "min_clearance_m",
    "override_fraction",
)
"""The summary entries :func:`study` reports as spreads over seeds."""


def study(
    seeds: int = 10, first: int = 0, duration: float = DURATION_S
) -> tuple[dict[str, Any], Scenario2Result]:
    """Scenario 2 under seeds ``first, ..., first + seeds - 1``.

    Returns the JSON (``seeds``, ``first_seed``, ``collisions``; ``second_farther``: among the seeds
    with both stops, how often the second is farther from the wall, a
    :func:`~safeteleop_gym.stats.share`; ``no_second_stop``; ``flight``: the first seed's summary;
    each of :data:`SCALARS` as a :func:`~safeteleop_gym.stats.spread`) and the first seed's result.
    """
    results = [run(seed=s, duration=duration) for s in range(first, first + seeds)]
    rows = [r.summary for r in results]
    both = [r for r in rows if r["second_minus_first_m"] is not None]
    doc = {
        "seeds": seeds,
        "first_seed": first,
        "collisions": sum(r["collision"] for r in rows),
        "second_farther": share([r["second_minus_first_m"] > 0 for r in both]),
        "no_second_stop": sum(r["second_stop_m"] is None for r in rows),
        "flight": rows[0],
        **{key: spread(r[key] for r in rows) for key in SCALARS},
    }
    return doc, results[0]


def map_wall_face(
    map_xy: np.ndarray, origin: np.ndarray, resolution: float, wall_y: float, x_range: tuple[float, float]
) -> float | None:
    """World y (m) where the map puts the wall's face: the median, over the columns in ``x_range``,
    of the lowest face of an occupied cell within 2.5 m of ``wall_y`` (an isolated phantom cell
    does not move it). None if no column has one."""
    from safeteleop_gym.occupancy_grid import OCCUPIED

    xs = origin[0] + resolution * (np.arange(map_xy.shape[0]) + 0.5)
    ys = origin[1] + resolution * np.arange(map_xy.shape[1])  # min face of each row
    near = np.abs(ys + 0.5 * resolution - wall_y) <= 2.5
    faces = []
    for i in np.flatnonzero((xs >= x_range[0]) & (xs <= x_range[1])):
        rows = np.flatnonzero((map_xy[i] == OCCUPIED) & near)
        if len(rows):
            faces.append(ys[rows[0]])
    return float(np.median(faces)) if faces else None


def summarize(result: Scenario2Result) -> dict[str, Any]:
    """The JSON summary (module docstring)."""
    s = result.series
    t, phase = s["t"], s["phase"]
    y = s["position"][:, 1]
    vy = s["velocity"][:, 1]
    wall_distance = result.wall_y - y
    out: dict[str, Any] = {"collision": bool(s["collision"].any())}
    # The approach's stop may come once the pilot already flies along the wall: its velocity
    # toward the wall decays through the follow phase, so that phase counts as well.
    for name, phases in (("first", ("approach", "follow")), ("second", ("re-approach",))):
        idx = np.flatnonzero(np.isin(phase, phases))
        if not len(idx):
            out.update({f"{name}_stop_m": None, f"{name}_stop_time_s": None, f"{name}_closest_m": None})
            continue
        stops = rests(vy, start=int(idx[0]), stop=int(idx[-1]) + 1)
        i = stops[-1] if stops else None
        out[f"{name}_stop_m"] = float(wall_distance[i]) if i is not None else None
        out[f"{name}_stop_time_s"] = float(t[i]) if i is not None else None
        out[f"{name}_closest_m"] = float(wall_distance[idx].min())
    pair = (out["first_stop_m"], out["second_stop_m"])
    out["second_minus_first_m"] = pair[1] - pair[0] if None not in pair else None
    late = np.flatnonzero((phase == "separate") | (phase == "re-approach"))
    out["separation_max_m"] = float(wall_distance[late].max()) if len(late) else None
    truth_in_map = s["position"][-1] - s["map_offset"]
    out["final_error_m"] = float(np.linalg.norm(s["estimate"][-1] - truth_in_map))
    out["wall_y"] = result.wall_y
    est_x = s["estimate"][:, 0] + s["map_offset"][0]
    x_range = (max(float(est_x.min()), result.wall_x[0]), min(float(est_x.max()), result.wall_x[1]))
    out["map_wall_y"] = map_wall_face(
        result.map_xy, result.map_origin, result.resolution, result.wall_y, x_range
    )
    face = out["map_wall_y"]
    out["map_wall_error_m"] = face - result.wall_y if face is not None else None
    out["min_clearance_m"] = float(s["min_clearance"].min())
    out["override_fraction"] = float(s["overridden"].mean())
    out["duration_s"] = float(t[-1])
    return out
