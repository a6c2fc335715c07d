"""``safeteleop perf shield``: the decision block's cost per step and the shielded env's speed.

Two measurements (issue 4):

1. **Decision block** (:class:`shields.decision.DecisionBlock.decide`, Fig. 2: two volume checks,
   active perception, classifier, multiplexer) on a map window the size the fastslam shield reads
   (17^3 cells of 1 m: a walled room, unknown beyond, a few pillars), from random positions,
   velocities and pilot actions drawn beforehand. Target: at most 50 us per step.
2. **Shielded env**: ``gym.make("SafeTeleop/Quadrotor-v0", shield=..., shield_kwargs=...)`` in the
   paper configuration (fastslam: 10 particles, 1 m cells, ``paper-sim`` sensors), flying random
   commands held for ``--hold`` s like ``safeteleop perf env``; resets are timed too. Target: at
   least 120x real time (3x gym-pybullet-drones' unshielded VelocityAviary on the 2-core machine).
   The unshielded env is timed the same way for reference.

Process CPU time is printed beside wall time: on a shared machine the gap is time spent waiting for
a core. The exit status is 0 when both targets are met, 1 otherwise.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import json
import pstats
import time

import numpy as np

from safeteleop_gym.perf import paired

TARGET_BLOCK_US = 50.0
TARGET_RTF = 120.0


def synthetic_map(resolution: float = 1.0, half_cells: int = 8):
    """A map window like the fastslam shield's: free room, walls, pillars, unknown beyond, int8."""
    from safeteleop_gym.occupancy_grid import FREE, OCCUPIED, UNKNOWN, OccupancyGrid

    n = 2 * half_cells + 1
    data = np.full((n, n, n), UNKNOWN, dtype=np.int8)
    c = half_cells
    data[c - 6 : c + 7, c - 5 : c + 6, c - 1 : c + 3] = FREE
    data[c - 6, c - 5 : c + 6, c - 1 : c + 3] = OCCUPIED
    data[c + 6, c - 5 : c + 6, c - 1 : c + 3] = OCCUPIED
    data[c - 6 : c + 7, c + 5, c - 1 : c + 3] = OCCUPIED
    data[c + 2, c - 2, c - 1 : c + 3] = OCCUPIED
    data[c - 3, c + 1, c - 1 : c + 3] = OCCUPIED
    data[:, :, c - 2] = OCCUPIED  # the floor
    origin = np.array([-c - 0.5, -c - 0.5, -c + 0.5]) * resolution + np.array([0.0, 0.0, 1.0])
    return OccupancyGrid(data, origin, resolution)


def measure_block(iterations: int = 20000, seed: int = 0) -> dict:
    """Time :meth:`DecisionBlock.decide` on :func:`synthetic_map`; returns figures in us."""
    from safeteleop_gym.sensors.presets import load_sensors
    from shields.decision import DecisionBlock

    layout, _ = load_sensors("paper-sim")
    block = DecisionBlock(layout)
    grid = synthetic_map()
    rng = np.random.default_rng(seed)
    n = min(iterations, 4096)
    pos = np.column_stack([rng.uniform(-4, 4, n), rng.uniform(-3, 3, n), rng.uniform(1.2, 1.8, n)])
    vel = rng.uniform(-4, 4, (n, 3)) * np.array([1.0, 1.0, 0.3])
    act = rng.uniform(-1, 1, (n, 4))
    yaw = rng.uniform(-np.pi, np.pi, n)
    for i in range(min(n, 500)):  # warm-up: numba dispatch, caches
        block.decide(grid, pos[i], vel[i], yaw[i], act[i])
    times = np.empty(iterations)
    clock = time.perf_counter
    c0 = time.process_time()
    for i in range(iterations):
        j = i % n
        t0 = clock()
        block.decide(grid, pos[j], vel[j], yaw[j], act[j])
        times[i] = clock() - t0
    cpu = time.process_time() - c0
    us = times * 1e6
    return {
        "iterations": iterations,
        "mean_us": float(us.mean()),
        "median_us": float(np.median(us)),
        "p99_us": float(np.percentile(us, 99)),
        "cpu_us_per_call": 1e6 * cpu / iterations,
    }


def _warmed_env(shield: str | None, world: str, seed: int, warmup: int, hold: float):
    """The env both measurements fly: made, flown ``warmup`` untimed steps, and reset.

    Returns ``(env, rng, hold_steps)``: the command generator continues from the warm-up, and a
    random command is held ``hold`` s. A FastSLAM-based shield is seeded with ``seed`` as well.
    """
    import gymnasium as gym

    import safeteleop_gym
    from safeteleop_gym.perf.env import fly

    kwargs = {"seed": seed} if shield in ("fastslam", "fastslam-guard") else None
    env = gym.make(
        safeteleop_gym.ENV_ID,
        world=world,
        sensors="paper-sim",
        task="goal",
        shield=shield,
        shield_kwargs=kwargs,
    )
    try:
        rng = np.random.default_rng(seed)
        hold_steps = max(1, round(hold / env.unwrapped.dt))
        env.reset(seed=seed)
        fly(env, warmup, hold_steps, rng)
        env.reset()
    except BaseException:
        env.close()
        raise
    return env, rng, hold_steps


