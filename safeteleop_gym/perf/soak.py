"""``safeteleop perf soak``: one simulated hour of shielded flight, memory and step time sampled.

One ``SafeTeleop/Quadrotor-v0`` with the ``fastslam`` shield (by default; ``--shield``), flown by
the ``random`` pilot (smooth wandering commands) in ``room`` with ``task="free"`` and no time limit
short of the soak itself, so the whole hour is one episode with one growing map unless the vehicle
crashes or leaves the volume (then the env is reset with the next seed; resets are counted).
``--faults`` adds a fault profile; ``--sensors`` picks the sensor suite (``paper-sim`` by default;
``multiranger`` carries an optical-flow velocity, noise 0.05 m/s).

Every simulated minute (``--sample-every``) it records:

* ``rss_mb`` — the process's resident set size, from ``/proc/self/status`` (``VmRSS``; no
  psutil); ``ru_maxrss`` where ``/proc`` is missing;
* ``step_ms_mean``, ``step_ms_p50``, ``step_ms_p99``, ``step_ms_max`` — wall-clock time of
  ``env.step`` over the minute (``perf_counter``), and ``cpu_ms_mean``, the process CPU time per
  step (on a shared machine the wall time includes waiting for a core);
* ``map_mb``, ``tiles`` — what the FastSLAM maps hold (tile tables and pool) and the tiles in use;
* ``py_objects`` — objects the garbage collector tracks (a Python-level leak shows here first);
* ``collisions`` (contacts begun, cumulative), ``collision_steps`` (steps in contact,
  cumulative) and ``drift_m``, the horizontal distance between the shield's position estimate
  (its map frame: the start pose) and the true displacement since the start: what an hour of
  dead-reckoning-free SLAM does to the shield's sense of where the walls are; and, for a shield
  that keeps one (``fastslam-guard``), ``dead_reckoning_drift_m``: the same for the noise-free
  integration of the velocity estimate it feeds FastSLAM (the yardstick SLAM must beat).

The series is printed as it grows and saved to ``--out`` (``soak.json``: the settings, the series
and the verdict; ``soak.csv``; ``soak.png`` unless ``--no-plot``). The verdict compares the last
ten minutes with minutes 5-15 (after the map of the room has filled in): memory *flat* if RSS grew
by less than ``--rss-tolerance-mb`` (default 20 MB), step time *flat* if the mean step time grew by
less than ``--time-tolerance`` (default 25 %) in CPU time. ``docs/performance.md`` (Soak) records
the figures.
"""

from __future__ import annotations

import argparse
import csv
import gc
import json
import math
import resource
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

