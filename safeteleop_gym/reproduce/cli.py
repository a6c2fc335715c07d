"""``safeteleop reproduce``: the paper's experiments, figures and Table I in one command.

Writes into ``--out``: ``paper_results.json`` and ``fig6.png`` ... ``fig13.png``,
``table1_sweep.png``; prints each result beside the paper's. Sections of the JSON:
``scenario1`` and ``scenario2`` (each flight under ``--flight-seeds`` seeds: every scalar's spread,
and the first seed's summary), ``real_world`` (``--runs`` runs), ``table1`` (the sweep over drawn
poses: ``--sweep-seeds`` x ``--sweep-trials``), ``table1_hand_placed`` (the hand-placed poses, for
reference, under ``--hand-placed-seeds``), ``paper`` (what the paper reports) and ``meta``.
``safeteleop report`` runs the same experiments and quotes them in ``docs/paper-reproduction.md``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

from safeteleop_gym.errors import ConfigError
from safeteleop_gym.reproduce import EXPERIMENTS, PAPER
from safeteleop_gym.reproduce._common import jsonable

RESULTS_FILE = "paper_results.json"
FULL = {"runs": 10, "flight_seeds": 10, "sweep_seeds": 10, "sweep_trials": 20, "hand_placed_seeds": 20}
"""The sizes of a full run: every scalar over at least 10 seeds."""
QUICK = {"runs": 2, "flight_seeds": 2, "sweep_seeds": 2, "sweep_trials": 3, "hand_placed_seeds": 2}
"""``--quick``: the smallest sizes that still exercise every statistic."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The flags of ``safeteleop reproduce``."""
    parser.description = __doc__.split("\n\n")[0]
    parser.add_argument("--out", default="runs/reproduce", help="output directory (default: runs/reproduce)")
    parser.add_argument("--seed", type=int, default=0, help="first seed of every experiment (default: 0)")
    parser.add_argument(
        "--only",
        default=",".join(EXPERIMENTS),
        help=f"comma-separated experiments to run (default: all: {','.join(EXPERIMENTS)})",
    )
    for flag, default, what in (
        ("--runs", FULL["runs"], "real-world FastSLAM runs (paper: 10)"),
        ("--flight-seeds", FULL["flight_seeds"], "seeds of scenarios 1 and 2"),
        ("--sweep-seeds", FULL["sweep_seeds"], "seeds of Table I's pose sweep"),
        ("--sweep-trials", FULL["sweep_trials"], "drawn set-ups per sweep seed"),
        ("--hand-placed-seeds", FULL["hand_placed_seeds"], "seeds of the hand-placed Table I (0 to skip)"),
    ):
        parser.add_argument(flag, type=int, default=default, help=f"{what} (default: {default})")
    parser.add_argument(
        "--quick", action="store_true", help="smoke test: " + ", ".join(f"{k} {v}" for k, v in QUICK.items())
    )
    parser.add_argument("--no-figures", action="store_true", help="write the JSON only")


def _only(text: str) -> tuple[str, ...]:
    names = tuple(x.strip() for x in text.split(",") if x.strip())
    bad = [n for n in names if n not in EXPERIMENTS]
    if bad or not names:
        name = bad[0] if bad else text
        raise ConfigError(f"--only: unknown experiment {name!r}; choose from {', '.join(EXPERIMENTS)}")
    return names


def run_experiment(name: str, sizes: dict[str, int], seed: int = 0) -> tuple[dict[str, Any], Any]:
    """One experiment of ``EXPERIMENTS`` at ``sizes`` (see :data:`FULL`): its JSON and the result
    the figures are drawn from."""
    from safeteleop_gym.reproduce import real_world, scenario1, scenario2, table1

    if name == "scenario1":
        return scenario1.study(sizes["flight_seeds"], first=seed)
    if name == "scenario2":
        return scenario2.study(sizes["flight_seeds"], first=seed)
    if name == "real_world":
        r = real_world.run(runs=sizes["runs"], seed=seed, ablation=sizes["runs"] > 2)
        return r.summary, r
    if name == "table1":
        return table1.sweep(sizes["sweep_seeds"], sizes["sweep_trials"], first=seed), None
    if name == "table1_hand_placed":
        doc = table1.hand_placed_seeds(sizes["hand_placed_seeds"], first=seed)
        return doc, table1.run(seed=seed)
    raise ConfigError(f"experiment: unknown {name!r}; choose from {', '.join(EXPERIMENTS)}")


def figures_of(name: str, doc: dict[str, Any], result: Any, out: Path) -> list[Path]:
    """The figures of one experiment, drawn into ``out``."""
    from safeteleop_gym.reproduce import figures as F

    drawn = {
        "scenario1": lambda: [F.fig6(result, out / "fig6.png"), F.fig7(result, out / "fig7.png")],
        "scenario2": lambda: [F.fig8(result, out / "fig8.png"), F.fig9(result, out / "fig9.png")],
        "real_world": lambda: [
            F.fig10(result, out / "fig10.png"),
            F.fig11(result, out / "fig11.png"),
            F.fig12(result, out / "fig12.png"),
        ],
        "table1": lambda: [F.table1_sweep(doc, out / "table1_sweep.png")],
        "table1_hand_placed": lambda: [F.fig13(result, out / "fig13.png")],
    }
    return drawn[name]()


