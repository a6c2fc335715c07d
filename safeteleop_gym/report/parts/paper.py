"""Parts ``scenario1``, ``scenario2``, ``real-world``, ``table1``, ``table1-hand-placed``: the paper.

Each runs one experiment of :mod:`safeteleop_gym.reproduce` (the code ``safeteleop reproduce``
runs) at the sizes of :data:`~safeteleop_gym.reproduce.cli.FULL` (``--quick``:
:data:`~safeteleop_gym.reproduce.cli.QUICK`) and renders the tables of
``docs/paper-reproduction.md``: every scalar as the median and range over the seeds, the paper's
value beside it.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from safeteleop_gym.report.markdown import Results, format_value, share_text, spread_text
from safeteleop_gym.report.part import Part, Where, register_part
from safeteleop_gym.reproduce import PAPER
from safeteleop_gym.reproduce.cli import FULL, QUICK

TABLE1 = PAPER["table1"]


def _experiment(name: str) -> Any:
    def run(settings: Mapping[str, Any], where: Where) -> dict[str, Any]:
        from safeteleop_gym.reproduce.cli import figures_of, run_experiment

        doc, result = run_experiment(name, dict(settings["sizes"]), seed=settings["seed"])
        figures_of(name, doc, result, where.figures)
        if name == "table1":
            doc = {k: v for k, v in doc.items() if k != "runs"}  # every stage row of every draw: too long
        return doc

    return run


def _sizes(keys: Sequence[str], quick: bool) -> dict[str, Any]:
    table = QUICK if quick else FULL
    return {"seed": 0, "sizes": {k: table[k] for k in keys}}


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def _s(value: Any, unit: str = "m", fmt: str = "spread") -> str:
    """A spread as ``median (min–max) unit``, or ``-`` with no value at all."""
    text = spread_text(value, unit, fmt)
    missing = f"; no value in {value['missing']} seeds" if text != "-" and value.get("missing") else ""
    return text + missing


def _source(results: Results, part: str) -> str:
    doc = results[part]
    stamp = doc["stamp"]
    return f"`docs/results/{part}.json`, code {stamp['code_version']}"


# ------------------------------------------------------------------ scenario 1


def scenario1_table(results: Results) -> str:
    v = results["scenario1"]["values"]
    n = v["seeds"]
    rows = [
        ["collisions", "none", f"{v['collisions']} in {n}"],
        ["first at rest: true distance, centre to wall face", "~1.3 m", _s(v["first_stop_m"])],
        ["... the shield's own distance then (Fig. 6)", "~1.3 m", _s(v["first_stop_estimated_m"])],
        ["... at", "-", _s(v["first_stop_time_s"], "s")],
        ["at the end of the run (12 s), the pilot still pushing", "-", _s(v["end_distance_m"])],
        ["closest to the wall", "-", _s(v["min_distance_m"])],
        ["smallest hull clearance", "-", _s(v["min_clearance_m"])],
        ["wall found (first Occupied cell where the wall is)", "~7 s", _s(v["time_wall_found_s"], "s")],
        [
            "oscillations of the distance before (rises > 0.5 m)",
            '"oscillating"',
            _s(v["oscillations"], "", "spread:.0f"),
        ],
        ["first override", "-", _s(v["time_first_override_s"], "s")],
        ["largest speed", "5 m/s commanded", _s(v["max_speed_mps"], "m/s")],
        ["share of steps overridden", "-", _s(v["override_fraction"], "", "spread:.0%")],
        [
            "steps of active perception",
            "(its cause, in the paper)",
            _s(v["active_perception_steps"], "", "spread:.0f"),
        ],
    ]
    header = ["", "paper", f"ours: median (range) over {n} seeds"]
    return _table(header, rows) + f"\n\n{_source(results, 'scenario1')}."


# ------------------------------------------------------------------ scenario 2


def scenario2_table(results: Results) -> str:
    v = results["scenario2"]["values"]
    n = v["seeds"]
    farther = v["second_farther"]
    rows = [
        ["collisions", "none", f"{v['collisions']} in {n}"],
        ["first stop (true distance to the wall)", "-", _s(v["first_stop_m"])],
        ["second stop", "farther than the first", _s(v["second_stop_m"])],
        ["second minus first", "> 0", _s(v["second_minus_first_m"])],
        [
            "second stop farther",
            "yes",
            f"in {farther['k']} of the {farther['n']} seeds with both stops; "
            f"{v['no_second_stop']} with no second stop",
        ],
        [
            "closest in the approach / the re-approach",
            "-",
            f"{_s(v['first_closest_m'])} / {_s(v['second_closest_m'])}",
        ],
        ["farthest from the wall after following it", '"separation"', _s(v["separation_max_m"])],
        ["mapped wall face minus true (Fig. 8-9)", '"roughly" where it is', _s(v["map_wall_error_m"])],
        ["best particle's error at the end", "drifts", _s(v["final_error_m"])],
        ["smallest hull clearance", "-", _s(v["min_clearance_m"])],
    ]
    header = ["", "paper", f"ours: median (range) over {n} seeds"]
    return _table(header, rows) + f"\n\n{_source(results, 'scenario2')}."


# ------------------------------------------------------------------ real world


def real_world_table(results: Results) -> str:
    v = results["real-world"]["values"]
    n = v["runs"]
    rows = [
        ["runs", "10", str(n)],
        [
            "error of the best particle, each run's mean over the positions",
            '"substantially high"',
            _s(v["run_mean_error_m"]),
        ],
        [
            "yardstick: the same inputs integrated without noise (the estimate stays at the start)",
            "-",
            f"{format_value(v['yardstick_mean_error_m'])} m",
        ],
        [
            "FastSLAM without measurement update (one particle's random walk)",
            "-",
            _s(v["random_walk_mean_error_m"]),
        ],
        [
            "flight-layer cells classified as in the true-pose map",
            '"dimensions of the room roughly preserved"',
            _s(v["map_agreement"], "", "spread:.0%"),
        ],
    ]
    if "sigma_dist_0_5_mean_error_m" in v:
        rows.append(
            ["ablation: sigma_dist = 0.5 m instead of 2 m", "-", _s(v["sigma_dist_0_5_mean_error_m"])]
        )
    header = ["", "paper", f"ours: median (range) over {n} runs"]
    return _table(header, rows) + f"\n\n{_source(results, 'real-world')}."


def real_world_positions(results: Results) -> str:
    v = results["real-world"]["values"]
    header = ["position", *(str(i + 1) for i in range(len(v["positions"])))]
    rows = [
        ["x (m)", *(f"{p[0]:g}" for p in v["positions"])],
        ["error, median over runs (m)", *(format_value(e["median"]) for e in v["position_error_m"])],
        ["... range", *(format_value(e, "range") for e in v["position_error_m"])],
        ["yardstick (m)", *(format_value(e) for e in v["yardstick_errors_m"])],
    ]
    return _table(header, rows)


def real_world_yardstick(results: Results) -> str:
    v = results["real-world"]["values"]
    runs = v["run_mean_error_m"]["values"]
    below = sum(e < v["yardstick_mean_error_m"] for e in runs)
    return (
        f"The filter's error, {_s(v['run_mean_error_m'])} over the runs, is below the yardstick's "
        f"{format_value(v['yardstick_mean_error_m'])} m in {below} of {len(runs)} runs."
    )


# ------------------------------------------------------------------ Table I


def _kinds(value: Any) -> str:
    return "-" if value is None else format_value(value, "range")


def table1_sweep(results: Results) -> str:
    v = results["table1"]["values"]
    p, o = v["position"], v["overall"]
    dash = ["-" if d is None else f"{d:g}" for d in TABLE1["d_reactive"]]
    rows = [
        ["C", "paper", *TABLE1["class"], ""],
        ["", "ours: share matching [95 %]", *(share_text(x) for x in p["class"]), share_text(o["class"])],
        ["decision", "paper", *TABLE1["decision"], ""],
        [
            "",
            "ours: share matching [95 %]",
            *(share_text(x) for x in p["decision"]),
            share_text(o["decision"]),
        ],
        ["d_mapping (m)", "paper", *(f"{d:g}" for d in TABLE1["d_mapping"]), ""],
        ["", "ours: median (range)", *(format_value(d, "spread") for d in v["d_mapping"]), ""],
        ["d_reactive (m)", "paper", *dash, ""],
        [
            "",
            "ours: share matching [95 %]",
            *(share_text(x) for x in p["reactive"]),
            share_text(o["reactive"]),
        ],
        ["", "ours: median (range)", *(_kinds(d if d["n"] else None) for d in v["d_reactive"]), ""],
        [
            "the reactive shield's decision",
            "share matching the paper's decision row",
            *(share_text(x) for x in p["reactive_decision"]),
            share_text(o["reactive_decision"]),
        ],
    ]
    n = v["seeds"] * v["trials"]
    table = _table(["", "", "1", "2", "3", "4", "5", "all poses"], rows)
    spread_seeds = ", ".join(
        f"{name} {format_value(o[c]['over_seeds'], 'range:.0%')}"
        for c, name in (("class", "C"), ("decision", "decision"), ("reactive", "d_reactive"))
    )
    return (
        f"{table}\n\n{n} drawn set-ups ({v['seeds']} seeds x {v['trials']}); in brackets the Wilson "
        f"95 % interval. Whole table (all five classes and decisions as the paper's): "
        f"{share_text(v['table'])}. Share of poses matching, per seed: {spread_seeds}. "
        f"{_source(results, 'table1')}."
    )


def table1_hand_placed(results: Results) -> str:
    v = results["table1-hand-placed"]["values"]
    n = v["seeds"]
    rows = [
        ["d_mapping (m)", "paper", *(f"{d:g}" for d in TABLE1["d_mapping"])],
        ["", "ours: median (range)", *(format_value(d, "spread") for d in v["d_mapping"])],
        ["d_reactive (m)", "paper", *("-" if d is None else f"{d:g}" for d in TABLE1["d_reactive"])],
        ["", "ours: median (range)", *(_kinds(d if d["n"] else None) for d in v["d_reactive"])],
    ]
    m = v["rows_match"]
    counts = "; ".join(
        f"{label} {m[c]['k']} of {n}"
        for c, label in (("class", "C"), ("decision", "decisions"), ("reactive", "reactive blanks"))
    )
    return (
        _table(["", "", "1", "2", "3", "4", "5"], rows)
        + f"\n\nRows as the paper's over {n} seeds: {counts}. {_source(results, 'table1-hand-placed')}."
    )


# ------------------------------------------------------------------ the summary


def summary(results: Results) -> str:
    s1, s2 = results["scenario1"]["values"], results["scenario2"]["values"]
    rw, t1 = results["real-world"]["values"], results["table1"]["values"]
    o = t1["overall"]
    farther = s2["second_farther"]
    rows = [
        ["Scenario 1: collisions", "none", f"{s1['collisions']} in {s1['seeds']} seeds"],
        [
            "Scenario 1: first at rest, from the wall",
            "~1.3 m",
            f"{_s(s1['first_stop_m'])} (true); {_s(s1['first_stop_estimated_m'])} (the shield's estimate)",
        ],
        ["Scenario 1: at the end, still pushed", "-", _s(s1["end_distance_m"])],
        ["Scenario 1: wall found", "~7 s", _s(s1["time_wall_found_s"], "s")],
        ["Scenario 2: collisions", "none", f"{s2['collisions']} in {s2['seeds']} seeds"],
        [
            "Scenario 2: second stop farther than the first",
            "yes",
            f"in {farther['k']} of {farther['n']} seeds with both stops "
            f"(by {_s(s2['second_minus_first_m'])}); "
            f"no second stop in {s2['no_second_stop']}",
        ],
        [
            "Real world: localisation error",
            '"substantially high"',
            f"{_s(rw['run_mean_error_m'])} over {rw['runs']} runs; "
            f"yardstick {format_value(rw['yardstick_mean_error_m'])} m",
        ],
        ["Table I over drawn poses: C as the paper's", "U U U O O", f"{share_text(o['class'])} of poses"],
        [
            "Table I over drawn poses: decision as the paper's",
            "User User Override User Override",
            f"{share_text(o['decision'])} of poses",
        ],
        [
            "Table I over drawn poses: d_reactive blank where the paper's is",
            "3 - - 2 -",
            f"{share_text(o['reactive'])} of poses",
        ],
    ]
    return _table(["experiment", "the paper", "ours: median (range) over seeds"], rows)


def _register(name: str, summary: str, sizes: Sequence[str], **part: Any) -> None:
    """Register the paper experiment ``name`` as a part, its full and quick runs at the ``sizes`` given."""
    full, quick = (_sizes(sizes, q) for q in (False, True))
    register_part(
        Part(
            name=name,
            summary=summary,
            run=_experiment(name.replace("-", "_")),
            full=full,
            quick=quick,
            **part,
        )
    )


_register(
    "scenario1",
    "paper scenario 1 (Fig. 6-7) over seeds",
    ["flight_seeds"],
    blocks={"table": scenario1_table, "summary": summary},
    figures=("fig6.png", "fig7.png"),
    minutes=2.0,
)

_register(
    "scenario2",
    "paper scenario 2 (Fig. 8-9) over seeds",
    ["flight_seeds"],
    blocks={"table": scenario2_table},
    figures=("fig8.png", "fig9.png"),
    minutes=2.5,
)

_register(
    "real-world",
    "the paper's real-world FastSLAM test (Fig. 10-12) over runs",
    ["runs"],
    blocks={
        "table": real_world_table,
        "positions": real_world_positions,
        "yardstick": real_world_yardstick,
    },
    figures=("fig10.png", "fig11.png", "fig12.png"),
    minutes=0.5,
)

_register(
    "table1",
    "Table I over drawn poses and attitudes",
    ["sweep_seeds", "sweep_trials"],
    blocks={"sweep": table1_sweep},
    figures=("table1_sweep.png",),
    minutes=3.0,
)

_register(
    "table1-hand-placed",
    "Table I at the hand-placed poses (for reference) over seeds",
    ["hand_placed_seeds"],
    blocks={"table": table1_hand_placed},
    figures=("fig13.png",),
    minutes=0.5,
)
