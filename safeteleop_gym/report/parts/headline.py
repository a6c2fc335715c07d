"""Parts ``headline`` and ``px4-margin``: the README's benchmark, and how PX4 moved with equal margins.

``headline`` runs ``safeteleop bench`` with no matrix flags (the headline matrix, ~15 minutes on
the project's 2-core machine) into ``runs/report/headline-<source hash>``, so an interrupted report
resumes the same benchmark, and a code change starts a new one. It keeps the per-cell table, each
shield pooled over every cell, the benchmark's time (wall and CPU, with the machine's load) and its
plots (``docs/figures/bench_*.png``).

``px4-margin`` flies the headline's ``px4`` row once more with PX4's bare ``CP_DIST`` of 0.5 m
from the sensors (0.32 m of hull clearance) instead of the default equal hull margin, on the same
episodes, so the docs can say how the row moved.

``--quick`` flies a CI-sized matrix (two scripted pilots, two worlds, one seed per cell) instead.
"""

from __future__ import annotations

import argparse
import json
import shutil
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from safeteleop_gym.report.markdown import Results, format_value, share_text
from safeteleop_gym.report.part import Part, Where, register_part

ADVERSARY = "adversarial-ppo"
"""The pilot trained to beat ``fastslam``: the docs quote every shield with and without it."""
OLD_CP_DIST_M = 0.5
"""m: the px4 shield's ``CP_DIST`` before its margin was stated in hull clearance."""
QUICK_MATRIX = ["--pilots", "straight,waypoint", "--worlds", "paper-wall,room", "--episodes", "1"]
PLOTS = {
    "collision_rate.png": "bench_collision_rate.png",
    "collision_rate_by_pilot.png": "bench_collision_rate_by_pilot.png",
    "clearance.png": "bench_clearance.png",
    "trajectory.png": "bench_trajectory.png",
}


def _bench(argv: Sequence[str]) -> dict[str, list[str]]:
    """Run ``safeteleop bench ARGV``; the display order of its axes (its plan's). Raises on failure."""
    from safeteleop_gym.bench import cli

    parser = argparse.ArgumentParser(prog="safeteleop bench")
    cli.add_arguments(parser)
    args = parser.parse_args(list(argv))
    order = cli.plan(args)[3]
    code = cli.run(args)
    if code != 0:
        raise RuntimeError(f"safeteleop bench {' '.join(argv)} exited with {code}")
    return {k: list(v) for k, v in order.items()}


def _rows(out: Path) -> list[dict[str, Any]]:
    path = out / "episodes.jsonl"
    rows = [json.loads(line) for line in path.read_text(encoding="utf-8").splitlines() if line.strip()]
    return [r for r in rows if not r.get("error")]