def measure_env(
    shield: str | None = "fastslam",
    world: str = "room",
    steps: int = 4000,
    warmup: int = 200,
    hold: float = 1.0,
    seed: int = 0,
) -> dict:
    """Real-time factor of the env with ``shield`` (None: unshielded) under held random commands."""
    from safeteleop_gym.perf.env import fly

    env, rng, hold_steps = _warmed_env(shield, world, seed, warmup, hold)
    try:
        t0, c0 = time.perf_counter(), time.process_time()
        episodes, sim_time = fly(env, steps, hold_steps, rng)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    finally:
        env.close()
    return {
        "shield": shield or "none",
        "world": world,
        "steps": steps,
        "episodes": episodes,
        "sim_s": sim_time,
        "wall_s": wall,
        "cpu_s": cpu,
        "us_per_step": 1e6 * wall / steps,
        "rtf": sim_time / wall,
        "rtf_cpu": sim_time / cpu if cpu > 0 else float("inf"),
    }


def step_ratios(rounds: list[dict]) -> dict:
    """Per shield, its step's CPU time over the unshielded step's, paired by round
    (:func:`safeteleop_gym.perf.paired.paired_ratios`), with the median real-time factors.

    ``rounds``: one dict per round, shield name (``"none"`` for the bare env) -> a
    :func:`measure_env` result.
    """
    rtf = [{name: m["rtf_cpu"] for name, m in r.items()} for r in rounds]
    out = paired.paired_ratios(rtf, "none", inverse=True)
    for name, q in out.items():
        q["rtf_cpu_median"] = float(np.median([r[name] for r in rtf]))
        q["bare_rtf_cpu_median"] = float(np.median([r["none"] for r in rtf]))
    return out


# (label, file suffix, function): the parts of a shielded step, matched in the profile.
PROFILE_PARTS = (
    ("ShieldWrapper.step (the whole shielded step)", "shields/wrapper.py", "step"),
    ("  QuadrotorEnv.step (the env)", "safeteleop_gym/envs/quadrotor.py", "step"),
    ("  Shield.step", None, "step"),
    ("    FloorEchoFilter", "shields/fastslam/floor_echo.py", "__call__"),
    ("    VelocityEstimator.update", "shields/velocity_estimate.py", "update"),
    ("    FastSLAM.update", "shields/fastslam/filter.py", "update"),
    ("      EchoHistory.update", "shields/fastslam/echo_history.py", "update"),
    ("      filter_step (numba kernel)", "shields/fastslam/_kernels.py", "filter_step"),
    ("    FastSLAM.mean_velocity", "shields/fastslam/filter.py", "mean_velocity"),
    ("    FastSLAM.map_classes", "shields/fastslam/filter.py", "map_classes"),
    ("      gather_classes (numba kernel)", "shields/fastslam/_kernels.py", "gather_classes"),
    ("    ObstacleMemory.carve", "shields/obstacle_memory.py", "carve"),
    ("    ObstacleMemory.apply", "shields/obstacle_memory.py", "apply"),
    ("    VerticalGovernor.observe", "shields/decision/vertical.py", "observe"),
    ("    EchoArcs: no echo left unexplained", "shields/fastslam_guard.py", "_explain"),
    ("      rule_out (numba kernel)", "shields/_echo_arcs_kernels.py", "rule_out"),
    ("      lost_echoes (numba kernel)", "shields/_echo_arcs_kernels.py", "lost_echoes"),
    ("    after the update, one kernel call (window, block)", "shields/fastslam_shield.py", "_kernel_step"),
    ("      window_and_decide (numba kernel)", "shields/_fastslam_kernels.py", "window_and_decide"),
    ("    DecisionBlock.decide", "shields/decision/block.py", "decide"),
    ("      volume checks (numba kernel)", "shields/decision/_kernels.py", "sweep"),
    ("      hull volume checks (numba kernel)", "shields/decision/_kernels.py", "sweep_hull"),
    ("      finish (the Decision)", "shields/decision/block.py", "finish"),
    ("  Decision.as_info", "shields/base.py", "as_info"),
)