SERIES_FIELDS = (
    "minute",
    "sim_time_s",
    "steps",
    "resets",
    "collisions",
    "collision_steps",
    "drift_m",
    "dead_reckoning_drift_m",
    "rss_mb",
    "step_ms_mean",
    "step_ms_p50",
    "step_ms_p99",
    "step_ms_max",
    "cpu_ms_mean",
    "map_mb",
    "tiles",
    "py_objects",
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The flags of ``safeteleop perf soak``."""
    parser.description = __doc__.split("\n\n")[0]
    parser.add_argument("--hours", type=float, default=1.0, help="simulated hours (default 1)")
    parser.add_argument(
        "--sample-every",
        type=float,
        default=60.0,
        metavar="S",
        help="simulated seconds between samples (default 60)",
    )
    parser.add_argument("--world", default="room", help="world preset or file (default room)")
    parser.add_argument("--shield", default="fastslam", help="shield (default fastslam)")
    parser.add_argument("--pilot", default="random", help="pilot (default random)")
    parser.add_argument("--faults", default=None, help="fault profile (default none)")
    parser.add_argument(
        "--sensors",
        default="paper-sim",
        help="sensor suite, a registered preset: paper-sim, paper-real, multiranger (default paper-sim)",
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the env and pilot (default 0)")
    parser.add_argument(
        "--out", default="runs/soak", metavar="DIR", help="output directory (default runs/soak)"
    )
    parser.add_argument(
        "--rss-tolerance-mb",
        type=float,
        default=20.0,
        help="largest RSS growth still called flat, MB (default 20)",
    )
    parser.add_argument(
        "--time-tolerance",
        type=float,
        default=0.25,
        help="largest relative step-time growth still called flat (default 0.25)",
    )
    parser.add_argument("--no-plot", action="store_true", help="write no soak.png")


def rss_mb() -> float:
    """Resident set size of this process, MB (``/proc/self/status``; peak RSS where it is missing)."""
    try:
        with open("/proc/self/status", encoding="ascii") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024.0  # kB
    except OSError:
        pass
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / (1024.0 * 1024.0) if sys.platform == "darwin" else peak / 1024.0


def _find_shield(env) -> Any:
    e = env
    while e is not None:
        shield = e.__dict__.get("shield") if hasattr(e, "__dict__") else None
        if shield is not None:
            return shield
        e = getattr(e, "env", None)
    return None


def _find_slam(env) -> Any:
    return getattr(_find_shield(env), "slam", None)


def _yardstick_drift(env, true_displacement: np.ndarray) -> float:
    """Horizontal error of the shield's noise-free dead reckoning (``dead_reckoning``), m; NaN if none."""
    dr = getattr(_find_shield(env), "dead_reckoning", None)
    if dr is None:
        return math.nan
    return float(np.linalg.norm(np.asarray(dr, dtype=np.float64)[:2] - true_displacement[:2]))


def _map_stats(slam) -> tuple[float, int]:
    if slam is None:
        return math.nan, -1
    maps = getattr(slam, "maps", None)
    tiles = int(getattr(maps, "tiles_in_use", -1)) if maps is not None else -1
    return slam.memory_bytes() / 1e6, tiles


def _verdict(series: list[dict], rss_tol: float, time_tol: float) -> dict[str, Any]:
    """Compare the last ten samples with samples 5-15 (the map of a room fills in the first minutes)."""
    if len(series) < 20:
        return {"flat_memory": None, "flat_time": None, "note": "fewer than 20 samples: no verdict"}
    early = series[4:15]
    late = series[-10:]

    def mean(rows, key):
        return float(np.mean([r[key] for r in rows]))

    rss_growth = mean(late, "rss_mb") - mean(early, "rss_mb")
    cpu_growth = mean(late, "cpu_ms_mean") / mean(early, "cpu_ms_mean") - 1.0
    wall_growth = mean(late, "step_ms_mean") / mean(early, "step_ms_mean") - 1.0
    minutes = np.array([r["minute"] for r in series[4:]], dtype=float)
    slope = float(np.polyfit(minutes, [r["rss_mb"] for r in series[4:]], 1)[0]) * 60.0
    return {
        "rss_growth_mb": rss_growth,
        "rss_slope_mb_per_hour": slope,
        "cpu_step_growth": cpu_growth,
        "wall_step_growth": wall_growth,
        "flat_memory": bool(rss_growth < rss_tol),
        "flat_time": bool(cpu_growth < time_tol),
    }


def soak(args: argparse.Namespace, echo=print) -> dict[str, Any]:
    """Fly the soak and return ``{"settings", "series", "verdict", ...}`` (see the module docstring)."""
    import gymnasium as gym

    import agents
    import safeteleop_gym  # noqa: F401  (registers the env)

    duration = args.hours * 3600.0
    env = gym.make(
        "SafeTeleop/Quadrotor-v0",
        world=args.world,
        task="free",
        shield=args.shield,
        faults=args.faults,
        sensors=args.sensors,
        time_limit=duration + 1.0,
    )
    dt = float(env.unwrapped.dt)
    per_sample = max(1, round(args.sample_every / dt))
    total = max(1, round(duration / dt))
    pilot = agents.make_pilot(args.pilot)
    seed = args.seed
    obs, info = env.reset(seed=seed)
    pilot.reset(seed=seed)
    slam = _find_slam(env)
    series: list[dict] = []
    resets = collisions = collision_steps = 0
    in_contact = False
    start = np.array(info["position"], dtype=np.float64)
    step_s = np.empty(per_sample)
    t_start = time.perf_counter()
    gc.collect()
    echo(
        f"soak: {args.hours:g} h simulated ({total} steps of {dt:g} s), shield {args.shield}, "
        f"pilot {args.pilot}, world {args.world}, sensors {args.sensors}, faults {args.faults or 'none'}; "
        f"a sample every {per_sample * dt:g} s simulated"
    )
    echo(
        f"{'min':>6} {'RSS MB':>8} {'step ms':>8} {'p99 ms':>7} {'cpu ms':>7} {'map MB':>7} {'tiles':>6} "
        f"{'objects':>8} {'resets':>6} {'contacts':>8} {'drift m':>7} {'DR m':>7}"
    )
    step = 0
    try:
        while step < total:
            n = min(per_sample, total - step)
            cpu0 = time.process_time()
            for i in range(n):
                action = pilot.act(obs, info)
                t0 = time.perf_counter()
                obs, _, terminated, truncated, info = env.step(action)
                step_s[i] = time.perf_counter() - t0
                contact = bool(info["collision"])
                collision_steps += contact
                collisions += contact and not in_contact
                in_contact = contact
                if terminated or truncated:
                    resets += 1
                    seed += 1
                    obs, info = env.reset(seed=seed)
                    pilot.reset(seed=seed)
                    slam = _find_slam(env)
                    start = np.array(info["position"], dtype=np.float64)
                    in_contact = False
            cpu = time.process_time() - cpu0
            step += n
            ms = step_s[:n] * 1e3
            map_mb, tiles = _map_stats(slam)
            shield_info = info.get("shield") or {}
            estimate = np.asarray(shield_info.get("position", [math.nan] * 3), dtype=np.float64)
            drift = float(np.linalg.norm(estimate[:2] - (info["position"][:2] - start[:2])))
            yardstick = _yardstick_drift(env, info["position"] - start)
            row = {
                "minute": round(step * dt / 60.0, 6),
                "sim_time_s": round(step * dt, 6),
                "steps": step,
                "resets": resets,
                "collisions": collisions,
                "collision_steps": collision_steps,
                "drift_m": drift if math.isfinite(drift) else None,
                "dead_reckoning_drift_m": yardstick if math.isfinite(yardstick) else None,
                "rss_mb": rss_mb(),
                "step_ms_mean": float(ms.mean()),
                "step_ms_p50": float(np.percentile(ms, 50)),
                "step_ms_p99": float(np.percentile(ms, 99)),
                "step_ms_max": float(ms.max()),
                "cpu_ms_mean": cpu * 1e3 / n,  # includes the pilot: the whole loop's CPU per step
                "map_mb": map_mb,
                "tiles": tiles,
                "py_objects": len(gc.get_objects()),
            }
            series.append(row)
            echo(
                f"{row['minute']:6.1f} {row['rss_mb']:8.1f} {row['step_ms_mean']:8.3f} "
                f"{row['step_ms_p99']:7.2f} {row['cpu_ms_mean']:7.3f} {row['map_mb']:7.2f} "
                f"{row['tiles']:6d} {row['py_objects']:8d} {resets:6d} {collisions:8d} "
                f"{drift:7.2f} {yardstick:7.2f}"
            )
    finally:
        env.close()
    wall = time.perf_counter() - t_start
    keys = ("hours", "sample_every", "world", "shield", "pilot", "faults", "sensors", "seed")
    settings = {k: getattr(args, k) for k in keys}
    return {
        "settings": settings,
        "dt": dt,
        "wall_time_s": wall,
        "real_time_factor": step * dt / wall,
        "series": series,
        "verdict": _verdict(series, args.rss_tolerance_mb, args.time_tolerance),
    }


def _plot(result: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s = result["series"]
    minutes = [r["minute"] for r in s]
    fig, ax = plt.subplots(1, 2, figsize=(10, 3.6))
    ax[0].plot(minutes, [r["rss_mb"] for r in s], label="RSS")
    ax[0].set(xlabel="simulated minutes", ylabel="MB", title="memory", ylim=(0, None))
    ax[0].legend()
    ax[1].plot(minutes, [r["step_ms_mean"] for r in s], label="wall, mean")
    ax[1].plot(minutes, [r["cpu_ms_mean"] for r in s], label="CPU, mean")
    ax[1].plot(minutes, [r["step_ms_p99"] for r in s], label="wall, p99", alpha=0.6)
    ax[1].set(xlabel="simulated minutes", ylabel="ms per step", title="step time", ylim=(0, None))
    ax[1].legend()
    st = result["settings"]
    fig.suptitle(
        f"soak: {st['hours']:g} h simulated, {st['shield']} shield, {st['pilot']} pilot, {st['world']}, "
        f"{st.get('sensors', 'paper-sim')}"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write(result: dict[str, Any], out: Path, plot: bool = True) -> list[Path]:
    """Save ``soak.json``, ``soak.csv`` and (with ``plot``) ``soak.png`` into ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / "soak.json", out / "soak.csv"]
    paths[0].write_text(json.dumps(result, indent=1) + "\n", encoding="utf-8")
    with paths[1].open("w", newline="", encoding="utf-8") as f:
        w = csv.DictWriter(f, fieldnames=SERIES_FIELDS)
        w.writeheader()
        w.writerows(result["series"])
    if plot and result["series"]:
        _plot(result, out / "soak.png")
        paths.append(out / "soak.png")
    return paths


def run(args: argparse.Namespace) -> int:
    """Run ``safeteleop perf soak``; 0 when memory and step time stay flat (or too short to judge)."""
    if not (args.hours > 0 and args.sample_every > 0 and math.isfinite(args.hours)):
        print("perf soak: --hours and --sample-every must be positive", file=sys.stderr)
        return 2
    result = soak(args)
    paths = write(result, Path(args.out), plot=not args.no_plot)
    v = result["verdict"]
    last = result["series"][-1]
    print(
        f"{last['steps']} steps in {result['wall_time_s']:.0f} s wall "
        f"(real-time factor {result['real_time_factor']:.0f}x); {last['resets']} resets, "
        f"{last['collisions']} contacts ({last['collision_steps']} steps in contact)"
    )
    if v.get("flat_memory") is None:
        print(f"verdict: {v['note']}")
    else:
        print(
            f"memory: RSS {v['rss_growth_mb']:+.1f} MB from minutes 5-15 to the last 10 "
            f"({v['rss_slope_mb_per_hour']:+.1f} MB/h fitted): {'flat' if v['flat_memory'] else 'GROWING'}"
        )
        print(
            f"step time: CPU {v['cpu_step_growth']:+.1%}, wall {v['wall_step_growth']:+.1%} over the same "
            f"span: {'flat' if v['flat_time'] else 'GROWING'}"
        )
    print("wrote " + ", ".join(map(str, paths)))
    return 0 if v.get("flat_memory") is not False and v.get("flat_time") is not False else 1