def _timing(out: Path, rows: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """The benchmark's time: wall time from its log of invocations (``runs.jsonl``), summed, and
    the episodes' CPU time where the rows record it (None otherwise)."""
    lines = (out / "runs.jsonl").read_text(encoding="utf-8").splitlines()
    runs = [json.loads(line) for line in lines if line.strip()]
    cpu = [r.get("cpu_time_s") for r in rows]
    return {
        "invocations": len(runs),
        "wall_s": round(sum(r["wall_time_s"] for r in runs), 1),
        "episodes_cpu_s": round(sum(cpu), 1) if cpu and None not in cpu else None,
        "episodes_run": sum(r["episodes_run"] for r in runs),
        "runner": runs[-1]["runner"] if runs else None,
    }


def _share(rows: Sequence[Mapping[str, Any]], field: str = "collision") -> dict[str, Any]:
    from safeteleop_gym.stats import share

    return share([bool(r[field]) for r in rows])


def _mean(values: Sequence[Any]) -> float | None:
    kept = [float(v) for v in values if v is not None]
    return round(sum(kept) / len(kept), 4) if kept else None


def pooled(rows: Sequence[Mapping[str, Any]], shields: Sequence[str]) -> dict[str, Any]:
    """Per shield, over every cell: collision and goal shares (Wilson 95 %), means of the speed,
    the time to goal (successful flights) and the share of steps the shield intervened."""
    out = {}
    for name in shields:
        mine = [r for r in rows if r["shield"] == name]
        out[name] = {
            "episodes": len(mine),
            "collision": _share(mine),
            "success": _share(mine, "success"),
            "mean_speed_mean_mps": _mean([r.get("mean_speed_mps") for r in mine]),
            "time_to_goal_s": _mean([r.get("time_to_goal_s") for r in mine]),
            "intervention_rate": _mean([r.get("intervention_rate") for r in mine]),
            "cpu_time_s": _mean([r.get("cpu_time_s") for r in mine]),
        }
    return out


def pivot(rows: Sequence[Mapping[str, Any]], axis: str, order: Mapping[str, Sequence[str]]) -> dict[str, Any]:
    """``{shield: {value of axis: collision share}}`` pooled over the other axes, ``"all"`` last."""
    out: dict[str, Any] = {}
    for name in order["shield"]:
        mine = [r for r in rows if r["shield"] == name]
        out[name] = {v: _share([r for r in mine if r[axis] == v]) for v in order[axis]}
        out[name]["all"] = _share(mine)
    return out


def _cells(rows: Sequence[Mapping[str, Any]], order: Mapping[str, Sequence[str]]) -> list[dict[str, Any]]:
    """Every cell of the matrix (:func:`~safeteleop_gym.bench.summary.summarize`), its main columns."""
    from safeteleop_gym.bench.summary import summarize

    keep = (
        "pilot",
        "shield",
        "world",
        "faults",
        "n",
        "collisions",
        "collision_rate",
        "collision_ci_low",
        "collision_ci_high",
        "success_rate",
        "mean_speed_mps",
        "time_to_goal_s",
    )
    return [{k: c[k] for k in keep} for c in summarize(rows, order)]


def run_headline(settings: Mapping[str, Any], where: Where) -> dict[str, Any]:
    from safeteleop_gym.report.provenance import source_sha256

    out = where.work / f"headline-{source_sha256()[:12]}{'-quick' if settings['quick'] else ''}"
    argv = ["--out", str(out), "--no-progress", *(QUICK_MATRIX if settings["quick"] else [])]
    order = _bench(argv)
    rows = _rows(out)
    for src, dst in PLOTS.items():
        if (out / src).is_file():
            shutil.copyfile(out / src, where.figures / dst)
    return {
        "out": str(out),
        "episodes": len(rows),
        "matrix": {
            "pilot": order["pilot"],
            "shield": order["shield"],
            "world": order["world"],
            "seeds": len({r["seed"] for r in rows}),
        },
        "pooled": pooled(rows, order["shield"]),
        "families": pivot(rows, "world", order),
        "pilots": pivot(rows, "pilot", order),
        "without_adversary": pivot([r for r in rows if r["pilot"] != ADVERSARY], "world", order),
        "cells": _cells(rows, order),
        "bench": _timing(out, rows),
    }


def px4_old_margin_episode(spec):
    """A bench episode whose ``px4`` shield keeps PX4's bare ``CP_DIST`` (:data:`OLD_CP_DIST_M`)."""
    import gymnasium as gym

    from safeteleop_gym.bench.episode import ENV_ID, env_kwargs, run_episode

    def env(spec):
        kwargs = env_kwargs(spec)
        if spec.shield == "px4":
            kwargs["shield_kwargs"] = {**(kwargs.get("shield_kwargs") or {}), "cp_dist": OLD_CP_DIST_M}
        return gym.make(ENV_ID, **kwargs)

    return run_episode(spec, env_factory=env)


def _headline_flags() -> list[str]:
    """The headline's pilots, worlds, seeds and time limit as matrix flags (from the bench's own plan)."""
    from safeteleop_gym.bench import cli

    parser = argparse.ArgumentParser()
    cli.add_arguments(parser)
    specs = cli.plan(parser.parse_args([]))[0]
    seeds = sorted({s.seed for s in specs})
    unique = lambda xs: ",".join(dict.fromkeys(xs))  # noqa: E731
    return [
        "--pilots",
        unique(s.pilot for s in specs),
        "--worlds",
        unique(s.world for s in specs),
        "--episodes",
        str(len(seeds)),
        "--seed-offset",
        str(seeds[0]),
        "--max-time",
        f"{specs[0].max_time_s:g}",
    ]


def run_px4_margin(settings: Mapping[str, Any], where: Where) -> dict[str, Any]:
    from safeteleop_gym.report.provenance import source_sha256
    from safeteleop_gym.sensors.presets import load_sensors
    from shields import make_shield

    matrix = QUICK_MATRIX if settings["quick"] else _headline_flags()
    suffix = "-quick" if settings["quick"] else ""
    out = where.work / f"px4-cp-dist-{OLD_CP_DIST_M:g}-{source_sha256()[:12]}{suffix}"
    argv = ["--out", str(out), "--no-progress", "--no-plots", "--shields", "px4", *matrix]
    argv += ["--episode-fn", f"{__name__}:px4_old_margin_episode"]
    order = _bench(argv)
    rows = _rows(out)
    layout = load_sensors("paper-sim")[0]
    return {
        "out": str(out),
        "cp_dist_m": OLD_CP_DIST_M,
        "hull_clearance_m": make_shield("px4", layout, cp_dist=OLD_CP_DIST_M).hull_clearance,
        "default_cp_dist_m": make_shield("px4", layout).cp_dist,
        "default_hull_clearance_m": make_shield("px4", layout).hull_clearance,
        "sensor_offset_m": make_shield("px4", layout).sensor_offset,
        "episodes": len(rows),
        "pooled": pooled(rows, ["px4"])["px4"],
        "cells": _cells(rows, order),
    }


LABELS = {
    "reactive": "reactive (paper's baseline)",
    "px4": "px4 (Collision Prevention, equal hull margin)",
    "fastslam": "fastslam (the paper)",
    "fastslam-guard": "fastslam-guard (obstacle memory, hull and vertical checks)",
    "oracle": "oracle (true map and pose)",
}


def _in_order(values: Mapping[str, Any], key: str) -> list[tuple[str, Any]]:
    """``values[key]``'s items in the benchmark's shield order (result files sort their keys)."""
    return [(name, values[key][name]) for name in values["matrix"]["shield"] if name in values[key]]


def _table(header: Sequence[str], rows: Sequence[Sequence[str]], right_from: int = 1) -> str:
    align = ["---" if i < right_from else "---:" for i in range(len(header))]
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join(align) + "|"]
    return "\n".join(lines + ["| " + " | ".join(r) + " |" for r in rows])