def run_all(
    out: Path | str,
    seed: int = 0,
    only: tuple[str, ...] = EXPERIMENTS,
    sizes: dict[str, int] | None = None,
    figures: bool = True,
    log=print,
) -> dict[str, Any]:
    """Run the experiments in ``only``; write ``out/paper_results.json`` and the figures; return the JSON."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    sizes = dict(FULL if sizes is None else sizes)
    doc: dict[str, Any] = {}
    for name in only:
        if name == "table1_hand_placed" and sizes["hand_placed_seeds"] < 1:
            continue
        t0 = time.perf_counter()
        doc[name], result = run_experiment(name, sizes, seed)
        log(f"{name}: {time.perf_counter() - t0:.1f} s")
        if figures:
            for path in figures_of(name, doc[name], result, out):
                log(f"wrote {path}")
    doc["paper"] = PAPER
    doc["meta"] = {"seed": seed, **sizes, "command": f"safeteleop reproduce --out {out}"}
    doc = jsonable(doc)
    (out / RESULTS_FILE).write_text(json.dumps(doc, indent=2) + "\n")
    log(f"wrote {out / RESULTS_FILE}")
    return doc


def _fmt(x: Any) -> str:
    if x is None:
        return "-"
    if isinstance(x, float):
        return f"{x:.2f}"
    if isinstance(x, dict) and "median" in x:
        return f"{_fmt(x['median'])} ({_fmt(x['min'])}-{_fmt(x['max'])})"
    return str(x)


def report(doc: dict[str, Any]) -> str:
    """Our numbers beside the paper's, as plain text (spreads: median (min-max) over seeds)."""
    lines = []
    s1 = doc.get("scenario1")
    if s1:
        lines.append(
            f"scenario 1 over {s1['seeds']} seeds: {s1['collisions']} collisions (paper: none); "
            f"first at rest {_fmt(s1['first_stop_m'])} m from the wall (shield's estimate "
            f"{_fmt(s1['first_stop_estimated_m'])} m; paper: ~1.3 m), at the end "
            f"{_fmt(s1['end_distance_m'])} m; wall found at {_fmt(s1['time_wall_found_s'])} s (paper: ~7 s)"
        )
    s2 = doc.get("scenario2")
    if s2:
        farther = s2["second_farther"]
        lines.append(
            f"scenario 2 over {s2['seeds']} seeds: {s2['collisions']} collisions (paper: none); stops "
            f"{_fmt(s2['first_stop_m'])} m, then {_fmt(s2['second_stop_m'])} m from the wall; the second "
            f"farther in {farther['k']} of {farther['n']} seeds with both (paper: farther), "
            f"{s2['no_second_stop']} without a second stop"
        )
    rw = doc.get("real_world")
    if rw:
        lines.append(
            f"real world: error {_fmt(rw['run_mean_error_m'])} m over {rw['runs']} runs (yardstick, no "
            f"localisation: {_fmt(rw['yardstick_mean_error_m'])} m; random walk without update "
            f"{_fmt(rw['random_walk_mean_error_m'])} m); per position "
            + " ".join(_fmt(e) for e in rw["mean_error_per_position_m"])
        )
    t1 = doc.get("table1")
    if t1:
        lines.append(
            f"Table I over {t1['seeds']} x {t1['trials']} drawn set-ups: share of poses matching the paper"
        )
        for check in ("class", "decision", "reactive", "reactive_decision"):
            shares = " ".join(f"{p['share']:5.0%}" for p in t1["position"][check])
            lines.append(f"  {check:<17} {shares}   all poses {t1['overall'][check]['share']:.0%}")
        paper = " ".join(f"{v:5.2f}" for v in PAPER["table1"]["d_mapping"])
        lines.append("  d_mapping median " + " ".join(f"{_fmt(d['median']):>5}" for d in t1["d_mapping"]))
        lines.append(f"  d_mapping paper  {paper}")
    hp = doc.get("table1_hand_placed")
    if hp:
        rows = ", ".join(f"{c} {v['k']}/{v['n']}" for c, v in hp["rows_match"].items())
        lines.append(f"Table I, hand-placed poses (reference) over {hp['seeds']} seeds: rows matched: {rows}")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """``safeteleop reproduce``: run, write, print the comparison; 0 on success."""
    sizes = {k: getattr(args, k) for k in FULL}
    if args.quick:
        sizes = {k: min(v, QUICK[k]) for k, v in sizes.items()}
    for key, value in sizes.items():
        low = 0 if key == "hand_placed_seeds" else 1
        if value < low:
            raise ConfigError(f"--{key.replace('_', '-')}: must be >= {low}, got {value}")
    t0 = time.perf_counter()
    doc = run_all(args.out, seed=args.seed, only=_only(args.only), sizes=sizes, figures=not args.no_figures)
    print(report(doc))
    print(f"done in {time.perf_counter() - t0:.0f} s")
    return 0
