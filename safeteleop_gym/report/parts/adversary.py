"""Part ``adversary``: the shipped red team (``adversarial-ppo``) against every shield, on test seeds.

Runs ``safeteleop bench --pilots adversarial-ppo --shields fastslam-guard,fastslam,px4,oracle,none
--split test`` over every world family into ``runs/report/adversary-<source hash>`` (resumable; a
code or model change starts a new one) and keeps the collision rate per shield and family with
Wilson 95 % intervals, each shield pooled, and which model and code flew it (every benchmark row
records the pilot's SHA-256 and the code version).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from safeteleop_gym.report.markdown import Results
from safeteleop_gym.report.part import Part, Where, register_part
from safeteleop_gym.report.parts.headline import (
    ADVERSARY,
    _bench,
    _rows,
    _timing,
    family_table,
    pivot,
    pooled,
    shield_table,
)

SHIELDS = ("fastslam-guard", "fastslam", "px4", "oracle", "none")
"""The shield it was trained against first, then the paper's, the baselines and no shield."""
QUICK_MATRIX = ["--worlds", "forest,clutter", "--episodes", "1", "--shields", "fastslam-guard,none"]


def bench_argv(episodes: int) -> list[str]:
    """The matrix flags of the full run (the command docs/benchmark.md gives)."""
    from safeteleop_gym.worlds.families import FAMILIES

    return [
        "--pilots",
        ADVERSARY,
        "--shields",
        ",".join(SHIELDS),
        "--worlds",
        ",".join(f.preset for f in FAMILIES.values()),
        "--split",
        "test",
        "--episodes",
        str(episodes),
    ]


def run_adversary(settings: Mapping[str, Any], where: Where) -> dict[str, Any]:
    from safeteleop_gym.report.provenance import source_sha256

    quick = settings["quick"]
    out = where.work / f"adversary-{source_sha256()[:12]}{'-quick' if quick else ''}"
    matrix = (
        ["--pilots", ADVERSARY, "--split", "test", *QUICK_MATRIX]
        if quick
        else bench_argv(settings["episodes"])
    )
    order = _bench(["--out", str(out), "--no-progress", "--no-plots", *matrix])
    rows = _rows(out)
    return {
        "out": str(out),
        "episodes": len(rows),
        "matrix": {"pilot": order["pilot"], "shield": order["shield"], "world": order["world"]},
        "model_sha256": sorted({r.get("pilot_sha256") for r in rows if r.get("pilot_sha256")}),
        "code_version": sorted({r.get("code_version") for r in rows if r.get("code_version")}),
        "world_seeds": [min(r["world_seed"] for r in rows), max(r["world_seed"] for r in rows)],
        "pooled": pooled(rows, order["shield"]),
        "families": pivot(rows, "world", order),
        "bench": _timing(out, rows),
    }


def families(results: Results) -> str:
    """Collision % [Wilson 95 %] of the adversary per shield (rows) and family (columns)."""
    return family_table(results["adversary"]["values"])


def pooled_table(results: Results) -> str:
    """Per shield over every family: collision, goal, speed, time to goal, interventions."""
    return shield_table(results["adversary"]["values"])


register_part(
    Part(
        name="adversary",
        summary="adversarial-ppo against every shield on test seeds of every family",
        run=run_adversary,
        full={"quick": False, "episodes": 10},
        quick={"quick": True, "episodes": 1},
        blocks={"families": families, "pooled": pooled_table},
        minutes=12.0,
    )
)
