"""Learning curves: the per-episode training rows as CSV, and plots of one run or several side by side.

A curve is a list of rows (dicts) as :class:`agents.training.monitor.CurveCallback` collects them:
``timesteps``, ``episode``, ``wall_time_s`` and the :data:`agents.training.monitor.EPISODE_FIELDS`.
The plots show running means over a window of episodes against environment steps.
"""

from __future__ import annotations

import csv
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

PANELS = (
    ("return", "shaped return"),
    ("collision", "collision rate"),
    ("success", "goal rate"),
    ("mean_speed_mps", "mean speed (m/s)"),
)
"""(row field, axis label) of each panel of a learning-curve plot."""


def write_curve(rows: Sequence[Mapping[str, Any]], path: str | os.PathLike) -> Path:
    """Write the rows as CSV (columns: the union of the rows' keys, first-seen order)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fields: list[str] = []
    for row in rows:
        fields.extend(k for k in row if k not in fields)
    with path.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=fields)
        writer.writeheader()
        for row in rows:
            writer.writerow({k: _cell(row.get(k)) for k in fields})
    return path


def _cell(value: Any) -> Any:
    if isinstance(value, (bool, np.bool_)):
        return int(value)
    if isinstance(value, float):
        return f"{value:.6g}"
    return "" if value is None else value


def read_curve(path: str | os.PathLike) -> list[dict[str, Any]]:
    """Read a curve written by :func:`write_curve`; every number as a float (empty: NaN), a name
    (``world_name``) as it was written."""
    with Path(path).open(newline="") as f:
        return [{k: _read_cell(v) for k, v in row.items()} for row in csv.DictReader(f)]


def _read_cell(text: str) -> float | str:
    if text == "":
        return math.nan
    try:
        return float(text)
    except ValueError:
        return text


def running_mean(values: Sequence[float], window: int) -> np.ndarray:
    """Mean of the last ``window`` values at each index (fewer at the start), NaNs skipped."""
    x = np.asarray(values, dtype=np.float64)
    out = np.full(x.shape, np.nan)
    for i in range(x.size):
        chunk = x[max(0, i + 1 - window) : i + 1]
        chunk = chunk[np.isfinite(chunk)]
        if chunk.size:
            out[i] = chunk.mean()
    return out


def plot_curves(
    curves: Mapping[str, Sequence[Mapping[str, Any]]],
    path: str | os.PathLike,
    window: int = 50,
    title: str | None = None,
    marks: Sequence[float] = (),
) -> Path:
    """Plot one or more learning curves (label -> rows) in four panels; write a PNG.

    Panels: shaped return, collision rate, goal rate and mean speed, each a running mean over
    ``window`` episodes, against environment steps. Several curves share the axes, so a shielded
    and an unshielded run of the same reward can be read side by side. ``marks`` draws a dashed
    vertical line at each of those steps (the checkpoint that was shipped).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(10, 6.5), sharex=True)
    for (field, label), ax in zip(PANELS, axes.ravel(), strict=True):
        for name, rows in curves.items():
            if not rows:
                continue
            steps = [float(r["timesteps"]) for r in rows]
            ax.plot(steps, running_mean([float(r.get(field, math.nan)) for r in rows], window), label=name)
        for step in marks:
            ax.axvline(step, color="0.4", linestyle="--", linewidth=1)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        if field in ("collision", "success"):
            ax.set_ylim(-0.02, 1.02)
    for ax in axes[1]:
        ax.set_xlabel("environment steps")
    if len(curves) > 1:
        axes[0, 0].legend(fontsize=8)
    fig.suptitle(title or f"learning curve (running mean over {window} episodes)")
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def curve_table(
    rows: Sequence[Mapping[str, Any]], points: int = 6, window: int = 50
) -> list[dict[str, float]]:
    """A few evenly spaced points of the running means, for a Markdown table in a model card."""
    if not rows:
        return []
    idx = np.unique(np.linspace(0, len(rows) - 1, points).round().astype(int))
    out = []
    means = {f: running_mean([float(r.get(f, math.nan)) for r in rows], window) for f, _ in PANELS}
    for i in idx:
        entry = {"timesteps": float(rows[i]["timesteps"]), "episode": float(i)}
        entry.update({f: float(means[f][i]) for f, _ in PANELS})
        out.append(entry)
    return out