def readme_table(results: Results) -> str:
    v = results["headline"]["values"]
    rows = [
        [
            LABELS.get(name, name),
            share_text(p["collision"]),
            share_text(p["success"], False),
            f"{format_value(p['mean_speed_mean_mps'], ':.1f')} m/s",
        ]
        for name, p in _in_order(v, "pooled")
    ]
    return _table(["shield", "collision rate [95 %]", "goal reached", "mean speed"], rows)


def _shares(s: Mapping[str, Any]) -> str:
    return "-" if not s["n"] else f"{100 * s['share']:.0f} [{100 * s['low']:.0f}–{100 * s['high']:.0f}]"


def families_table(results: Results) -> str:
    """Collision % [Wilson 95 %] per shield (rows) and family (columns), every pilot pooled."""
    return family_table(results["headline"]["values"])


def family_table(v: Mapping[str, Any]) -> str:
    """The shield x family table of a benchmark's values (:func:`pivot` by world under ``families``)."""
    worlds = v["matrix"]["world"]
    first = next(iter(v["families"].values()))
    header = ["shield", *(f"{w} (n={first[w]['n']})" for w in worlds), f"all (n={first['all']['n']})"]
    rows = [
        [name, *(_shares(f[w]) for w in worlds), f"**{_shares(f['all'])}**"]
        for name, f in _in_order(v, "families")
    ]
    return _table(header, rows)


def pilots_table(results: Results) -> str:
    """Collision % [Wilson 95 %] per pilot (rows) and shield (columns), every family pooled."""
    v = results["headline"]["values"]
    shields, pilots = v["matrix"]["shield"], v["matrix"]["pilot"]
    n = v["pilots"][shields[0]][pilots[0]]["n"]
    rows = [[p, *(_shares(v["pilots"][s][p]) for s in shields)] for p in pilots]
    return _table([f"pilot (n={n} each)", *shields], rows)


