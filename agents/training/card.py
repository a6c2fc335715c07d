"""Model cards: a Markdown page per trained pilot, written from the training record.

The card says how to reproduce the model (the command, steps, seed, versions), what it cost (wall
time, speed), what it learned (the learning curve) and how it flies (evaluation against each shield,
beside the scripted pilots where they were measured, and how its collisions happened). A record may
carry ``notes`` (Markdown) that the card prints under "Findings".
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

PURPOSE = {
    "reckless": (
        "A deliberately reckless operator: rewarded for progress to the goal and for reaching it fast, "
        "never penalised for a collision (a collision only ends the episode). A stress test for a "
        "shield: it flies fast and straight at whatever lies on the way."
    ),
    "adversarial": (
        "A red team against a shield: rewarded for collisions, for each new closest approach to an "
        "obstacle (near misses) and a little for speed. What it learns to do is a list of the "
        "shield's failures."
    ),
    "task": "A pilot trained on the environment's own reward (progress and a goal bonus).",
}


def _pct(x: Any) -> str:
    return "n/a" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{100 * x:.0f} %"


def _num(x: Any, fmt: str = ".2f") -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "n/a"
    return format(x, fmt)


def _ci(ci: Any) -> str:
    if not ci or any(c is None or (isinstance(c, float) and not math.isfinite(c)) for c in ci):
        return ""
    return f" [{100 * ci[0]:.0f}, {100 * ci[1]:.0f}]"


def _world_list(cfg: Mapping[str, Any]) -> list[str]:
    worlds = cfg.get("worlds") or [cfg.get("world", "?")]  # records before the families name one
    return [str(w) for w in worlds]


def _worlds(cfg: Mapping[str, Any]) -> str:
    return ", ".join(f"`{w}`" for w in _world_list(cfg))


def _seeds(split: Any) -> str:
    if isinstance(split, Mapping) and "first" in split:
        return f"{split['first']}-{split['first'] + split['size'] - 1}"
    return "(not recorded)"


def eval_table(rows: Mapping[str, Mapping[str, Any]], label: str = "pilot / shield") -> list[str]:
    """A Markdown table of :func:`agents.training.evaluate.summarize` results (label -> summary)."""
    lines = [
        f"| {label} | episodes | collision (95 % CI) | goal (95 % CI) | mean speed m/s | "
        "mean min clearance m | intervention rate | time to goal s |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for label, s in rows.items():
        lines.append(
            f"| {label} | {s['episodes']} | {_pct(s['collision_rate'])}{_ci(s.get('collision_ci95'))} | "
            f"{_pct(s['success_rate'])}{_ci(s.get('success_ci95'))} | {_num(s['mean_speed_mps'])} | "
            f"{_num(s['mean_min_clearance_m'])} | {_pct(s['intervention_rate'])} | "
            f"{_num(s['mean_time_to_goal_s'], '.1f')} |"
        )
    return lines


def impact_table(rows: Mapping[str, Mapping[str, Any]]) -> list[str]:
    """A Markdown table of :func:`agents.training.evaluate.describe_impacts` (label -> impacts)."""

    def counts(d: Mapping[str, int] | None) -> str:
        return ", ".join(f"{k} {v}" for k, v in (d or {}).items()) or "-"

    lines = [
        "| pilot / shield | collisions | where | what was hit | speed at impact m/s | vertical m/s | "
        "height m | angle to nearest sonar axis deg | shield level the step before | "
        "map cell ahead the step before | most severe level in the last 1 s | mean time s |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for label, m in rows.items():
        if not m or not m.get("collisions"):
            lines.append(f"| {label} | 0 | | | | | | | | | | |")
            continue
        lines.append(
            f"| {label} | {m['collisions']} | {counts(m.get('world'))} | {counts(m.get('obstacle'))} | "
            f"{_num(m['mean_impact_speed_mps'])} | "
            f"{_num(m['mean_abs_vz_mps'])} | {_num(m.get('mean_altitude_m'))} | "
            f"{_num(m['mean_sonar_offset_deg'], '.0f')} | {counts(m['level_before_impact'])} | "
            f"{counts(m['cell_before_impact'])} | {counts(m['worst_level_last_1s'])} | "
            f"{_num(m['mean_time_s'], '.1f')} |"
        )
    return lines


def _selection_lines(selection: Mapping[str, Any] | None) -> list[str]:
    if not selection:
        return []
    metric = selection["metric"]
    lo, hi = selection["seeds"]
    what = f"{metric} rate"
    worlds = ", ".join(f"`{w}`" for w in selection.get("worlds") or ())
    lines = [
        "## Checkpoint selection",
        "",
        f"The shipped model is the checkpoint at **{selection['chosen_steps']:,} steps**: of the checkpoints "
        f"SB3's `EvalCallback` evaluated every {selection.get('every') or '?'} steps, the one with the "
        f"highest {what} over {selection['episodes']} episodes (worlds {worlds} in turn) on held-out "
        f"train world seeds {lo}-{hi}, which training never flew (training: "
        f"{selection.get('train_seeds', '?')}; the evaluation below flies the test split). Every "
        "checkpoint flew the same episodes. Its place is the dashed line on the learning curve.",
        "",
        f"| checkpoint (steps) | {what} |",
        "|---|---|",
    ]
    for c in selection["candidates"]:
        chosen = " (shipped)" if c["steps"] == selection["chosen_steps"] else ""
        lines.append(f"| {c['steps']:,}{chosen} | {_pct(c[metric])} |")
    return [*lines, ""]


def write_card(record: Mapping[str, Any], path: str | os.PathLike) -> Path:
    """Write the model card of a training ``record`` (see :func:`agents.training.train.train`)."""
    cfg = record["config"]
    name = record["name"]
    hours = record["train_time_s"] / 60.0
    lines = [
        f"# Model card: {name}",
        "",
        PURPOSE.get(cfg["reward"], ""),
        "",
        "```python",
        "from agents import make_pilot",
        f'pilot = make_pilot("{name}")   # loads {record["model_file"]}; no training',
        "```",
        "",
        "## Training",
        "",
        "```",
        record.get("command") or "(not recorded)",
        "```",
        "",
        "| | |",
        "|---|---|",
        f"| algorithm | PPO (Stable-Baselines3 {record['versions'].get('stable_baselines3', '?')}), "
        "MlpPolicy, "
        f"separate policy and value networks {list(cfg['net_arch'])}, tanh, symlog input scaling |",
        f"| environment | `SafeTeleop/Quadrotor-v0`, worlds {_worlds(cfg)} in turn, train world seeds "
        f"{_seeds(cfg.get('train_seeds'))}, task `goal`, sensors `paper-sim`, "
        f"episodes of at most {cfg['max_episode_steps']} steps ({cfg['max_episode_steps'] * 0.05:g} s) |",
        f"| shield while training | `{cfg['shield']}` |",
        f"| reward | `{cfg['reward']}` {dict(cfg.get('reward_kwargs') or {}) or '(default weights)'} |",
        f"| steps | {record['timesteps']:,} over {cfg['n_envs']} environments ({record['train_episodes']} "
        f"episodes, {record['train_collision_episodes']} ended in a collision) |",
        f"| seed | {cfg['seed']} |",
        f"| PPO | n_steps {cfg.get('n_steps') or 'auto'}, batch {cfg['batch_size']}, "
        f"epochs {cfg['n_epochs']}, "
        f"lr {cfg['learning_rate']:g}, gamma {cfg['gamma']:g}, GAE lambda {cfg['gae_lambda']:g}, clip "
        f"{cfg['clip_range']:g}, entropy {cfg['ent_coef']:g}, initial log std {cfg['log_std_init']:g} |",
        f"| training time | {record['train_time_s']:.0f} s ({hours:.1f} min) wall, "
        f"{record['steps_per_s']:.0f} steps/s, CPU |",
        f"| model file | `{record['model_file']}`, {record['model_bytes'] / 1e6:.2f} MB |",
        f"| versions | {', '.join(f'{k} {v}' for k, v in record['versions'].items())} |",
        "",
        *_selection_lines(record.get("selection")),
        "## Learning curve",
        "",
        f"![learning curve]({record['curve_png']})",
        "",
        f"Per-episode data: `{record['curve_csv']}` (running means over 50 episodes below).",
        "",
    ]
    table = record.get("curve_table")
    if table:
        lines += [
            "| steps | shaped return | collision rate | goal rate | mean speed m/s |",
            "|---|---|---|---|---|",
        ]
        lines += [
            f"| {int(p['timesteps']):,} | {_num(p['return'])} | {_pct(p['collision'])} | "
            f"{_pct(p['success'])} | {_num(p['mean_speed_mps'])} |"
            for p in table
        ]
        lines.append("")
    evaluation = record.get("evaluation") or {}
    if evaluation:
        first = next(iter(evaluation.values()))["summary"]["episodes"]
        mode = next(iter(evaluation.values())).get("mode", "mean")
        how = (
            "its policy's mean action (deterministic)"
            if mode == "mean"
            else "actions sampled from its policy's Gaussian with the pilot's seeded generator (as it "
            "was trained; the same seed flies the same episode)"
        )
        lines += [
            "## Evaluation",
            "",
            f'`make_pilot("{name}")` acts with {how}. Worlds {_worlds(cfg)}, test world seeds '
            f'0-{first // max(1, len(_world_list(cfg))) - 1} of each (`split="test"`), and the benchmark\'s '
            "pilot seeds (`safeteleop bench --split test` with the same pilots, shields and worlds flies "
            f"the same episodes), at most {cfg['max_episode_steps'] * 0.05:g} s "
            "each. Rates with Wilson 95 % intervals. The row marked *(other mode)* is the same policy "
            "acting the other way. Measured with code "
            f"{(record.get('evaluated_with') or record['versions']).get('code', 'of unknown version')}: "
            "a change to a shield or the simulator changes these numbers.",
            "",
        ]
        rows: dict[str, Any] = {}
        impacts: dict[str, Any] = {}
        for shield, e in evaluation.items():
            label = f"**{name}** / {shield}"
            rows[label], impacts[label] = e["summary"], e.get("impacts")
            if "other" in e:
                label = f"{name} / {shield} *(other mode: {e['other']['mode']})*"
                rows[label], impacts[label] = e["other"]["summary"], e["other"].get("impacts")
        for label, summary in (record.get("baselines") or {}).items():
            rows[label], impacts[label] = summary, summary.get("impacts")
        lines += eval_table(rows)
        for shield, e in evaluation.items():
            if len(e.get("by_world") or {}) > 1:
                lines += ["", f"Per world, **{name}** / {shield}:", ""]
                lines += eval_table(e["by_world"], label="world")
        lines += [
            "",
            "### How the collisions happened",
            "",
            "Averages over each pilot's collision episodes, at the first contact.",
            "",
        ]
        lines += impact_table(impacts)
        lines.append("")
    if record.get("notes"):
        lines += ["## Findings", "", str(record["notes"]).strip(), ""]
    lines += [
        "## Limits",
        "",
        "- Trained and evaluated in simulation only, with the `paper-sim` sensor preset (26 observation "
        "entries); the pilot refuses observations of another size.",
        "- The policy sees only the observation (sonars, altitude, attitude, velocity, goal vector, last "
        "action), not the map or the shield's state.",
        "- Numbers are for the seeds above; other worlds and seeds will differ.",
        "",
    ]
    path = Path(path)
    path.write_text("\n".join(lines))
    return path