def profile_env(
    shield: str | None = "fastslam", world: str = "room", steps: int = 2000, seed: int = 0
) -> dict:
    """Where a shielded step's time goes: ``cProfile`` over ``steps`` steps after a warm-up.

    Returns ``parts`` (label -> microseconds per step, cumulative, of :data:`PROFILE_PARTS`) and
    ``text``, the 30 functions with the most time of their own. cProfile charges roughly half a
    microsecond to every Python call it sees, so Python-heavy parts read high against kernels.
    """
    from safeteleop_gym.perf.env import fly

    env, rng, hold_steps = _warmed_env(shield, world, seed, warmup=300, hold=1.0)
    try:
        shield_file = _shield_module_file(env)
        profiler = cProfile.Profile()
        profiler.enable()
        fly(env, steps, hold_steps, rng)
        profiler.disable()
    finally:
        env.close()
    stats = pstats.Stats(profiler)
    parts = {}
    for label, suffix, function in PROFILE_PARTS:
        suffix = shield_file if suffix is None else suffix
        cumulative = sum(
            v[3] for (file, _, name), v in stats.stats.items() if name == function and file.endswith(suffix)
        )
        if cumulative > 0:
            parts[label] = 1e6 * cumulative / steps
    text = io.StringIO()
    pstats.Stats(profiler, stream=text).sort_stats("tottime").print_stats(30)
    return {"shield": shield or "none", "steps": steps, "parts": parts, "text": text.getvalue()}


def _shield_module_file(env) -> str:
    import inspect

    wrapper = env
    while wrapper is not None and not hasattr(wrapper, "shield"):
        wrapper = getattr(wrapper, "env", None)
    if wrapper is None:
        return "<no shield>"
    return inspect.getsourcefile(type(wrapper.shield)) or "<unknown>"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--iterations", type=int, default=20000, help="decision-block calls timed (default 20000)"
    )
    parser.add_argument("--steps", type=int, default=4000, help="env steps timed per shield (default 4000)")
    parser.add_argument("--warmup", type=int, default=200, help="untimed env steps first (default 200)")
    parser.add_argument("--world", default="room", help="world preset (default room)")
    parser.add_argument(
        "--shields", default="fastslam", help="comma-separated shields to time (default fastslam)"
    )
    parser.add_argument(
        "--hold", type=float, default=1.0, help="seconds each random command is held (default 1)"
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the env, the shield and the commands")
    parser.add_argument(
        "--rounds",
        type=int,
        default=1,
        help="measure the unshielded env and each shield this many times, interleaved, and print "
        "each shield's step time over the bare step's, by CPU, paired by round (default 1)",
    )
    parser.add_argument("--json", default=None, help="also write the figures to this JSON file")
    parser.add_argument(
        "--profile",
        action="store_true",
        help="also profile the shielded step (cProfile): its parts and the costliest functions",
    )


def run(args: argparse.Namespace) -> int:
    if args.iterations <= 0 or args.steps <= 0 or args.warmup < 0 or args.hold < 0 or args.rounds <= 0:
        print(
            "perf shield: --iterations, --steps and --rounds must be positive, "
            "--warmup and --hold non-negative"
        )
        return 2
    block = measure_block(args.iterations, args.seed)
    print(
        f"decision block: mean {block['mean_us']:.1f} us, median {block['median_us']:.1f} us, "
        f"p99 {block['p99_us']:.1f} us per step over {block['iterations']} calls "
        f"(target <= {TARGET_BLOCK_US:.0f} us)"
    )
    results = {"block": block, "env": []}
    ok = block["median_us"] <= TARGET_BLOCK_US
    names = [s.strip() for s in args.shields.split(",") if s.strip()]
    rounds = []
    for i in range(args.rounds):
        this_round = {}
        for shield in [None] + names:
            r = measure_env(shield, args.world, args.steps, args.warmup, args.hold, args.seed)
            r["round"] = i
            results["env"].append(r)
            this_round[r["shield"]] = r
            target = f" (target >= {TARGET_RTF:.0f}x)" if shield == "fastslam" else ""
            prefix = f"round {i + 1} " if args.rounds > 1 else ""
            print(
                f"{prefix}env {args.world} shield={r['shield']:<8} {r['rtf']:7.1f}x real time{target}, "
                f"{r['us_per_step']:.0f} us/step wall, {r['rtf_cpu']:.1f}x by CPU time, "
                f"{r['episodes']} episodes ended"
            )
            if shield == "fastslam":
                ok = ok and r["rtf"] >= TARGET_RTF
        rounds.append(this_round)
    if names:
        results["step_ratio"] = step_ratios(rounds)
        print("shielded step over the bare step, by CPU time, paired by round: median (range)")
        for name, q in results["step_ratio"].items():
            print(
                f"  {name:<16} {q['median']:.2f}x ({q['min']:.2f}-{q['max']:.2f}) over {q['rounds']} "
                f"round(s); {q['rtf_cpu_median']:.1f}x real time by CPU "
                f"(bare {q['bare_rtf_cpu_median']:.1f}x)"
            )
    if args.profile:
        for shield in names:
            prof = profile_env(shield, args.world, min(args.steps, 2000), args.seed)
            results.setdefault("profile", {})[prof["shield"]] = prof["parts"]
            print(f"profile of the shield={prof['shield']} step, us per step (cProfile, cumulative):")
            for label, us in prof["parts"].items():
                print(f"  {label:<48} {us:8.1f}")
            print(prof["text"])
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=2)
    return 0 if ok else 1
