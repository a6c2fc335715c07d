"""``safeteleop demo``: one flight, without a shield and with the paper's, side by side.

The pilot heads straight for the goal at ``--speed`` (a fraction of full speed), slowing within
3 m of it, and yaws so that the front sonar looks along its path. It uses only the observation
(the ``goal`` and ``attitude`` entries), as any pilot must, and it does not avoid anything: in
``room`` a pillar stands on its line, so without a shield the flight ends in a collision, and with
``fastslam`` the shield stops it short of the pillar. The same seed flies every shield of
``--shields`` (default ``none,fastslam``), so the columns differ by the shield alone.
"""

from __future__ import annotations

import argparse
import math
import time
from dataclasses import dataclass

import numpy as np

from safeteleop_gym.cli import add_max_time

DEFAULT_SHIELDS = ("none", "fastslam")
DEFAULT_MAX_TIME_S = 15.0
"""Simulated s: the unshielded flight hits the pillar after about 2 s; the shielded one hovers short of it."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--world", default="room", help="world preset or file (default room)")
    parser.add_argument("--sensors", default="paper-sim", help="sensor preset (default paper-sim)")
    parser.add_argument(
        "--shields",
        default=",".join(DEFAULT_SHIELDS),
        help=f"comma list of shields to fly the same flight with (default {','.join(DEFAULT_SHIELDS)})",
    )
    parser.add_argument(
        "--speed", type=float, default=0.6, help="cruise speed as a fraction of full speed (0-1]"
    )
    parser.add_argument("--seed", type=int, default=0, help="episode seed (default 0)")
    add_max_time(parser, DEFAULT_MAX_TIME_S)
    parser.add_argument(
        "--image",
        default=None,
        metavar="PNG",
        help="save the chase-camera image of each flight's last step (PNG, one per shield: NAME-SHIELD.png)",
    )


class GoalPilot:
    """Fly at ``speed`` (fraction of full) towards the goal entry of the observation, nose first."""

    def __init__(self, obs_layout: dict[str, slice], speed: float) -> None:
        self.goal = obs_layout["goal"]
        self.attitude = obs_layout["attitude"]
        self.speed = speed

    def act(self, obs: np.ndarray) -> np.ndarray:
        g = obs[self.goal].astype(np.float64)
        horizontal = math.hypot(g[0], g[1])
        action = np.zeros(4, dtype=np.float32)
        if horizontal > 1e-6:
            k = self.speed * min(1.0, horizontal / 3.0) / horizontal
            action[0], action[1] = k * g[0], k * g[1]
            heading = math.atan2(g[1], g[0])
            yaw = float(obs[self.attitude][2])
            action[3] = np.clip(2.0 * math.remainder(heading - yaw, 2.0 * math.pi), -1.0, 1.0)
        action[2] = np.clip(g[2], -1.0, 1.0) * 0.5
        return action


@dataclass
class Flight:
    """What one flight did."""

    shield: str
    outcome: str
    steps: int
    sim_time: float
    path: float
    top_speed: float
    min_clearance: float
    distance_left: float
    overrides: int
    wall_time: float
    image: np.ndarray | None


def fly(args: argparse.Namespace, shield: str) -> Flight:
    """Fly the demo's flight once with ``shield``."""
    import gymnasium as gym

    import safeteleop_gym

    t0 = time.perf_counter()
    env = gym.make(
        safeteleop_gym.ENV_ID,
        world=args.world,
        sensors=args.sensors,
        task="goal",
        time_limit=args.max_time,
        shield=shield,
        render_mode="rgb_array" if args.image else None,
    )
    try:
        pilot = GoalPilot(env.unwrapped.obs_layout, args.speed)
        obs, info = env.reset(seed=args.seed)
        last = info["position"]
        path, top_speed, min_clearance, steps, overrides = 0.0, 0.0, info["min_clearance"], 0, 0
        terminated = truncated = False
        while not (terminated or truncated):
            obs, _, terminated, truncated, info = env.step(pilot.act(obs))
            steps += 1
            path += float(np.linalg.norm(info["position"] - last))
            last = info["position"]
            top_speed = max(top_speed, float(np.linalg.norm(info["velocity"])))
            min_clearance = min(min_clearance, info["min_clearance"])
            overrides += int(info["shield"]["overridden"])
        image = env.render() if args.image else None
    finally:
        env.close()
    if info["success"]:
        outcome = "reached the goal"
    elif info["collision"]:
        outcome = "collision at (" + ", ".join(f"{x:.1f}" for x in info["position"]) + ")"
    elif info["out_of_bounds"]:
        outcome = "left the bounds"
    else:
        outcome = f"no collision in {info['t']:.0f} s"
    return Flight(
        shield=shield,
        outcome=outcome,
        steps=steps,
        sim_time=float(info["t"]),
        path=path,
        top_speed=top_speed,
        min_clearance=float(min_clearance),
        distance_left=float(np.linalg.norm(info["goal"] - info["position"])),
        overrides=overrides,
        wall_time=time.perf_counter() - t0,
        image=image,
    )


def table(flights: list[Flight]) -> list[str]:
    """The flights side by side, one column each."""
    rows = [
        ("shield", [f.shield for f in flights]),
        ("outcome", [f.outcome for f in flights]),
        ("flight", [f"{f.sim_time:.1f} s, {f.path:.1f} m" for f in flights]),
        ("speed", [f"mean {f.path / max(f.sim_time, 1e-9):.1f}, top {f.top_speed:.1f} m/s" for f in flights]),
        ("min clearance", [f"{f.min_clearance:.2f} m" for f in flights]),
        ("goal", [f"{f.distance_left:.1f} m away" for f in flights]),
        ("overridden", [f"{f.overrides} of {f.steps} commands" for f in flights]),
        ("wall time", [f"{f.wall_time:.1f} s" for f in flights]),
    ]
    width = max(len(v) for _, values in rows for v in values) + 3
    return [f"  {label:<15}" + "".join(f"{v:<{width}}" for v in values).rstrip() for label, values in rows]


def run(args: argparse.Namespace) -> int:
    from safeteleop_gym.errors import ConfigError
    from shields.registry import resolve_shield

    if not 0.0 < args.speed <= 1.0:
        raise ConfigError(f"--speed: must be in (0, 1], got {args.speed}")
    if not (math.isfinite(args.max_time) and args.max_time > 0):
        raise ConfigError(f"--max-time: must be a positive number of seconds, got {args.max_time}")
    shields = [s.strip() for s in args.shields.split(",")]
    for s in shields:
        resolve_shield(s)  # a typo is one line naming it, before anything flies
    print(
        f"demo: world {args.world}, sensors {args.sensors}, seed {args.seed}: a pilot flying straight "
        f"for the goal at {args.speed:.0%} of full speed, avoiding nothing, with "
        + " and with ".join("no shield" if s == "none" else f"the {s} shield" for s in shields)
    )
    flights = [fly(args, s) for s in shields]
    print("\n".join(table(flights)))
    if args.image:
        from pathlib import Path

        from matplotlib import image as mpimg

        base = Path(args.image)
        for f in flights:
            path = base.with_name(f"{base.stem}-{f.shield}{base.suffix or '.png'}")
            mpimg.imsave(path, f.image)
            print(f"  chase camera   {path}")
    return 0
