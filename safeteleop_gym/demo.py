"""``safeteleop demo``: fly one episode with a simple pilot and print a summary.

The pilot heads straight for the goal at ``--speed`` (a fraction of full speed), slowing within
3 m of it, and yaws so that the front sonar looks along its path. It uses only the observation
(the ``goal`` and ``attitude`` entries), as any pilot must, and it does not avoid anything: in
``room`` a pillar stands on its line, so without a shield the flight ends in a collision. With
``--shield`` the same flight goes through the shield.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--world", default="room", help="world preset or file (default room)")
    parser.add_argument("--sensors", default="paper-sim", help="sensor preset (default paper-sim)")
    parser.add_argument("--shield", default="none", help="shield name (default none)")
    parser.add_argument(
        "--speed", type=float, default=0.6, help="cruise speed as a fraction of full speed (0-1]"
    )
    parser.add_argument("--seed", type=int, default=0, help="episode seed (default 0)")
    parser.add_argument(
        "--image", default=None, metavar="PNG", help="save a chase-camera image of the last step"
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


def run(args: argparse.Namespace) -> int:
    import gymnasium as gym

    import safeteleop_gym

    if not 0.0 < args.speed <= 1.0:
        print("demo: --speed must be in (0, 1]")
        return 2
    render_mode = "rgb_array" if args.image else None
    t0 = time.perf_counter()
    env = gym.make(
        safeteleop_gym.ENV_ID,
        world=args.world,
        sensors=args.sensors,
        task="goal",
        shield=None if args.shield == "none" else args.shield,
        render_mode=render_mode,
    )
    try:
        pilot = GoalPilot(env.unwrapped.obs_layout, args.speed)
        obs, info = env.reset(seed=args.seed)
        start = info["position"].copy()
        path, top_speed, min_clearance, steps, overrides = 0.0, 0.0, info["min_clearance"], 0, 0
        last = start
        terminated = truncated = False
        while not (terminated or truncated):
            obs, _, terminated, truncated, info = env.step(pilot.act(obs))
            steps += 1
            path += float(np.linalg.norm(info["position"] - last))
            last = info["position"]
            top_speed = max(top_speed, float(np.linalg.norm(info["velocity"])))
            min_clearance = min(min_clearance, info["min_clearance"])
            overrides += int(bool(info.get("shield", {}).get("overridden", False)))
        image = env.render() if args.image else None
    finally:
        env.close()
    wall = time.perf_counter() - t0
    if info["success"]:
        outcome = "reached the goal"
    elif info["collision"]:
        outcome = f"collision at {np.round(info['position'], 2).tolist()}"
    elif info["out_of_bounds"]:
        outcome = "left the bounds"
    else:
        outcome = "time limit"
    sim_t = info["t"]
    print(f"demo: world {args.world}, sensors {args.sensors}, shield {args.shield}, seed {args.seed}")
    print(f"  outcome         {outcome}")
    print(f"  flight          {steps} steps, {sim_t:.2f} s simulated, {path:.1f} m flown")
    print(f"  speed           mean {path / max(sim_t, 1e-9):.2f} m/s, top {top_speed:.2f} m/s")
    print(f"  min clearance   {min_clearance:.2f} m (hull to nearest obstacle)")
    print(f"  distance left   {float(np.linalg.norm(info['goal'] - info['position'])):.2f} m to the goal")
    if args.shield != "none":
        print(f"  shield          overrode {overrides} of {steps} commands")
    print(f"  wall time       {wall:.2f} s (including set-up)")
    if image is not None:
        from matplotlib import image as mpimg

        mpimg.imsave(args.image, image)
        print(f"  image           {args.image}")
    return 0
