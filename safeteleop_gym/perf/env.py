"""``safeteleop perf env``: the real-time factor of one environment.

One ``SafeTeleop/Quadrotor-v0`` (through ``gymnasium.make``, wrappers and all) flies random
commands at 20 Hz: each command is drawn uniformly from the action box and held for ``--hold``
seconds, the way a pilot holds a stick; episodes that end (collision, bounds, time limit) are
reset and the resets are timed too. The real-time factor is simulated seconds per wall-clock
second. A warm-up (numba compilation, first world build) runs before the clock starts. The
process CPU time is printed beside the wall time: on a shared machine the gap is time spent
waiting for a core.

Target (issue 2): at least 200x in ``room`` with ``paper-sim`` sensors on a 2-core machine,
about 250 us per step all in; ``docs/performance.md`` records the figure.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import time

import numpy as np

TARGET_RTF = 200.0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--world", default="room", help="world preset or file (default room)")
    parser.add_argument("--sensors", default="paper-sim", help="sensor preset (default paper-sim)")
    parser.add_argument(
        "--rays", type=int, default=None, help="rays per sonar cone (1, 7, 13, 19; default: the preset's)"
    )
    parser.add_argument("--task", default="goal", choices=("goal", "free"), help="task (default goal)")
    parser.add_argument("--steps", type=int, default=20000, help="timed steps (default 20000)")
    parser.add_argument("--warmup", type=int, default=400, help="untimed steps first (default 400)")
    parser.add_argument(
        "--hold", type=float, default=1.0, help="seconds each random command is held (default 1)"
    )
    parser.add_argument("--dt", type=float, default=0.05, help="control period, s (default 0.05)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the env and of the commands")
    parser.add_argument("--profile", action="store_true", help="also print the 25 costliest functions")


def fly(env, steps: int, hold_steps: int, rng: np.random.Generator) -> tuple[int, float]:
    """Step ``env`` under held random actions; returns (episodes ended, simulated seconds)."""
    episodes = 0
    sim_time = 0.0
    action = rng.uniform(-1.0, 1.0, 4).astype(np.float32)
    dt = env.unwrapped.dt
    for i in range(steps):
        if i % hold_steps == 0:
            action = rng.uniform(-1.0, 1.0, 4).astype(np.float32)
        _, _, terminated, truncated, _ = env.step(action)
        sim_time += dt
        if terminated or truncated:
            episodes += 1
            env.reset()
    return episodes, sim_time


def measure(
    world: str = "room",
    sensors: str | dict = "paper-sim",
    task: str = "goal",
    steps: int = 20000,
    warmup: int = 400,
    hold: float = 1.0,
    dt: float = 0.05,
    seed: int = 0,
    profile: bool = False,
) -> dict:
    """Run the benchmark; returns its figures (and a profile text when ``profile``)."""
    import gymnasium as gym

    import safeteleop_gym

    env = gym.make(safeteleop_gym.ENV_ID, world=world, sensors=sensors, task=task, dt=dt)
    try:
        rng = np.random.default_rng(seed)
        hold_steps = max(1, round(hold / dt))
        env.reset(seed=seed)
        fly(env, warmup, hold_steps, rng)
        env.reset()
        profiler = cProfile.Profile() if profile else None
        t0, c0 = time.perf_counter(), time.process_time()
        if profiler is not None:
            profiler.enable()
        episodes, sim_time = fly(env, steps, hold_steps, rng)
        if profiler is not None:
            profiler.disable()
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    finally:
        env.close()
    out = {
        "world": world,
        "sensors": sensors,
        "task": task,
        "dt": dt,
        "steps": steps,
        "episodes": episodes,
        "sim_s": sim_time,
        "wall_s": wall,
        "cpu_s": cpu,
        "us_per_step": 1e6 * wall / steps,
        "rtf": sim_time / wall,
    }
    if profiler is not None:
        text = io.StringIO()
        pstats.Stats(profiler, stream=text).sort_stats("tottime").print_stats(25)
        out["profile"] = text.getvalue()
    return out


def run(args: argparse.Namespace) -> int:
    if args.steps <= 0 or args.warmup < 0 or args.hold < 0 or args.dt <= 0:
        print("perf env: --steps and --dt must be positive, --warmup and --hold non-negative")
        return 2
    sensors = args.sensors if args.rays is None else {"preset": args.sensors, "defaults": {"rays": args.rays}}
    r = measure(
        world=args.world,
        sensors=sensors,
        task=args.task,
        steps=args.steps,
        warmup=args.warmup,
        hold=args.hold,
        dt=args.dt,
        seed=args.seed,
        profile=args.profile,
    )
    rays = "" if args.rays is None else f" ({args.rays} rays per cone)"
    print(f"world {r['world']}, sensors {args.sensors}{rays}, task {r['task']}, dt {r['dt']} s", end=", ")
    print(f"random commands held {args.hold} s")
    print(f"{r['steps']} steps ({r['episodes']} episodes ended and reset) in {r['wall_s']:.2f} s wall")
    cpu_us = 1e6 * r["cpu_s"] / r["steps"]
    print(f"{r['us_per_step']:.0f} us per step, all in ({cpu_us:.0f} us of process CPU time)")
    verdict = "meets" if r["rtf"] >= TARGET_RTF else "misses"
    print(f"real-time factor: {r['rtf']:.0f}x (simulated s per wall s; target {TARGET_RTF:.0f}x: {verdict})")
    if "profile" in r:
        print(r["profile"])
    return 0
