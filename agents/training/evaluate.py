"""Evaluate a pilot: fly seeded episodes and reduce them to collision, goal and speed statistics.

The episode loop and its metrics follow ``safeteleop bench`` (the environment reset with seed ``s``,
the pilot with :func:`pilot_seed` of ``s``, ``collision`` = the hull touched an obstacle at least
once, ``mean_speed_mps`` = mean ground-truth ``|v|`` over the steps), so a model card's numbers and a
benchmark of the same pilots, world, shield and seeds agree. For a collision it also keeps what
happened just before the impact (:data:`IMPACT_FIELDS`), to say *how* a shield was beaten.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from agents.base import Pilot
from safeteleop_gym.shield_info import THREAT_LEVELS

ENV_ID = "SafeTeleop/Quadrotor-v0"
_PILOT_STREAM = 0x50494C54  # "PILT": the same salt as the benchmark's pilot seeds
IMPACT_FIELDS = (
    "impact_speed_mps",
    "impact_vz_mps",
    "impact_bearing_deg",
    "sonar_offset_deg",
    "impact_obstacle",
    "impact_altitude_m",
    "impact_level",
    "impact_cell",
    "impact_distance_m",
    "worst_level_1s",
    "overrides_1s",
    "time_s",
)
"""For a collision episode: speed and vertical speed at impact (m/s); bearing of the horizontal
velocity in the body frame (deg, 0 = forward, counter-clockwise); its angle to the nearest
horizontal sonar axis (deg; half the gap between sonars is the worst case); what was hit (``floor``,
``box`` or ``pillar``: the nearest of the three at impact) and the height above the floor (m); the
shield's level, cell class and distance on the step before impact; the most severe level and the
number of overrides in the last second; and the time of impact (s)."""


def pilot_seed(seed: int) -> int:
    """The pilot's seed for an episode seed: ``SeedSequence((seed, "PILT"))``'s first word.

    The benchmark's derivation (``safeteleop_gym.bench.episode.pilot_seed``), so a pilot flies the
    same episode here and in a benchmark.
    """
    return int(np.random.SeedSequence((int(seed), _PILOT_STREAM)).generate_state(1, np.uint32)[0])


def make_eval_env(world: str, shield: str | None, max_steps: int, **kw: Any):
    """``gym.make`` of the goal task on ``world`` with ``shield`` (None or "none": no shield)."""
    import gymnasium as gym

    import safeteleop_gym  # noqa: F401  (registers the id)

    shield = None if shield in (None, "none") else shield
    return gym.make(ENV_ID, world=world, task="goal", shield=shield, max_episode_steps=max_steps, **kw)


def _horizontal_sonar_yaws(env) -> np.ndarray:
    """Body-frame yaw (rad) of each sonar whose axis is mostly horizontal; empty if unknown."""
    layout = env.unwrapped.layout
    if layout is None:
        return np.zeros(0)
    d = np.asarray(layout.directions, dtype=np.float64)
    horizontal = np.abs(d[:, 2]) < 0.5
    return np.arctan2(d[horizontal, 1], d[horizontal, 0])


def _wrap_deg(a: float) -> float:
    return float((a + 180.0) % 360.0 - 180.0)


def _struck(world, position: np.ndarray) -> tuple[str, float]:
    """What a vehicle at ``position`` touches: the nearest of floor, boxes and pillars; and its height."""
    if world is None or not np.all(np.isfinite(position)):
        return "n/a", math.nan
    height = float(position[2] - world.floor_z)
    sunk = world.bounds_min - np.array([0.0, 0.0, 1e3])  # move the floor out of the way
    d = {"floor": height}
    if world.boxes:
        d["box"] = float(dataclasses.replace(world, cylinders=(), bounds_min=sunk).distance(position))
    if world.cylinders:
        d["pillar"] = float(dataclasses.replace(world, boxes=(), bounds_min=sunk).distance(position))
    return min(d, key=d.get), height


def _impact(
    history: Sequence[Mapping[str, Any]],
    info: Mapping[str, Any],
    sonar_yaws: np.ndarray,
    dt: float,
    world=None,
) -> dict[str, Any]:
    """The :data:`IMPACT_FIELDS` of a collision step ``info`` given the previous steps' infos."""
    v = np.asarray(info.get("velocity", np.full(3, np.nan)), dtype=np.float64)
    frame = info.get("sensors")
    yaw = float(np.asarray(frame.attitude)[2]) if frame is not None else 0.0
    bearing = _wrap_deg(math.degrees(math.atan2(v[1], v[0]) - yaw))
    offset = math.nan
    if sonar_yaws.size:
        offset = float(min(abs(_wrap_deg(bearing - math.degrees(s))) for s in sonar_yaws))
    before = history[-1] if history else {}
    shield = before.get("shield") or {}
    last = [h.get("shield") or {} for h in history[-int(round(1.0 / dt)) :]]
    levels = [
        THREAT_LEVELS.index(s.get("level", "none")) if s.get("level", "none") in THREAT_LEVELS else 0
        for s in last
    ]
    obstacle, height = _struck(world, np.asarray(info.get("position", np.full(3, np.nan)), dtype=np.float64))
    return {
        "impact_speed_mps": float(np.linalg.norm(v)),
        "impact_vz_mps": float(v[2]),
        "impact_bearing_deg": bearing,
        "sonar_offset_deg": offset,
        "impact_obstacle": obstacle,
        "impact_altitude_m": height,
        "impact_level": str(shield.get("level", "n/a")),
        "impact_cell": str(shield.get("cell", "n/a")),
        "impact_distance_m": float(shield.get("distance", math.nan)),
        "worst_level_1s": THREAT_LEVELS[max(levels)] if levels else "n/a",
        "overrides_1s": int(sum(bool(s.get("overridden")) for s in last)),
        "time_s": float(info.get("t", math.nan)),
    }


