"""Part ``shields``: every registered shield, what it knows, the margin it keeps, and the paper's
scenarios flown under each (``docs/shield.md``).

The roster is read from the shield registry and the shields themselves (``knows``,
``hull_clearance`` of each built for ``paper-sim``), so the comparison table lists every shield
with the margin its code keeps. The scenarios are :func:`safeteleop_gym.reproduce.scripted.compare`.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from safeteleop_gym.report.markdown import Results, format_value, spread_text
from safeteleop_gym.report.part import Part, Where, register_part

SEEDS = 10
READING_ORDER = ("none", "reactive", "px4", "fastslam", "fastslam-guard", "oracle")
"""The order of the comparison: no shield, the baselines, the paper's, the upper bound; others before it."""


def roster() -> list[dict[str, Any]]:
    """Per registered shield: name, summary, what it knows, hull clearance (m; None: keeps none)."""
    from safeteleop_gym.sensors.presets import load_sensors
    from safeteleop_gym.worlds import load_world
    from shields import make_shield, shield_names
    from shields.base import ShieldBase
    from shields.registry import SHIELDS

    layout = load_sensors("paper-sim")[0]
    out = []
    names = sorted(shield_names(), key=lambda n: READING_ORDER.index(n) if n in READING_ORDER else 4.5)
    for name in names:
        params = {"world": load_world("room")} if name == "oracle" else {}
        shield = make_shield(name, layout, **params)
        clearance = getattr(shield, "hull_clearance", None)
        # A shield that offers the live view a map keeps one (its memory of what it saw).
        view_map = getattr(type(shield), "view_map", None)
        out.append(
            {
                "name": name,
                "keeps_map": view_map is not None and view_map is not ShieldBase.view_map,
                "summary": SHIELDS.entry(name).summary,
                "knows": getattr(shield, "knows", ""),
                "hull_clearance_m": clearance,
                "cp_dist_m": getattr(shield, "cp_dist", None),
            }
        )
    return out


def run(settings: Mapping[str, Any], where: Where) -> dict[str, Any]:
    from safeteleop_gym.reproduce.scripted import compare

    shields = roster()
    wanted = settings["shields"]
    names = [s["name"] for s in shields if wanted == "all" or s["name"] in wanted]
    return {"roster": shields, "scenarios": compare(names, seeds=settings["seeds"])}


def roster_table(results: Results) -> str:
    rows = ["| name | what it knows | what it does | margin it keeps (hull clearance) |", "|---|---|---|---|"]
    for s in results["shields"]["values"]["roster"]:
        margin = "none" if s["hull_clearance_m"] is None else f"{format_value(s['hull_clearance_m'])} m"
        if s["cp_dist_m"] is not None:
            margin += f" (`CP_DIST` {format_value(s['cp_dist_m'])} m from the sensors)"
        rows.append(f"| `{s['name']}` | {s['knows']} | {s['summary']} | {margin} |")
    return "\n".join(rows)


def _spread(value: Mapping[str, Any], unit: str) -> str:
    return spread_text(value, unit)


def scenario_table(results: Results) -> str:
    values = results["shields"]["values"]
    scenarios = values["scenarios"]
    keeps_map = {s["name"]: s["keeps_map"] for s in values["roster"]}
    header = (
        "| shield | `paper-wall`: at rest from the wall | closest on the way | speed flying back "
        "| collisions | memory push (blind direction) |"
    )
    rows = [header, "|---|---|---|---|---|---|"]
    for name in [s["name"] for s in values["roster"] if s["name"] in scenarios]:  # the reading order
        v = scenarios[name]
        w, m = v["wall"], v["memory"]
        n = v["seeds"]
        push = f"stops {m['stopped']}, collides {m['collisions']} of {m['precondition_held']}"
        if keeps_map.get(name) and m["mapped_at_push"]:
            push += (
                f"; from its map alone in {m['from_memory']} of the {m['mapped_at_push']} "
                "with the wall mapped"
            )
        skipped = m["contact_before_push"] + m["not_blind"]
        if skipped:
            push += f" (precondition failed in {skipped})"
        rows.append(
            f"| `{name}` | {_spread(w['rest_m'], 'm')} | {_spread(w['closest_m'], 'm')} | "
            f"{_spread(w['back_speed_mps'], 'm/s')} | {w['collisions']}/{n} | {push} |"
        )
    first = next(iter(scenarios.values()))
    stamp = results["shields"]["stamp"]
    return "\n".join(rows) + (
        f"\n\nMedian (range) over {first['seeds']} seeds; `docs/results/shields.json`, "
        f"code {stamp['code_version']}."
    )


register_part(
    Part(
        name="shields",
        summary="every shield's knowledge and margin; the paper's scenarios under each",
        run=run,
        full={"seeds": SEEDS, "shields": "all"},
        quick={"seeds": 2, "shields": "all"},
        blocks={"roster": roster_table, "scenarios": scenario_table},
        minutes=4.0,
    )
)
