"""``safeteleop reproduce``: the paper's experiments, figures and Table I in one command.

Writes into ``--out``: ``paper_results.json`` (``scenario1``, ``scenario2``, ``real_world``,
``table1``; the same flights under more seeds in ``scenario1_seeds``, ``scenario2_seeds`` and
``table1_robustness``; beside ``paper``, what the paper reports) and ``fig6.png`` ... ``fig13.png``;
prints each result beside the paper's. The whole run takes well under a minute on one core
(``--quick``: fewer runs and seeds, for a smoke test).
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


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The flags of ``safeteleop reproduce``."""
    parser.description = __doc__.split("\n\n")[0]
    parser.add_argument("--out", default="runs/reproduce", help="output directory (default: runs/reproduce)")
    parser.add_argument("--seed", type=int, default=0, help="seed of every experiment (default: 0)")
    parser.add_argument(
        "--only",
        default=",".join(EXPERIMENTS),
        help=f"comma-separated experiments to run (default: all: {','.join(EXPERIMENTS)})",
    )
    parser.add_argument("--runs", type=int, default=10, help="real-world FastSLAM runs (paper: 10)")
    parser.add_argument(
        "--robustness-seeds",
        type=int,
        default=20,
        help="seeds over which Table I's pattern is counted (default: 20; 0 to skip)",
    )
    parser.add_argument(
        "--flight-seeds",
        type=int,
        default=5,
        help="seeds over which scenarios 1 and 2 are repeated (default: 5; 0 to skip)",
    )
    parser.add_argument(
        "--quick",
        action="store_true",
        help="smoke test: 2 real-world runs, 3 Table I seeds, 2 flight seeds, no ablation",
    )
    parser.add_argument("--no-figures", action="store_true", help="write the JSON only")


def _only(text: str) -> tuple[str, ...]:
    names = tuple(x.strip() for x in text.split(",") if x.strip())
    bad = [n for n in names if n not in EXPERIMENTS]
    if bad or not names:
        name = bad[0] if bad else text
        raise ConfigError(f"--only: unknown experiment {name!r}; choose from {', '.join(EXPERIMENTS)}")
    return names


def run_all(
    out: Path | str,
    seed: int = 0,
    only: tuple[str, ...] = EXPERIMENTS,
    runs: int = 10,
    robustness_seeds: int = 20,
    quick: bool = False,
    figures: bool = True,
    flight_seeds: int = 5,
    log=print,
) -> dict[str, Any]:
    """Run the experiments in ``only``; write ``out/paper_results.json`` and the figures; return the JSON."""
    from safeteleop_gym.reproduce import real_world, scenario1, scenario2, table1

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if quick:
        runs, robustness_seeds, flight_seeds = min(runs, 2), min(robustness_seeds, 3), min(flight_seeds, 2)
    results: dict[str, Any] = {}
    doc: dict[str, Any] = {}
    timings: dict[str, float] = {}
    for name in only:
        t0 = time.perf_counter()
        if name == "scenario1":
            r = scenario1.run(seed=seed)
            results[name], doc[name] = r, r.summary
            if flight_seeds > 0:
                doc["scenario1_seeds"] = scenario1.over_seeds(flight_seeds, first=seed)
        elif name == "scenario2":
            r = scenario2.run(seed=seed)
            results[name], doc[name] = r, r.summary
            if flight_seeds > 0:
                doc["scenario2_seeds"] = scenario2.over_seeds(flight_seeds, first=seed)
        elif name == "real_world":
            r = real_world.run(runs=runs, seed=seed, ablation=not quick)
            results[name], doc[name] = r, r.summary
        elif name == "table1":
            r = table1.run(seed=seed)
            results[name], doc[name] = r, r.rows
            if robustness_seeds > 0:
                doc["table1_robustness"] = table1.robustness(robustness_seeds, first=seed)
        timings[name] = time.perf_counter() - t0
        log(f"{name}: {timings[name]:.1f} s")
    doc["paper"] = PAPER
    doc["meta"] = {
        "seed": seed,
        "quick": quick,
        "runs": runs,
        "robustness_seeds": robustness_seeds,
        "flight_seeds": flight_seeds,
        "command": f"safeteleop reproduce --out {out}",
    }
    doc = jsonable(doc)
    (out / RESULTS_FILE).write_text(json.dumps(doc, indent=2) + "\n")
    if figures:
        from safeteleop_gym.reproduce.figures import all_figures

        for path in all_figures(results, out):
            log(f"wrote {path}")
    log(f"wrote {out / RESULTS_FILE}")
    return doc