def fly_episode(env, pilot: Pilot, seed: int, max_steps: int) -> dict[str, Any]:
    """Fly one episode; return its row (see :func:`evaluate` for the fields)."""
    obs, info = env.reset(seed=seed)
    pilot.reset(seed=pilot_seed(seed))
    dt = float(env.unwrapped.dt)
    sonar_yaws = _horizontal_sonar_yaws(env)
    steps, speed_sum, overrides = 0, 0.0, 0
    collision = success = out_of_bounds = False
    closest = math.inf
    time_to_goal = None
    impact: dict[str, Any] = {}
    history: list[Mapping[str, Any]] = [info]
    while steps < max_steps:
        obs, _r, terminated, truncated, info = env.step(pilot.act(obs, info))
        steps += 1
        speed_sum += float(np.linalg.norm(np.asarray(info.get("velocity", np.zeros(3)), dtype=np.float64)))
        c = 0.0 if info.get("collision") else float(info.get("min_clearance", math.inf))
        closest = min(closest, c) if math.isfinite(c) else closest
        shield = info.get("shield") or {}
        overrides += bool(shield.get("overridden"))
        if info.get("collision") and not collision:
            impact = _impact(history, info, sonar_yaws, dt, env.unwrapped.world)
        collision |= bool(info.get("collision"))
        if info.get("success") and not success:
            time_to_goal = steps * dt
        success |= bool(info.get("success"))
        out_of_bounds |= bool(info.get("out_of_bounds"))
        history.append(info)
        if len(history) > 40:
            del history[0]
        if terminated or truncated:
            break
    outcome = (
        "collision"
        if collision
        else "success"
        if success
        else "out_of_bounds"
        if out_of_bounds
        else "time_limit"
    )
    row = {
        "seed": int(seed),
        "collision": collision,
        "success": success,
        "outcome": outcome,
        "steps": steps,
        "sim_time_s": steps * dt,
        "mean_speed_mps": speed_sum / max(steps, 1),
        "min_clearance_m": closest if math.isfinite(closest) else math.nan,
        "intervention_rate": overrides / max(steps, 1),
        "time_to_goal_s": time_to_goal,
    }
    row.update(impact)
    return row


