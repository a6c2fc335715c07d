"""Statistics of a benchmark: per cell (``summary.csv``), per world family and pooled (``summary.md``).

A cell is one (pilot, shield, world, faults) combination; :func:`summarize` also groups rows by
any other fields (per shield and world, per shield over everything). Error rows are counted
(``n_errors``) but excluded from every statistic. Rates carry a Wilson score interval, which
(unlike the normal approximation) stays inside [0, 1] and is not degenerate at 0 or n
collisions — the usual case for a good shield.
"""

from __future__ import annotations

import csv
import math
import os
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from scipy.stats import binomtest, norm

from safeteleop_gym.bench.atomic_file import replace_atomically
from safeteleop_gym.shield_info import THREAT_LEVELS

CELL_FIELDS = ("pilot", "shield", "world", "faults")
CLEARANCE_QUANTILES = (0.05, 0.25, 0.5, 0.75, 0.95)

SUMMARY_COLUMNS = (
    *CELL_FIELDS,
    "n",
    "n_errors",
    "collisions",
    "collision_rate",
    "collision_ci_low",
    "collision_ci_high",
    "collisions_per_min",
    "success_rate",
    "success_ci_low",
    "success_ci_high",
    "time_to_goal_s",
    "time_to_goal_s_median",
    "mean_speed_mps",
    "intervention_rate",
    "mean_command_deviation",
    *(f"frac_{lv}" for lv in THREAT_LEVELS),
    "min_clearance_min_m",
    *(f"min_clearance_p{round(q * 100):02d}_m" for q in CLEARANCE_QUANTILES),
    "sim_time_s",
)