def _fmt(x: Any) -> str:
    if x is None:
        return "-"
    if isinstance(x, float):
        return f"{x:.2f}"
    return str(x)


def report(doc: dict[str, Any]) -> str:
    """Our numbers beside the paper's, as plain text."""
    lines = []
    s1 = doc.get("scenario1")
    if s1:
        lines.append(
            f"scenario 1: collision {s1['collision']} (paper: False); at rest "
            f"{_fmt(s1['stop_distance_m'])} m from the wall (shield's estimate "
            f"{_fmt(s1['stop_distance_estimated_m'])} m; paper: ~1.3 m); wall found at "
            f"{_fmt(s1['time_wall_found_s'])} s (paper: ~7 s), {s1['oscillations']} oscillations before"
        )
    s2 = doc.get("scenario2")
    if s2:
        lines.append(
            f"scenario 2: collision {s2['collision']} (paper: False); stops {_fmt(s2['first_stop_m'])} m, "
            f"then {_fmt(s2['second_stop_m'])} m from the wall (paper: the second farther)"
        )
        many = doc.get("scenario2_seeds")
        if many:
            lines.append(
                f"  over {many['seeds']} seeds: second stop farther in {many['second_farther']}, "
                f"{many['collisions']} collisions"
            )
    rw = doc.get("real_world")
    if rw:
        lines.append(
            f"real world: mean error {_fmt(rw['mean_error_m'])} m over {rw['runs']} runs "
            f"(dead reckoning {_fmt(rw['dead_reckoning_mean_error_m'])} m); per position "
            + " ".join(_fmt(e) for e in rw["mean_error_per_position_m"])
        )
    t1 = doc.get("table1")
    if t1:
        p = PAPER["table1"]
        lines.append("Table I       " + "  ".join(f"{i:>13}" for i in range(1, 6)))
        for key, label in (
            ("d_reactive", "d_reactive"),
            ("d_mapping", "d_mapping"),
            ("class", "C"),
            ("decision", "decision"),
        ):
            ours = [_fmt(r[key]) for r in t1]
            cells = (f"{o:>6} ({_fmt(q):>4})" for o, q in zip(ours, p[key], strict=True))
            lines.append(f"  {label:<11} " + "  ".join(cells))
        rb = doc.get("table1_robustness")
        if rb:
            lines.append(
                f"  pattern over {rb['seeds']} seeds: classes {rb['class']}, decisions {rb['decision']}, "
                f"reactive blanks {rb['reactive']}, all {rb['all']}"
            )
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """``safeteleop reproduce``: run, write, print the comparison; 0 on success."""
    if args.runs < 1:
        raise ConfigError(f"--runs: must be >= 1, got {args.runs}")
    if args.flight_seeds < 0:
        raise ConfigError(f"--flight-seeds: must be >= 0, got {args.flight_seeds}")
    if args.robustness_seeds < 0:
        raise ConfigError(f"--robustness-seeds: must be >= 0, got {args.robustness_seeds}")
    t0 = time.perf_counter()
    doc = run_all(
        args.out,
        seed=args.seed,
        only=_only(args.only),
        runs=args.runs,
        robustness_seeds=args.robustness_seeds,
        quick=args.quick,
        figures=not args.no_figures,
        flight_seeds=args.flight_seeds,
    )
    print(report(doc))
    print(f"done in {time.perf_counter() - t0:.0f} s")
    return 0