def wilson_interval(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion ``k / n`` (95 % for ``z = 1.96``)."""
    if n == 0:
        return (math.nan, math.nan)
    p = k / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return (max(0.0, centre - half), min(1.0, centre + half))


def summarize(rows: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Rates (with Wilson 95 % intervals) and means over evaluation rows."""
    n = len(rows)
    k_col = sum(bool(r["collision"]) for r in rows)
    k_goal = sum(bool(r["success"]) for r in rows)
    times = [r["time_to_goal_s"] for r in rows if r.get("time_to_goal_s") is not None]
    return {
        "episodes": n,
        "collision_rate": k_col / n if n else math.nan,
        "collision_ci95": wilson_interval(k_col, n),
        "success_rate": k_goal / n if n else math.nan,
        "success_ci95": wilson_interval(k_goal, n),
        "mean_speed_mps": float(np.mean([r["mean_speed_mps"] for r in rows])) if n else math.nan,
        "mean_min_clearance_m": float(np.nanmean([r["min_clearance_m"] for r in rows])) if n else math.nan,
        "intervention_rate": float(np.mean([r["intervention_rate"] for r in rows])) if n else math.nan,
        "mean_time_to_goal_s": float(np.mean(times)) if times else math.nan,
    }


def evaluate(
    pilot: Pilot | Callable[[], Pilot],
    world: str = "clutter",
    shield: str | None = None,
    episodes: int = 50,
    first_seed: int = 0,
    max_steps: int = 600,
    env=None,
) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """Fly ``episodes`` episodes (seeds ``first_seed ...``) and summarise them.

    Parameters
    ----------
    pilot : Pilot or a callable returning one
    world, shield, max_steps
        The environment (:func:`make_eval_env`); ignored if ``env`` is given.
    episodes, first_seed
        How many episodes, and the first environment seed.

    Returns
    -------
    summary : dict
        :func:`summarize` of the rows.
    rows : list of dict
        One per episode: ``seed``, ``collision``, ``success``, ``outcome``, ``steps``,
        ``sim_time_s``, ``mean_speed_mps``, ``min_clearance_m``, ``intervention_rate``,
        ``time_to_goal_s`` and, for collisions, the :data:`IMPACT_FIELDS`.
    """
    if callable(pilot) and not hasattr(pilot, "act"):
        pilot = pilot()
    own = env is None
    env = make_eval_env(world, shield, max_steps) if own else env
    try:
        rows = [fly_episode(env, pilot, first_seed + i, max_steps) for i in range(int(episodes))]
    finally:
        if own:
            env.close()
    return summarize(rows), rows


def describe_impacts(rows: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Aggregate the impact fields of the collision rows: how the collisions happened."""
    hits = [r for r in rows if r.get("collision") and "impact_speed_mps" in r]
    if not hits:
        return {"collisions": 0}

    def counts(key: str) -> dict[str, int]:
        out: dict[str, int] = {}
        for r in hits:
            out[str(r[key])] = out.get(str(r[key]), 0) + 1
        return dict(sorted(out.items(), key=lambda kv: -kv[1]))

    offsets = np.array([r["sonar_offset_deg"] for r in hits], dtype=np.float64)
    return {
        "collisions": len(hits),
        "mean_impact_speed_mps": float(np.mean([r["impact_speed_mps"] for r in hits])),
        "mean_abs_vz_mps": float(np.mean([abs(r["impact_vz_mps"]) for r in hits])),
        "mean_sonar_offset_deg": float(np.nanmean(offsets)) if np.any(np.isfinite(offsets)) else math.nan,
        "obstacle": counts("impact_obstacle"),
        "world": counts("world") if all("world" in r for r in hits) else {},
        "mean_altitude_m": float(np.nanmean([r["impact_altitude_m"] for r in hits])),
        "level_before_impact": counts("impact_level"),
        "cell_before_impact": counts("impact_cell"),
        "worst_level_last_1s": counts("worst_level_1s"),
        "mean_time_s": float(np.mean([r["time_s"] for r in hits])),
    }
