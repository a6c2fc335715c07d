"""``safeteleop perf vec``: env-steps per second of one env and of vectorised envs, by workers.

The paths RL users and sweeps take: one ``SafeTeleop/Quadrotor-v0`` stepped in a loop (``single``),
``N`` of them in ``N`` processes that never exchange a message (``apart``: what the cores give, the
ceiling of any vector env, which steps its sub-envs in lockstep),
``gymnasium.make_vec`` with its default, the package's shared-memory ``QuadrotorVectorEnv``
(``native``; ``native-nospin`` with ``spin=0``, processes that block at once when they wait;
``native-sync`` with ``workers=1``, every sub-env in the calling process), and with
``vectorization_mode="sync"`` and ``"async"``, with ``N`` sub-envs;
Stable-Baselines3's ``SubprocVecEnv`` (``subproc``) and ``SB3VecEnv`` over the native vector env
(``sb3``), each with and without a shield, in ``room``
under random commands held for ``--hold`` s like ``safeteleop perf env``. Every sub-env draws its
own commands; episodes that end are reset (by the vector env's autoreset), inside the timing.

A figure is env-steps per wall-clock second: vector steps times ``N`` over the elapsed time. Wall
time is the honest measure here, since the question is whether ``N`` processes use ``N`` cores; so
the load average is printed beside the table, and ``--repeats`` runs every configuration again in
turn (interleaved), reporting the median and the range. The ratios are to the single env of the
same shield, from the same rounds.

Targets (``docs/performance.md``): 2 workers on 2 cores at least 1.6x the single env, one
process (sync) at least 0.95x, with and without the shield.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from collections.abc import Callable

import numpy as np

MODES = ("single", "apart", "native", "native-nospin", "native-sync", "sync", "async", "subproc", "sb3")
TARGET_ASYNC = 1.6
TARGET_SYNC = 0.95


def _env_kwargs(world: str, shield: str | None, seed: int) -> dict:
    kwargs = {"world": world, "sensors": "paper-sim", "task": "goal", "shield": shield}
    if shield == "fastslam":
        kwargs["shield_kwargs"] = {"seed": seed}
    return kwargs


class _HeldActions:
    """Random commands for ``n`` envs, each redrawn every ``hold_steps`` steps (one stream per env)."""

    def __init__(self, n: int, hold_steps: int, seed: int) -> None:
        self.rngs = [np.random.default_rng([seed, i]) for i in range(n)]
        self.hold_steps = hold_steps
        self.actions = np.zeros((n, 4), dtype=np.float32)
        self.count = 0

    def next(self) -> np.ndarray:
        if self.count % self.hold_steps == 0:
            for i, rng in enumerate(self.rngs):
                self.actions[i] = rng.uniform(-1.0, 1.0, 4)
        self.count += 1
        return self.actions


def _cpu_seconds(pids: list[int]) -> float:
    """User + system CPU time of processes ``pids`` so far, s (``/proc/<pid>/stat``; 0 elsewhere)."""
    total = 0
    for pid in pids:
        try:
            with open(f"/proc/{pid}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
        except OSError:
            continue
        total += int(fields[11]) + int(fields[12])  # utime, stime (fields 14, 15 of stat)
    return total / os.sysconf("SC_CLK_TCK")


def _time_loop(step: Callable[[], None], steps: int, warmup: int, pids: list[int]) -> tuple[float, ...]:
    for _ in range(warmup):
        step()
    t0, c0, w0 = time.perf_counter(), time.process_time(), _cpu_seconds(pids)
    for _ in range(steps):
        step()
    return time.perf_counter() - t0, time.process_time() - c0, _cpu_seconds(pids) - w0


def measure(
    mode: str,
    workers: int = 2,
    shield: str | None = None,
    world: str = "room",
    steps: int = 2000,
    warmup: int = 200,
    hold: float = 1.0,
    seed: int = 0,
) -> dict:
    """Env-steps per second of one configuration.

    Parameters
    ----------
    mode : {"single", "apart", "native", "native-nospin", "native-sync", "sync", "async", "subproc", "sb3"}
        One env; ``workers`` single envs in as many processes, timed together (``apart``);
        ``gymnasium.make_vec`` with its default (the package's ``QuadrotorVectorEnv``,
        one process per core; ``native-nospin``: ``spin=0``; ``native-sync``: ``workers=1``) or
        with that vectorization mode;
        SB3's ``SubprocVecEnv``; ``SB3VecEnv`` over the native one.
    workers : int
        Sub-envs of a vector env (ignored for ``single``).
    steps, warmup : int
        Timed and untimed steps of the loop (vector steps for the vector envs).

    Returns
    -------
    dict
        ``env_steps_per_s`` (wall), ``wall_s``, ``main_cpu_s`` (the stepping process's CPU time:
        for ``async``/``subproc`` the parent's share, pipes and info merging), ``workers_cpu_s``
        (the worker processes'), ``cpu_us_per_env_step`` (all of it per env-step) and the settings.
    """
    import gymnasium as gym

    import safeteleop_gym

    if mode not in MODES:
        raise ValueError(f"mode: expected one of {', '.join(MODES)}, got {mode!r}")
    kwargs = _env_kwargs(world, shield, seed)
    dt = 0.05
    hold_steps = max(1, round(hold / dt))
    n = 1 if mode == "single" else int(workers)
    if mode == "apart":
        return _apart(n, shield, world, steps, warmup, hold, seed)
    actions = _HeldActions(n, hold_steps, seed)
    if mode == "single":
        env, step = _single(kwargs, hold_steps, seed)

    elif mode == "sb3":
        from safeteleop_gym.envs.sb3_vec import SB3VecEnv

        env = SB3VecEnv(gym.make_vec(safeteleop_gym.ENV_ID, num_envs=n, **kwargs))
        env.seed(seed)
        env.reset()

        def step() -> None:
            env.step(actions.next())

    elif mode == "subproc":
        from stable_baselines3.common.vec_env import SubprocVecEnv

        # The id's module prefix imports the package in workers that start fresh (forkserver).
        env_id = f"safeteleop_gym:{safeteleop_gym.ENV_ID}"
        env = SubprocVecEnv([_EnvFactory(env_id, kwargs) for _ in range(n)])
        env.seed(seed)
        env.reset()

        def step() -> None:
            env.step(actions.next())

    elif mode.startswith("native"):
        # The id's vector entry point (QuadrotorVectorEnv), make_vec's default; "native-sync"
        # steps every sub-env in this process (workers=1), "native-nospin" never polls (spin=0).
        options = {"native-sync": {"workers": 1}, "native-nospin": {"spin": 0.0}}.get(mode, {})
        env = gym.make_vec(safeteleop_gym.ENV_ID, num_envs=n, **options, **kwargs)
        env.reset(seed=seed)

        def step() -> None:
            env.step(actions.next())

    else:
        env = gym.make_vec(safeteleop_gym.ENV_ID, num_envs=n, vectorization_mode=mode, **kwargs)
        env.reset(seed=seed)

        def step() -> None:
            env.step(actions.next())

    processes = env.venv.unwrapped.processes if mode == "sb3" else getattr(env, "processes", [])
    workers_pids = [p.pid for p in processes]
    try:
        wall, cpu, workers_cpu = _time_loop(step, steps, warmup, workers_pids)
    finally:
        env.close()
    return {
        "mode": mode,
        "workers": n,
        "shield": shield or "none",
        "world": world,
        "steps": steps * n,
        "wall_s": wall,
        "main_cpu_s": cpu,
        "workers_cpu_s": workers_cpu,
        "env_steps_per_s": steps * n / wall,
        "cpu_us_per_env_step": 1e6 * (cpu + workers_cpu) / (steps * n),
    }


def _single(kwargs: dict, hold_steps: int, seed: int):
    """One env and its ``step()`` under held random commands (episodes that end are reset)."""
    import gymnasium as gym

    import safeteleop_gym

    env = gym.make(safeteleop_gym.ENV_ID, **kwargs)
    env.reset(seed=seed)
    actions = _HeldActions(1, hold_steps, seed)

    def step() -> None:
        _, _, terminated, truncated, _ = env.step(actions.next()[0])
        if terminated or truncated:
            env.reset()

    return env, step


def _apart_process(kwargs: dict, hold_steps: int, seed: int, steps: int, warmup: int, start, out) -> None:
    env, step = _single(kwargs, hold_steps, seed)
    try:
        for _ in range(warmup):
            step()
        start.wait()  # every process times the same stretch of the machine's time
        wall, cpu, _ = _time_loop(step, steps, 0, [])
        out.put((wall, cpu))
    finally:
        env.close()


def _apart(n: int, shield: str | None, world: str, steps: int, warmup: int, hold: float, seed: int) -> dict:
    """``n`` single envs (seeds ``seed + i``) in ``n`` processes timed from one start to the last's end."""
    import multiprocessing

    ctx = multiprocessing.get_context()
    start, out = ctx.Barrier(n), ctx.Queue()
    hold_steps = max(1, round(hold / 0.05))
    processes = [
        ctx.Process(
            target=_apart_process,
            args=(_env_kwargs(world, shield, seed + i), hold_steps, seed + i, steps, warmup, start, out),
        )
        for i in range(n)
    ]
    for p in processes:
        p.start()
    try:
        results = [out.get(timeout=600) for _ in processes]
    finally:
        for p in processes:
            p.join(timeout=10)
    wall = max(w for w, _ in results)  # from the common start until the last one is done
    return {
        "mode": "apart",
        "workers": n,
        "shield": shield or "none",
        "world": world,
        "steps": steps * n,
        "wall_s": wall,
        "main_cpu_s": 0.0,
        "workers_cpu_s": sum(c for _, c in results),
        "env_steps_per_s": steps * n / wall,
        "cpu_us_per_env_step": 1e6 * sum(c for _, c in results) / (steps * n),
    }


class _EnvFactory:
    """A picklable ``() -> env`` for ``SubprocVecEnv`` (a lambda would need cloudpickle's help)."""

    def __init__(self, env_id: str, kwargs: dict) -> None:
        self.env_id = env_id
        self.kwargs = kwargs

    def __call__(self):
        import gymnasium as gym

        return gym.make(self.env_id, **self.kwargs)


def message_costs(shield: str | None = None, world: str = "room", steps: int = 300, seed: int = 0) -> dict:
    """Per-step CPU cost of what crosses between processes, on ``steps`` recorded steps, us.

    ``dumps`` / ``loads``: pickling one step's ``(obs, reward, terminated, truncated, info)`` as
    Gymnasium's async worker and SB3's ``SubprocVecEnv`` send it; ``merge``: Gymnasium's
    ``VectorEnv._add_info`` of two sub-envs' infos; ``write``: one row of the native env's
    :class:`~safeteleop_gym.envs.step_record.StepRecord`; ``gather``: its info of two sub-envs.
    """
    import pickle

    import gymnasium as gym

    import safeteleop_gym
    from safeteleop_gym.envs.step_record import StepRecord

    env = gym.make(safeteleop_gym.ENV_ID, **_env_kwargs(world, shield, seed))
    try:
        _, sample = env.reset(seed=seed)
        actions = _HeldActions(1, 20, seed)
        outs = []
        for _ in range(steps):
            out = env.step(actions.next()[0])
            outs.append(out)
            if out[2] or out[3]:
                env.reset()
        space = env.observation_space
    finally:
        env.close()
    blobs = [pickle.dumps(o, protocol=pickle.HIGHEST_PROTOCOL) for o in outs]
    merger = gym.vector.VectorEnv()
    merger.num_envs = 2
    record = StepRecord(space, sample)
    rows = np.zeros(2, dtype=record.dtype)

    def merge(o):
        merger._add_info(merger._add_info({}, o[4], 0), o[4], 1)

    def per_step(f, items) -> float:
        for item in items:  # warm: the timed pass runs hot, as in a process doing nothing else
            f(item)
        c0 = time.thread_time()
        for item in items:
            f(item)
        return 1e6 * (time.thread_time() - c0) / len(items)

    return {
        "shield": shield or "none",
        "dumps_us": per_step(lambda o: pickle.dumps(o, protocol=pickle.HIGHEST_PROTOCOL), outs),
        "loads_us": per_step(pickle.loads, blobs),
        "merge_us": per_step(merge, outs),
        "write_us": per_step(lambda o: record.write(rows, 0, *o), outs),
        "gather_us": per_step(lambda _: record.gather(rows.view(np.uint8).copy().view(record.dtype)), outs),
    }


def load() -> str:
    """The 1, 5 and 15 minute load averages, for the record beside a timing."""
    one, five, fifteen = os.getloadavg()
    return f"{one:.2f} {five:.2f} {fifteen:.2f}"


def run_table(
    shields: list[str | None],
    modes: list[str],
    workers: list[int],
    repeats: int,
    **kwargs,
) -> list[dict]:
    """Every (shield, mode, workers) configuration ``repeats`` times, interleaved round by round."""
    configs = [(s, "single", 1) for s in shields if "single" in modes]
    configs += [(s, m, w) for s in shields for w in workers for m in modes if m != "single"]
    results = []
    for r in range(repeats):
        for shield, mode, w in configs:
            before = os.getloadavg()[0]
            out = measure(mode, w, shield, **kwargs)
            out["round"] = r
            out["load_1min"] = (before + os.getloadavg()[0]) / 2
            results.append(out)
    return results


def summarize(results: list[dict]) -> dict[tuple[str, str, int], dict]:
    """Median and range of env-steps/s per configuration, and the ratio to the single env.

    The ratio is the median over rounds of the round's rate over the same round's single env
    (runs that carry ``round``): paired so, a machine whose speed drifts between rounds (other
    jobs, a host that throttles the VM) moves both sides of each ratio alike. Without rounds it
    is the ratio of the medians.
    """
    groups: dict[tuple[str, str, int], list[dict]] = {}
    for r in results:
        groups.setdefault((r["shield"], r["mode"], r["workers"]), []).append(r)
    table = {}
    for key, rows in groups.items():
        rates = [r["env_steps_per_s"] for r in rows]
        table[key] = {
            "median": statistics.median(rates),
            "min": min(rates),
            "max": max(rates),
            "cpu_us": statistics.median(r["cpu_us_per_env_step"] for r in rows),
        }
    singles = {
        (r["shield"], r["round"]): r["env_steps_per_s"]
        for r in results
        if r["mode"] == "single" and "round" in r
    }
    for (shield, mode, w), row in table.items():
        single = table.get((shield, "single", 1))
        paired = [
            r["env_steps_per_s"] / singles[(shield, r["round"])]
            for r in groups[(shield, mode, w)]
            if (shield, r.get("round")) in singles
        ]
        if paired:
            row["ratio"] = statistics.median(paired)
        else:
            row["ratio"] = row["median"] / single["median"] if single else float("nan")
    return table


def format_table(table: dict, workers: list[int], modes: list[str]) -> str:
    """The markdown table: a row per shield, a column per mode and worker count, ratios below."""
    columns = [("single", 1)] if "single" in modes else []
    columns += [(m, w) for w in workers for m in modes if m != "single"]
    head = ["env-steps/s"] + [m if m == "single" else f"{m} x{w}" for m, w in columns]
    lines = ["| " + " | ".join(head) + " |", "|---" + "|---:" * len(columns) + "|"]
    shields = sorted({k[0] for k in table}, key=lambda s: (s != "none", s))
    for shield in shields:
        cells, ratios, cpu = [], [], []
        for m, w in columns:
            row = table.get((shield, m, w))
            if row is None:
                cells.append("")
                ratios.append("")
                cpu.append("")
                continue
            spread = f" ({row['min']:.0f}-{row['max']:.0f})" if row["max"] > row["min"] else ""
            cells.append(f"{row['median']:.0f}{spread}")
            ratios.append(f"{row['ratio']:.2f}x")
            cpu.append(f"{row['cpu_us']:.0f}")
        lines.append(f"| {shield} | " + " | ".join(cells) + " |")
        lines.append(f"| {shield}: ratio to single | " + " | ".join(ratios) + " |")
        lines.append(f"| {shield}: CPU us per env-step, all processes | " + " | ".join(cpu) + " |")
    return "\n".join(lines)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--workers", default="2", help="comma-separated sub-env counts of the vector envs (default 2)"
    )
    parser.add_argument(
        "--shields",
        default="none,fastslam",
        help="comma-separated shields, 'none' for bare (default none,fastslam)",
    )
    parser.add_argument(
        "--modes",
        default="single,apart,native,native-nospin,native-sync,sync,async,subproc,sb3",
        help=f"comma-separated of {', '.join(MODES)}",
    )
    parser.add_argument("--steps", type=int, default=2000, help="timed (vector) steps per run (default 2000)")
    parser.add_argument("--warmup", type=int, default=200, help="untimed (vector) steps first (default 200)")
    parser.add_argument("--repeats", type=int, default=3, help="rounds, interleaved (default 3)")
    parser.add_argument("--world", default="room", help="world preset (default room)")
    parser.add_argument(
        "--hold", type=float, default=1.0, help="seconds each random command is held (default 1)"
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the envs and of the commands")
    parser.add_argument("--json", default=None, help="also write every run's figures to this JSON file")
    parser.add_argument(
        "--costs",
        action="store_true",
        help="only the per-step cost of what crosses between processes (pickles, info merges)",
    )


def _names(text: str) -> list[str]:
    return [s.strip() for s in text.split(",") if s.strip()]


def run(args: argparse.Namespace) -> int:
    modes = _names(args.modes)
    unknown = [m for m in modes if m not in MODES]
    if unknown:
        print(f"perf vec: --modes: unknown {unknown[0]!r}; expected some of {', '.join(MODES)}")
        return 2
    try:
        workers = [int(w) for w in _names(args.workers)]
    except ValueError:
        print(f"perf vec: --workers: expected comma-separated integers, got {args.workers!r}")
        return 2
    if not workers or min(workers) < 1 or args.steps <= 0 or args.warmup < 0 or args.repeats < 1:
        print("perf vec: --workers, --steps and --repeats must be positive, --warmup non-negative")
        return 2
    shields = [None if s == "none" else s for s in _names(args.shields)]
    print(f"{os.cpu_count()} cores; load average before: {load()}")
    if args.costs:
        print("us per step (thread CPU): pickle dumps / loads of a step, Gymnasium's info merge of 2,")
        print("the native env's row write and info gather of 2")
        for shield in shields:
            c = message_costs(shield, args.world, seed=args.seed)
            print(
                f"  {c['shield']:<10} dumps {c['dumps_us']:6.1f}  loads {c['loads_us']:6.1f}  "
                f"merge {c['merge_us']:6.1f}  write {c['write_us']:6.1f}  gather {c['gather_us']:6.1f}"
            )
        print(f"load average after: {load()}")
        return 0
    results = run_table(
        shields,
        modes,
        workers,
        args.repeats,
        world=args.world,
        steps=args.steps,
        warmup=args.warmup,
        hold=args.hold,
        seed=args.seed,
    )
    table = summarize(results)
    print(
        f"world {args.world}, paper-sim, random commands held {args.hold} s; "
        f"median (range) of {args.repeats} rounds; ratios: median over rounds of the round's ratio"
    )
    print(format_table(table, workers, modes))
    loads = [r["load_1min"] for r in results]
    print(f"load average (1 min) during the runs: {min(loads):.2f}-{max(loads):.2f}; after: {load()}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"runs": results, "load_after": load()}, f, indent=2)
    return 0