def pooled_table(results: Results) -> str:
    """Per shield over every family and pilot: collision, goal, speed, time to goal, interventions."""
    return shield_table(results["headline"]["values"])


def shield_table(v: Mapping[str, Any]) -> str:
    """The per-shield table of a benchmark's values (:func:`pooled` under ``pooled``)."""
    rows = [
        [
            name,
            str(p["episodes"]),
            _shares(p["collision"]),
            _shares(p["success"]),
            format_value(p["mean_speed_mean_mps"]),
            format_value(p["time_to_goal_s"], ":.1f"),
            format_value(None if p["intervention_rate"] is None else 100 * p["intervention_rate"], ":.0f"),
        ]
        for name, p in _in_order(v, "pooled")
    ]
    header = ["shield", "n", "collision %", "goal %", "mean speed m/s", "time to goal s", "interventions %"]
    return _table(header, rows)


def cpu_table(results: Results) -> str:
    """Mean CPU seconds per episode by shield (machine-dependent: the budget line says which machine)."""
    v = results["headline"]["values"]
    names = v["matrix"]["shield"]
    cells = [format_value(v["pooled"][n]["cpu_time_s"], ":.2f") for n in names]
    return _table(["", *names], [["CPU s per episode", *cells]])


def budget(results: Results) -> str:
    doc = results["headline"]
    v, stamp = doc["values"], doc["stamp"]
    m, b = v["matrix"], v["bench"]
    load = stamp["machine"]["load_average"]
    end = doc.get("load_average_end")
    load_text = (
        f"load average {load[0]:g} at the start, {end[0]:g} at the end" if load and end else "load unknown"
    )
    cpu = f" ({b['episodes_cpu_s']:.0f} s of CPU time in the episodes)" if b.get("episodes_cpu_s") else ""
    return (
        f"{v['episodes']} episodes ({len(m['pilot'])} pilots, {len(m['shield'])} shields, {len(m['world'])} "
        f"worlds, {m['seeds']} seeds per cell) in {b['wall_s']:.0f} s of wall time on {b['runner']}{cpu}; "
        f"{stamp['machine']['cpus']} cores, {load_text}; code {stamp['code_version']}."
    )


def _row(label: str, clearance: float, p: Mapping[str, Any]) -> str:
    c = p["collision"]
    return (
        f"| {label} | {clearance:.2f} m | {p['episodes']} | {share_text(c)} | "
        f"{share_text(p['success'], False)} | {format_value(p['mean_speed_mean_mps'], ':.1f')} m/s |"
    )


def px4_moved(results: Results) -> str:
    new = results["headline"]["values"]["pooled"]["px4"]
    old = results["px4-margin"]["values"]
    return "\n".join(
        [
            "| px4 `CP_DIST` (from the sensors) | hull clearance | episodes | collision rate [95 %] "
            "| goal reached | mean speed |",
            "|---|---:|---:|---:|---:|---:|",
            _row(
                f"{old['cp_dist_m']:g} m, PX4's bare value (before)", old["hull_clearance_m"], old["pooled"]
            ),
            _row(
                f"{old['default_cp_dist_m']:.2f} m, the block's margin (now)",
                old["default_hull_clearance_m"],
                new,
            ),
        ]
    )


register_part(
    Part(
        name="headline",
        summary="the headline benchmark (safeteleop bench, no matrix flags)",
        run=run_headline,
        full={"quick": False},
        quick={"quick": True},
        blocks={
            "readme": readme_table,
            "families": families_table,
            "pilots": pilots_table,
            "pooled": pooled_table,
            "budget": budget,
            "cpu": cpu_table,
        },
        figures=tuple(PLOTS.values()),
        minutes=30.0,
    )
)
register_part(
    Part(
        name="px4-margin",
        summary="the headline's px4 row at PX4's bare CP_DIST (0.5 m from the sensors)",
        run=run_px4_margin,
        full={"quick": False},
        quick={"quick": True},
        blocks={"moved": px4_moved},
        minutes=8.0,
    )
)
