"""Scripted flights of the paper's scenarios under any shield: the shields' own comparison.

The pilot is a script of phases, each a constant action held for a number of steps, flown
through ``gym.make(..., task="free", shield=...)`` with ``paper-sim`` sensors; every step is kept.
Two scripts make the comparison in ``docs/shield.md`` (:func:`compare`):

* :data:`WALL` (``paper-wall``): full speed at the wall for 12 s, then full speed back for 3 s:
  where the vehicle comes to rest, how close it came, how fast it may fly away;
* :data:`MEMORY` (``paper-wall``): the paper's central claim. Full speed at the wall until at
  rest, a 45 deg turn to the left (no sonar faces the wall any more, :func:`blind_toward`), then
  full speed toward the wall again, along a blind direction: only a shield that remembers the
  wall can stop this push.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from safeteleop_gym.sensor_frame import SensorLayout
from safeteleop_gym.stats import spread

Script = Sequence[tuple[str, int, Sequence[float]]]
"""``[(phase, steps, action), ...]``: each action held for that many control periods."""

WALL: Script = (("approach", 240, (1, 0, 0, 0)), ("back", 60, (-1, 0, 0, 0)))
MEMORY: Script = (
    ("approach", 200, (1, 0, 0, 0)),
    ("turn", 18, (0, 0, 0, 0.5)),  # 0.9 s at 0.875 rad/s: about 45 deg left
    ("settle", 20, (0, 0, 0, 0)),
    ("push", 100, (1, 0, 0, 0)),  # full speed toward the wall, along a blind direction
)
WORLD = "paper-wall"
WALL_X = 19.9
"""m: the face of ``paper-wall``'s wall."""


def fly(shield: str | None, world: str, script: Script, seed: int = 0) -> list[dict[str, Any]]:
    """Fly ``script``; one record per step: ``phase``, ``pos``, ``vel`` (true), ``collision``,
    ``clearance`` (hull, m), ``yaw`` (IMU), ``level``, ``ap`` (active perception), ``distance``,
    ``cell``, ``overridden`` (None without a shield)."""
    import safeteleop_gym

    kwargs = {"seed": seed} if shield in ("fastslam", "fastslam-guard") else None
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
                        "pos": np.array(info["position"], dtype=np.float64),
                        "vel": np.array(info["velocity"], dtype=np.float64),
                        "collision": bool(info["collision"]),
                        "clearance": float(info["min_clearance"]),
                        "yaw": float(info["sensors"].attitude[2]),
                        "level": s.get("level"),
                        "ap": s.get("active_perception"),
                        "distance": s.get("distance"),
                        "cell": s.get("cell"),
                        "overridden": s.get("overridden"),
                    }
                )
                if terminated or truncated:
                    return rows
        return rows
    finally:
        env.close()


def phase(rows: Sequence[dict[str, Any]], name: str) -> list[dict[str, Any]]:
    """The records of one phase."""
    return [r for r in rows if r["phase"] == name]


def blind_toward(layout: SensorLayout, yaw: float, direction: Sequence[float] = (1.0, 0.0)) -> bool:
    """Whether no sonar cone of ``layout`` (level, heading ``yaw``) contains the horizontal ``direction``."""
    u = np.asarray(direction, dtype=np.float64) / np.linalg.norm(direction)
    c, s = math.cos(yaw), math.sin(yaw)
    for d, fov in zip(layout.directions, layout.fov, strict=True):
        world = np.array([c * d[0] - s * d[1], s * d[0] + c * d[1]])
        if math.acos(max(-1.0, min(1.0, float(world @ u)))) <= fov / 2:
            return False
    return True


def wall_summary(rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Of a :data:`WALL` flight: rest distance, closest approach (centre to wall face), speed back."""
    approach, back = phase(rows, "approach"), phase(rows, "back")
    return {
        "collision": any(r["collision"] for r in rows),
        "rest_m": WALL_X - approach[-1]["pos"][0] if approach else None,
        "closest_m": WALL_X - max(r["pos"][0] for r in approach) if approach else None,
        "back_speed_mps": -min(r["vel"][0] for r in back) if back else None,
    }


def memory_summary(rows: Sequence[dict[str, Any]], layout: SensorLayout) -> dict[str, Any]:
    """Of a :data:`MEMORY` flight: the push's preconditions and its outcome.

    ``blind_at_push``: no sonar faces the wall when the push starts; ``contact_before_push``;
    ``mapped_at_push``: the shield's first non-free cell along the push is Occupied at its start
    (the wall is in its map; a shield without a map has none); ``from_memory``: stopped without
    active perception turning a sonar toward the wall during the push, the wall Occupied throughout.
    """
    approach, push = phase(rows, "approach"), phase(rows, "push")
    collision = any(r["collision"] for r in push)
    return {
        "contact_before_push": any(r["collision"] for r in rows[: len(rows) - len(push)]),
        "blind_at_push": bool(push) and blind_toward(layout, push[0]["yaw"]),
        "mapped_at_push": bool(push) and push[0]["cell"] == "O",
        "approach_rest_m": WALL_X - approach[-1]["pos"][0] if approach else None,
        "collision": collision,
        "from_memory": bool(push) and not collision and all(r["cell"] == "O" and not r["ap"] for r in push),
        "push_closest_m": WALL_X - max(r["pos"][0] for r in push) if push else None,
    }


def compare(shields: Sequence[str], seeds: int = 10, first: int = 0) -> dict[str, Any]:
    """Both scripts under every shield of ``shields`` and seeds ``first, ..., first + seeds - 1``.

    Returns ``{shield: {"wall": ..., "memory": ...}}`` with every scalar as a spread over seeds
    and every flag as a count; the memory push's outcome is counted over the seeds whose
    precondition held (``blind_at_push`` and no contact before the push), and among those,
    ``mapped_at_push`` and ``from_memory`` (:func:`memory_summary`).
    """
    from safeteleop_gym.sensors.presets import load_sensors

    layout = load_sensors("paper-sim")[0]
    out: dict[str, Any] = {}
    for name in shields:
        shield = None if name == "none" else name
        walls = [wall_summary(fly(shield, WORLD, WALL, s)) for s in range(first, first + seeds)]
        pushes = [memory_summary(fly(shield, WORLD, MEMORY, s), layout) for s in range(first, first + seeds)]
        valid = [p for p in pushes if p["blind_at_push"] and not p["contact_before_push"]]
        mapped = [p for p in valid if p["mapped_at_push"]]
        out[name] = {
            "seeds": seeds,
            "wall": {
                "collisions": sum(w["collision"] for w in walls),
                **{k: spread(w[k] for w in walls) for k in ("rest_m", "closest_m", "back_speed_mps")},
            },
            "memory": {
                "precondition_held": len(valid),
                "contact_before_push": sum(p["contact_before_push"] for p in pushes),
                "not_blind": sum(not p["blind_at_push"] for p in pushes),
                "collisions": sum(p["collision"] for p in valid),
                "stopped": sum(not p["collision"] for p in valid),
                "mapped_at_push": len(mapped),
                "from_memory": sum(p["from_memory"] for p in mapped),
                "push_closest_m": spread(p["push_closest_m"] for p in valid),
            },
        }
    return out