def wilson_interval(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion ``k / n`` (scipy's ``binomtest``).

    .. math::
        \\frac{\\hat p + z^2/2n \\pm z\\sqrt{\\hat p(1-\\hat p)/n + z^2/4n^2}}{1 + z^2/n}

    (Wilson 1927; Brown, Cai & DasGupta 2001 recommend it over the Wald interval).

    Returns
    -------
    (low, high) : floats in [0, 1]; ``(0, 1)`` when ``n == 0``.
    """
    if n < 0 or k < 0 or k > n:
        raise ValueError(f"k, n: need 0 <= k <= n, got k={k}, n={n}")
    if n == 0:
        return 0.0, 1.0
    ci = binomtest(int(k), int(n)).proportion_ci(confidence_level=confidence, method="wilson")
    return float(ci.low), float(ci.high)


def episodes_for_bound(high: float, rate: float = 0.0, confidence: float = 0.95) -> int:
    """The fewest episodes ``n`` from which on a shield that collides in at most ``rate`` of them
    has a Wilson upper bound of at most ``high``: ``wilson(floor(rate m), m) <= high`` for every
    ``m >= n``.

    At ``rate = 0`` that is ``z^2 / (n + z^2) <= high``: 125 episodes for 3 %, 381 for 1 % (at 95 %).
    At ``rate = 0.01`` and ``high = 0.03``, 239: fewer can show the bound only with fewer
    collisions than the rate (150 episodes show 3 % only with none: one gives 3.7 %).
    """
    if not 0.0 < high < 1.0:
        raise ValueError(f"high: must lie in (0, 1), got {high!r}")
    if not 0.0 <= rate < high:
        raise ValueError(f"rate: must lie in [0, high = {high!r}), got {rate!r}")

    def meets(m: int) -> bool:
        return wilson_interval(math.floor(rate * m), m, confidence)[1] <= high

    def first_meeting(lo: int, hi: int) -> int:
        # ``lo`` fails; in (lo, hi) the bound falls with m (one run of equal floor(rate m)): the
        # first m that meets it, or ``hi`` (the next run's start) when none does.
        while hi - lo > 1:
            mid = (lo + hi) // 2
            lo, hi = (lo, mid) if meets(mid) else (mid, hi)
        return hi

    def run_start(k: int) -> int:
        # The fewest m with floor(rate m) >= k (k / rate, corrected for rounding).
        m = max(1, math.ceil(k / rate))
        while m > 1 and math.floor(rate * (m - 1)) >= k:
            m -= 1
        while math.floor(rate * m) < k:
            m += 1
        return m

    if rate == 0.0:  # one run, from 1 on: double until the bound is met, then bisect
        if meets(1):
            return 1
        hi = 2
        while not meets(hi):
            hi *= 2
        return first_meeting(hi // 2, hi)
    # At each run's start the bound jumps up (one more collision allowed), so only a run's start
    # can fail after an m that meets it. Past n_far (the normal approximation's margin of the
    # rate, four times over) no run's start fails; the last run that fails at its start tells
    # where the bound is met for good.
    z = float(norm.ppf(0.5 + confidence / 2))
    n_far = math.ceil(4 * z * z * rate * (1 - rate) / (high - rate) ** 2 + 4 * z * z / (high - rate))
    answer = 1
    for k in range(math.floor(rate * n_far) + 1):
        start = run_start(k)
        if not meets(start):
            answer = first_meeting(start, run_start(k + 1))
    return answer


def _mean(values: Iterable[Any]) -> float | None:
    v = [float(x) for x in values if x is not None and math.isfinite(float(x))]
    return float(np.mean(v)) if v else None


def _rank(order: Sequence[str] | None, value: str) -> tuple[int, str]:
    if order and value in order:
        return (order.index(value), value)
    return (len(order or ()), value)


def summarize(
    rows: Iterable[Mapping],
    order: Mapping[str, Sequence[str]] | None = None,
    by: Sequence[str] = CELL_FIELDS,
) -> list[dict]:
    """One dict per group of rows with the columns of :data:`SUMMARY_COLUMNS`.

    Parameters
    ----------
    rows : iterable of episode rows (as stored in ``episodes.jsonl``)
    order : dict, optional
        Display order per axis (``{"pilot": [...], "shield": [...], ...}``); groups are sorted by
        world, faults, pilot, shield in that order, names not listed after the listed ones,
        alphabetically (``safeteleop bench`` passes the order of its flags). Without an order
        for the shields, ``none`` (the unshielded baseline) comes first.
    by : fields of :data:`CELL_FIELDS`
        What a group shares: the cell (default), or fewer fields to pool over the rest (the
        others are then ``None``), e.g. ``("shield", "world", "faults")`` per shield and world.
    """
    order = {"shield": ("none",), **(order or {})}
    unknown = set(by) - set(CELL_FIELDS)
    if unknown:
        raise ValueError(f"by: fields must be among {CELL_FIELDS}, got {sorted(unknown)}")
    cells: dict[tuple, list[Mapping]] = {}
    for row in rows:
        values = {"pilot": row["pilot"], "shield": row["shield"], "world": row["world"]}
        values["faults"] = row.get("faults", "none")
        cell = tuple(values[f] if f in by else None for f in CELL_FIELDS)
        cells.setdefault(cell, []).append(row)

    def sort_key(cell: tuple) -> tuple:
        p, s, w, f = cell
        return (
            _rank(order.get("world"), w or ""),
            _rank(order.get("faults"), f or ""),
            _rank(order.get("pilot"), p or ""),
            _rank(order.get("shield"), s or ""),
        )

    out = []
    for cell in sorted(cells, key=sort_key):
        group = cells[cell]
        ok = [r for r in group if not r.get("error")]
        n = len(ok)
        k = sum(bool(r["collision"]) for r in ok)
        wins = sum(bool(r["success"]) for r in ok)
        lo, hi = wilson_interval(k, n)
        slo, shi = wilson_interval(wins, n)
        minutes = sum(float(r["sim_time_s"]) for r in ok) / 60.0
        events = sum(float(r.get("collisions_per_min") or 0.0) * float(r["sim_time_s"]) / 60.0 for r in ok)
        ttg = [float(r["time_to_goal_s"]) for r in ok if r.get("time_to_goal_s") is not None]
        clear = np.array([float(r["min_clearance_m"]) for r in ok if r.get("min_clearance_m") is not None])
        s: dict[str, Any] = dict(zip(CELL_FIELDS, cell, strict=True))
        s.update(
            n=n,
            n_errors=len(group) - n,
            collisions=k,
            collision_rate=k / n if n else None,
            collision_ci_low=lo,
            collision_ci_high=hi,
            collisions_per_min=round(events) / minutes if minutes > 0 else None,
            success_rate=wins / n if n else None,
            success_ci_low=slo,
            success_ci_high=shi,
            time_to_goal_s=float(np.mean(ttg)) if ttg else None,
            time_to_goal_s_median=float(np.median(ttg)) if ttg else None,
            mean_speed_mps=_mean(r.get("mean_speed_mps") for r in ok),
            intervention_rate=_mean(r.get("intervention_rate") for r in ok),
            mean_command_deviation=_mean(r.get("mean_command_deviation") for r in ok),
            min_clearance_min_m=float(clear.min()) if clear.size else None,
            sim_time_s=_mean(r.get("sim_time_s") for r in ok),
        )
        for lv in THREAT_LEVELS:
            s[f"frac_{lv}"] = _mean(r.get(f"frac_{lv}") for r in ok)
        for q in CLEARANCE_QUANTILES:
            s[f"min_clearance_p{round(q * 100):02d}_m"] = float(np.quantile(clear, q)) if clear.size else None
        out.append(s)
    return out


def write_csv(path: str | os.PathLike, cells: Sequence[Mapping]) -> Path:
    """``summary.csv``: one line per cell, the columns of :data:`SUMMARY_COLUMNS`; empty = no value."""

    def write(tmp: Path) -> None:
        with tmp.open("w", newline="", encoding="utf-8") as f:
            w = csv.DictWriter(f, fieldnames=SUMMARY_COLUMNS, extrasaction="ignore")
            w.writeheader()
            for c in cells:
                w.writerow({k: ("" if c.get(k) is None else c[k]) for k in SUMMARY_COLUMNS})

    return replace_atomically(path, write)


def _pct(x: float | None) -> str:
    return "–" if x is None else f"{100 * x:.0f}"


def _num(x: float | None, fmt: str = ".2f") -> str:
    return "–" if x is None else format(x, fmt)


def _rate(c: Mapping, what: str = "collision") -> str:
    if not c["n"]:
        return "–"
    return f"{_pct(c[f'{what}_rate'])} [{_pct(c[f'{what}_ci_low'])}–{_pct(c[f'{what}_ci_high'])}]"


def _table(header: Sequence[str], lines: Sequence[Sequence[str]], right_from: int) -> list[str]:
    align = ["---" if i < right_from else "---:" for i in range(len(header))]
    return [
        "| " + " | ".join(header) + " |",
        "|" + "|".join(align) + "|",
        *("| " + " | ".join(line) + " |" for line in lines),
    ]


def family_table(rows: Sequence[Mapping], order: Mapping[str, Sequence[str]] | None = None) -> list[str]:
    """Markdown lines: collision rate in % [Wilson 95 %] per shield (rows) and world (columns),
    with every world and pilot pooled in the last column; ``n`` episodes per entry below."""
    per_world = summarize(rows, order, by=("shield", "world", "faults"))
    pooled = summarize(rows, order, by=("shield", "faults"))
    worlds = list(dict.fromkeys(c["world"] for c in per_world))
    many_faults = len({c["faults"] for c in pooled}) > 1
    index = {(c["shield"], c["world"], c["faults"]): c for c in per_world}
    lines = []
    for c in pooled:
        label = [c["shield"], *([c["faults"]] if many_faults else [])]
        cols = [_rate(index[key]) if (key := (c["shield"], w, c["faults"])) in index else "" for w in worlds]
        lines.append([*label, *cols, f"**{_rate(c)}**"])
    n_world = {w: max(c["n"] for c in per_world if c["world"] == w) for w in worlds}
    n_all = max((c["n"] for c in pooled), default=0)
    head = ["shield", *(["faults"] if many_faults else []), *(f"{w} (n={n_world[w]})" for w in worlds)]
    return _table([*head, f"all (n={n_all})"], lines, right_from=len(head) - len(worlds))


def pilot_table(rows: Sequence[Mapping], order: Mapping[str, Sequence[str]] | None = None) -> list[str]:
    """Markdown lines: collision rate in % [Wilson 95 %] per pilot (rows) and shield (columns),
    every world pooled; ``n`` episodes per entry in the pilot column."""
    cells = summarize(rows, order, by=("pilot", "shield", "faults"))
    shields = list(dict.fromkeys(c["shield"] for c in cells))
    many_faults = len({c["faults"] for c in cells}) > 1
    by_pilot: dict[tuple[str, str], dict[str, Mapping]] = {}
    for c in cells:
        by_pilot.setdefault((c["pilot"], c["faults"]), {})[c["shield"]] = c
    lines = []
    for (pilot, faults), here in by_pilot.items():
        n = max(c["n"] for c in here.values())
        label = [f"{pilot} (n={n})", *([faults] if many_faults else [])]
        lines.append([*label, *(_rate(here[s]) if s in here else "" for s in shields)])
    head = ["pilot", *(["faults"] if many_faults else [])]
    return _table([*head, *shields], lines, right_from=len(head))


def pooled_table(rows: Sequence[Mapping], order: Mapping[str, Sequence[str]] | None = None) -> list[str]:
    """Markdown lines: per shield over every world and pilot, the collision and success rates with
    their intervals, mean speed, time to goal and how often the shield intervened."""
    pooled = summarize(rows, order, by=("shield", "faults"))
    many_faults = len({c["faults"] for c in pooled}) > 1
    lines = []
    for c in pooled:
        success = _rate(c, "success") if c["n"] else "–"
        lines.append(
            [
                c["shield"],
                *([c["faults"]] if many_faults else []),
                f"{c['n']}" + (f" (+{c['n_errors']} err)" if c["n_errors"] else ""),
                str(c["collisions"]),
                _rate(c),
                success,
                _num(c["mean_speed_mps"]),
                _num(c["time_to_goal_s"], ".1f"),
                _pct(c["intervention_rate"]),
            ]
        )
    head = ["shield", *(["faults"] if many_faults else []), "n", "collisions", "collision %", "success %"]
    head += ["speed m/s", "time to goal s", "interv. %"]
    return _table(head, lines, right_from=2 if many_faults else 1)


def markdown(
    cells: Sequence[Mapping],
    title: str = "Benchmark summary",
    notes: Sequence[str] = (),
    rows: Sequence[Mapping] | None = None,
    order: Mapping[str, Sequence[str]] | None = None,
) -> str:
    """A readable report: with ``rows``, collision rates per shield and world family and pooled;
    then collision rates pivoted by shield per world and pilot, then every statistic per cell."""
    out = [f"# {title}", ""]
    n_total = sum(c["n"] for c in cells)
    n_err = sum(c["n_errors"] for c in cells)
    errors = f", {n_err} error rows (excluded)" if n_err else ""
    out += [
        f"{n_total} episodes in {len(cells)} cells{errors}. "
        "Collision rate in % with its Wilson 95 % interval.",
        "",
    ]
    out += [f"- {note}" for note in notes]
    if notes:
        out.append("")
    if rows:
        out += ["## Collision rate (%) by world family, every pilot pooled", ""]
        out += family_table(rows, order)
        out += ["", "## Every world and pilot pooled, per shield", ""]
        out += pooled_table(rows, order)
        out.append("")
    shields = list(dict.fromkeys(c["shield"] for c in cells))
    many_faults = len({c["faults"] for c in cells}) > 1
    rows: dict[tuple, dict[str, Mapping]] = {}
    for c in cells:
        rows.setdefault((c["world"], c["faults"], c["pilot"]), {})[c["shield"]] = c
    head = ["world", *(["faults"] if many_faults else []), "pilot", *shields]
    lines = []
    for (w, f, p), by_shield in rows.items():
        lines.append(
            [
                w,
                *([f] if many_faults else []),
                p,
                *(_rate(by_shield[s]) if s in by_shield else "" for s in shields),
            ]
        )
    out += ["## Collision rate (%) by shield", ""]
    out += _table(head, lines, right_from=len(head) - len(shields))
    out += [
        "",
        "## Every cell",
        "",
        "n: episodes; success and intervention in %; time to goal (mean over successes) and "
        "sim time in s; speed in m/s; clearance (minimum per episode, m) as p5 / median / p95; "
        "levels: % of steps at slow / stop / evasive.",
        "",
    ]
    head = [
        "world",
        *(["faults"] if many_faults else []),
        "pilot",
        "shield",
        "n",
        "collision %",
        "coll./min",
        "success %",
        "time to goal",
        "speed",
        "interv. %",
        "clearance",
        "slow/stop/evasive",
    ]
    lines = []
    for c in cells:
        clearance = "/".join(_num(c.get(f"min_clearance_p{q}_m")) for q in ("05", "50", "95"))
        levels = "/".join(_pct(c.get(f"frac_{lv}")) for lv in ("slow", "stop", "evasive"))
        lines.append(
            [
                c["world"],
                *([c["faults"]] if many_faults else []),
                c["pilot"],
                c["shield"],
                f"{c['n']}" + (f" (+{c['n_errors']} err)" if c["n_errors"] else ""),
                _rate(c),
                _num(c["collisions_per_min"]),
                _pct(c["success_rate"]),
                _num(c["time_to_goal_s"], ".1f"),
                _num(c["mean_speed_mps"]),
                _pct(c["intervention_rate"]),
                clearance,
                levels,
            ]
        )
    out += _table(head, lines, right_from=4 if many_faults else 3)
    return "\n".join(out) + "\n"


def write_markdown(path: str | os.PathLike, cells: Sequence[Mapping], **kw: Any) -> Path:
    """``summary.md``: :func:`markdown` written to ``path``."""
    text = markdown(cells, **kw)
    return replace_atomically(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))
