"""Part ``threat-model``: the decision block's braking-derived thresholds (``docs/shield.md``).

The figures follow from the default vehicle and :class:`~shields.decision.config.DecisionConfig`
alone (no flight): the braking distance ``B(v)``, the stopping distance ``D(v) = v L + B(v)``,
the TTC thresholds of Fig. 5 at a few speeds, the speed allowed at a few obstacle distances, and
the derived TH and ``a``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from safeteleop_gym.report.markdown import Results, format_value
from safeteleop_gym.report.part import Part, Where, register_part

SPEEDS = (1.0, 2.0, 3.0, 5.0)
DISTANCES = (1.5, 2.0, 3.0, 4.0)


def run(settings: Mapping[str, Any], where: Where) -> dict[str, Any]:
    from shields.decision.config import DecisionConfig

    config = DecisionConfig()
    c = config.classifier
    rows = []
    for v in settings["speeds"]:
        t_evasive, t_stop, t_slow = c.thresholds(v)
        rows.append(
            {
                "speed_mps": v,
                "braking_m": config.vehicle.braking_distance(v),
                "stopping_m": c.stopping.distance(v),
                "t_evasive_s": t_evasive,
                "t_stop_s": t_stop,
                "t_slow_s": t_slow,
                "stop_distance_m": c.stop_distance(v),
            }
        )
    return {
        "hull_radius_m": config.hull_radius,
        "margin_m": config.margin,
        "slow_horizon_s": config.slow_horizon,
        "velocity_time_constant_s": config.vehicle.velocity_time_constant,
        "rows": rows,
        "allowed": [{"distance_m": d, "speed_mps": c.allowed_speed(d)} for d in settings["distances"]],
        "zero_within_m": config.hull_radius + config.margin,
        "full_speed_from_m": c.stop_distance(config.max_speed),
        "unknown_threshold_m": config.unknown_threshold,
        "visibility_m": config.visibility,
        "square_side_m": config.square_side,
    }


def thresholds_table(results: Results) -> str:
    values = results["threat-model"]["values"]
    lines = [
        "| v (m/s) | B(v) (m) | D(v) (m) | T_evasive (s) | T_stop (s) | T_slow (s) "
        "| stop distance r + m + D (m) |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in values["rows"]:
        cells = [f"{r['speed_mps']:g}"] + [
            format_value(r[k])
            for k in ("braking_m", "stopping_m", "t_evasive_s", "t_stop_s", "t_slow_s", "stop_distance_m")
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def allowed_speeds(results: Results) -> str:
    values = results["threat-model"]["values"]
    pairs = ", ".join(
        f"{format_value(a['speed_mps'])} m/s at {a['distance_m']:g} m" for a in values["allowed"]
    )
    return (
        f"0 within {format_value(values['zero_within_m'])} m, {pairs}, full speed from "
        f"{format_value(values['full_speed_from_m'])} m."
    )


register_part(
    Part(
        name="threat-model",
        summary="the decision block's braking-derived thresholds",
        run=run,
        full={"speeds": SPEEDS, "distances": DISTANCES},
        quick={"speeds": SPEEDS, "distances": DISTANCES},
        blocks={"thresholds": thresholds_table, "allowed": allowed_speeds},
        minutes=0.01,
    )
)
