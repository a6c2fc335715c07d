"""Helpers shared by the experiments: flying a shielded episode, JSON-safe values, rest detection."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

REST_SPEED = 0.25
"""m/s (5 % of full speed): below this speed toward the obstacle the vehicle counts as at rest.

The decision block's Slow level lets a vehicle at its margin creep at ``k(TTC) v``, so the speed
falls to a few tenths of a metre per second and then hovers about a point; "stopped" is the first
moment it falls under this speed."""
ARM_SPEED = 0.5
"""m/s: a rest counts only after the vehicle has moved toward the obstacle faster than this."""


def jsonable(value: Any) -> Any:
    """``value`` as plain JSON: numpy scalars and arrays to Python, non-finite floats to None."""
    if isinstance(value, Mapping):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        x = float(value)
        return round(x, 4) if math.isfinite(x) else None
    return value


def rests(speed_toward: np.ndarray, start: int = 0, stop: int | None = None) -> list[int]:
    """Indices in ``[start, stop)`` where the vehicle comes to rest (see :data:`REST_SPEED`).

    A rest is the first step under ``REST_SPEED`` after the speed toward the obstacle has exceeded
    :data:`ARM_SPEED`; the last one is where the vehicle stops for good (it never sped up toward
    the obstacle again), the earlier ones are stops it resumed from.

    Parameters
    ----------
    speed_toward : ndarray (N,)
        Velocity component toward the obstacle, m/s.
    start, stop : int
        The index range to look at (a phase of the flight).
    """
    out = []
    armed = False
    for i in range(start, len(speed_toward) if stop is None else stop):
        v = float(speed_toward[i])
        if v > ARM_SPEED:
            armed = True
        elif armed and v < REST_SPEED:
            out.append(i)
            armed = False
    return out


def wall_face(world, axis: int) -> float:
    """Coordinate (m) of the face of the world's first box that looks toward decreasing ``axis``.

    The paper's scenarios have one wall: ``paper-wall`` across +x, ``paper-wall-follow`` along x
    at +y; the face the vehicle meets is ``center - half_extent`` on that axis (boxes not yawed).
    """
    box = world.boxes[0]
    return float(box.center[axis] - box.half_extents[axis])


def find_shield(env):
    """The shield object of a (possibly wrapped) shielded env."""
    return env.get_wrapper_attr("shield")


def fly(env, pilot, seed: int) -> dict[str, np.ndarray]:
    """One shielded episode; per-step arrays of what the paper's figures plot.

    Returns
    -------
    dict
        ``t`` (s); ``position``/``velocity`` (N, 3) true, world frame; ``estimate`` (N, 3) the
        shield's position in its map frame; ``velocity_estimate`` (N, 3); ``pilot`` and ``applied``
        (N, 3) commanded velocities, m/s; ``distance`` (m, inf: nothing non-free ahead), ``cell``,
        ``level``, ``overridden``, ``active_perception``, ``collision``, ``min_clearance`` (m);
        ``map_offset`` (3,): world position minus map position at reset (map -> world).
    """
    obs, info = env.reset(seed=seed)
    pilot.reset(seed=seed)
    shield = find_shield(env)
    base = env.unwrapped
    scale = np.array([base.max_speed, base.max_speed, base.backend.command_limits[1]])
    slam = getattr(shield, "slam", None)
    estimate0 = slam.pose() if slam is not None else np.zeros(3)
    offset = np.asarray(info["position"], dtype=np.float64) - estimate0
    rows: dict[str, list] = {
        k: []
        for k in (
            "t",
            "position",
            "velocity",
            "estimate",
            "velocity_estimate",
            "pilot",
            "applied",
            "distance",
            "cell",
            "level",
            "overridden",
            "active_perception",
            "collision",
            "min_clearance",
        )
    }
    terminated = truncated = False
    while not (terminated or truncated):
        action = pilot.act(obs, info)
        obs, _, terminated, truncated, info = env.step(action)
        s = info["shield"]
        rows["t"].append(float(info["t"]))
        rows["position"].append(np.asarray(info["position"], dtype=np.float64))
        rows["velocity"].append(np.asarray(info["velocity"], dtype=np.float64))
        rows["estimate"].append(np.asarray(s["position"], dtype=np.float64))
        rows["velocity_estimate"].append(np.asarray(s["velocity"], dtype=np.float64))
        rows["pilot"].append(np.clip(np.asarray(s["pilot_action"], dtype=np.float64)[:3], -1, 1) * scale)
        rows["applied"].append(np.asarray(s["applied_action"], dtype=np.float64)[:3] * scale)
        rows["distance"].append(float(s["distance"]))
        rows["cell"].append(s["cell"])
        rows["level"].append(s["level"])
        rows["overridden"].append(bool(s["overridden"]))
        rows["active_perception"].append(bool(s["active_perception"]))
        rows["collision"].append(bool(info["collision"]))
        rows["min_clearance"].append(float(info["min_clearance"]))
    out = {k: np.array(v) for k, v in rows.items()}
    out["map_offset"] = offset
    return out
