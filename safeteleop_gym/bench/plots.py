"""Figures of a benchmark (matplotlib, Agg backend: no display needed).

- ``collision_rate.png``: collision rate per world family and shield, every pilot pooled, with
  Wilson 95 % intervals, and every world pooled (rows: fault profiles).
- ``collision_rate_by_pilot.png``: collision rate per pilot and shield with Wilson 95 % intervals,
  one panel per world (rows: fault profiles).
- ``clearance.png``: histograms of the per-episode minimum clearance, per shield, one panel per world.
- ``trajectory.png``: every world of the run seen from above, as it stands at flight height, with
  example flights and, where the shield keeps one, its map at flight altitude.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (after choosing the backend)
import numpy as np  # noqa: E402
from matplotlib.colors import ListedColormap  # noqa: E402
from matplotlib.patches import Circle, Polygon, Rectangle  # noqa: E402

from safeteleop_gym.bench.atomic_file import replace_atomically  # noqa: E402
from safeteleop_gym.bench.summary import summarize  # noqa: E402

_SHIELD_COLORS = {
    "none": "#7f7f7f",
    "reactive": "#ff7f0e",
    "px4": "#9467bd",
    "fastslam": "#1f77b4",
    "fastslam-guard": "#17becf",
    "oracle": "#2ca02c",
}
_LEVEL_COLORS = {"none": "#1f77b4", "slow": "#e6b000", "stop": "#d62728", "evasive": "#9400d3"}


def _color(shield: str, i: int) -> str:
    return _SHIELD_COLORS.get(shield, f"C{(i + 5) % 10}")


def _ordered(values, order=()) -> list[str]:
    vals = list(dict.fromkeys(values))
    return sorted(vals, key=lambda v: (order.index(v) if v in order else len(order), vals.index(v)))


def _grid(n: int) -> tuple[int, int]:
    """Rows and columns for ``n`` panels: at most 2 columns, so each panel stays readable."""
    cols = 1 if n == 1 else 2
    return (n + cols - 1) // cols, cols


def plot_family_rates(
    rows: Sequence[Mapping], path: str | os.PathLike, order: Mapping[str, Sequence[str]] | None = None
) -> Path:
    """Bars: collision rate per world (family) and shield, every pilot pooled; whiskers: Wilson 95 %.

    The last group pools every world. One panel per fault profile.
    """
    per_world = summarize(rows, order, by=("shield", "world", "faults"))
    pooled = summarize(rows, order, by=("shield", "faults"))
    worlds = _ordered(c["world"] for c in per_world)
    faults = _ordered(c["faults"] for c in pooled)
    shields = _ordered(c["shield"] for c in pooled)
    groups = [*worlds, "all worlds"]
    index = {(c["shield"], c["world"], c["faults"]): c for c in per_world}
    index |= {(c["shield"], "all worlds", c["faults"]): c for c in pooled}
    width = 0.8 / max(len(shields), 1)
    fig, axes = plt.subplots(
        len(faults),
        1,
        squeeze=False,
        figsize=(max(6.0, 1.1 * len(groups) * len(shields) / 3 + 2), 3.6 * len(faults)),
    )
    for ax, f in zip(axes[:, 0], faults, strict=True):
        for i, sh in enumerate(shields):
            xs, ys, err = [], [], [[], []]
            for j, g in enumerate(groups):
                c = index.get((sh, g, f))
                if c is None or not c["n"]:
                    continue
                xs.append(j + (i - (len(shields) - 1) / 2) * width)
                ys.append(100 * c["collision_rate"])
                err[0].append(100 * (c["collision_rate"] - c["collision_ci_low"]))
                err[1].append(100 * (c["collision_ci_high"] - c["collision_rate"]))
            ax.bar(xs, ys, width * 0.9, yerr=err, capsize=2, color=_color(sh, i), label=sh, ecolor="0.2")
        ax.set_xticks(range(len(groups)), groups)
        ax.set_ylim(0, 100)
        ax.set_ylabel("collision rate, %")
        ax.grid(axis="y", alpha=0.3)
        ax.set_title("every pilot pooled" + (f"; faults {f}" if len(faults) > 1 else ""), fontsize=10)
        ax.axvline(len(worlds) - 0.5, color="0.6", lw=0.8)
    axes[0, 0].legend(
        ncol=len(shields), fontsize=8, loc="upper right", title="shield (whiskers: Wilson 95 %)"
    )
    fig.tight_layout()
    path = Path(path)
    replace_atomically(path, lambda tmp: fig.savefig(tmp, dpi=110))
    plt.close(fig)
    return path


def plot_collision_rates(cells: Sequence[Mapping], path: str | os.PathLike) -> Path:
    """Collision rate (points) and Wilson 95 % interval (bars) per pilot, one colour per shield.

    One panel per world (and fault profile, when there are several).
    """
    worlds = _ordered(c["world"] for c in cells)
    faults = _ordered(c["faults"] for c in cells)
    shields = _ordered(c["shield"] for c in cells)
    pilots = _ordered(c["pilot"] for c in cells)
    panels = [(w, f) for f in faults for w in worlds]
    nrows, ncols = _grid(len(panels))
    width = max(4.5, 0.35 * len(pilots) * len(shields) + 1.5)
    fig, axes = plt.subplots(
        nrows, ncols, squeeze=False, sharey=True, figsize=(width * ncols, 3.3 * nrows + 0.7)
    )
    step = 0.8 / max(len(shields), 1)
    index = {(c["pilot"], c["shield"], c["world"], c["faults"]): c for c in cells}
    for k, ax in enumerate(axes.flat):
        if k >= len(panels):
            ax.set_visible(False)
            continue
        w, f = panels[k]
        for i, s in enumerate(shields):
            xs, ys, lo, hi = [], [], [], []
            for j, p in enumerate(pilots):
                c = index.get((p, s, w, f))
                if c is None or not c["n"]:
                    continue
                xs.append(j + (i - (len(shields) - 1) / 2) * step)
                ys.append(100 * c["collision_rate"])
                lo.append(100 * (c["collision_rate"] - c["collision_ci_low"]))
                hi.append(100 * (c["collision_ci_high"] - c["collision_rate"]))
            if xs:
                ax.errorbar(
                    xs,
                    ys,
                    yerr=[lo, hi],
                    fmt="o",
                    ms=4,
                    capsize=2,
                    color=_color(s, i),
                    label=s if k == 0 else None,
                )
        ax.set_xticks(range(len(pilots)), pilots, rotation=20, ha="right")
        ax.set_xlim(-0.6, len(pilots) - 0.4)
        ax.set_ylim(-3, 103)
        ax.grid(axis="y", alpha=0.3)
        ax.set_title(w if len(faults) == 1 else f"{w}, faults {f}")
        if k % ncols == 0:
            ax.set_ylabel("collision rate, %")
    fig.legend(
        loc="upper center",
        ncol=len(shields),
        frameon=False,
        title="shield (points: rate; bars: Wilson 95 % interval)",
    )
    fig.tight_layout(rect=(0, 0, 1, 1 - 0.75 / (3.3 * nrows + 0.7)))
    path = Path(path)
    replace_atomically(path, lambda tmp: fig.savefig(tmp, dpi=110))
    plt.close(fig)
    return path


def plot_clearance(rows: Sequence[Mapping], path: str | os.PathLike, max_m: float | None = None) -> Path:
    """Histograms of the minimum clearance of each episode (0 = collision), per shield and world.

    ``max_m``: upper end of the axis (larger values are counted in the last bin); by default just
    above the 99th percentile.
    """
    ok = [r for r in rows if not r.get("error") and r.get("min_clearance_m") is not None]
    worlds = _ordered(r["world"] for r in ok) or ["(no episodes)"]
    shields = _ordered(r["shield"] for r in ok)
    if max_m is None:
        values = np.array([r["min_clearance_m"] for r in ok], float)
        max_m = max(1.0, np.ceil(2 * np.quantile(values, 0.99) + 0.5) / 2) if values.size else 1.0
    nrows, ncols = _grid(len(worlds))
    fig, axes = plt.subplots(nrows, ncols, squeeze=False, figsize=(5.5 * ncols, 3.1 * nrows + 0.7))
    bins = np.linspace(0.0, max_m, 41)
    for col, ax in enumerate(axes.flat):
        if col >= len(worlds):
            ax.set_visible(False)
            continue
        w = worlds[col]
        for i, s in enumerate(shields):
            x = np.array([r["min_clearance_m"] for r in ok if r["world"] == w and r["shield"] == s], float)
            if x.size:
                ax.hist(
                    np.clip(x, 0, max_m - 1e-9),
                    bins=bins,
                    histtype="step",
                    lw=1.5,
                    color=_color(s, i),
                    label=s if col == 0 else None,
                )
        ax.set_title(w)
        ax.set_xlabel(f"minimum clearance per episode, m (0: collision; last bin: {max_m:g} or more)")
        ax.set_ylabel("episodes" if col % ncols == 0 else "")
        ax.grid(alpha=0.3)
    if shields:
        fig.legend(loc="upper center", ncol=len(shields), frameon=False, title="shield")
    fig.tight_layout(rect=(0, 0, 1, 1 - 0.75 / (3.1 * nrows + 0.7)))
    path = Path(path)
    replace_atomically(path, lambda tmp: fig.savefig(tmp, dpi=110))
    plt.close(fig)
    return path


#: Half the height band drawn as "in the way" around the flight height, m (the hull's radius).
FLIGHT_BAND = 0.38


def _draw_world(ax, world, z: float | None = None) -> None:
    """The world from above, as it stands at flight height ``z`` (default: the start's).

    Obstacles that reach into ``z +- FLIGHT_BAND`` are filled; those wholly above it (ceilings,
    beams, lintels) are hatched outlines and those wholly below (sills) dotted ones, so a ceiling
    does not hide the floor plan under it.
    """
    z = float(world.start.position[2]) if z is None else float(z)
    lo, hi = np.asarray(world.bounds_min, float), np.asarray(world.bounds_max, float)
    ax.add_patch(Rectangle(lo[:2], *(hi - lo)[:2], fill=False, ls="--", lw=0.8, ec="0.5"))

    def style(z0: float, z1: float) -> dict:
        if z1 < z - FLIGHT_BAND:
            return {"fill": False, "ec": "0.55", "lw": 0.6, "ls": ":"}
        if z0 > z + FLIGHT_BAND:
            return {"fill": False, "ec": "#8c564b", "lw": 0.6, "hatch": "////", "alpha": 0.5}
        return {"fc": "0.25", "ec": "k", "lw": 0.5, "alpha": 0.85}

    for b in world.boxes:
        c, h, yaw = np.asarray(b.center, float), np.asarray(b.half_extents, float), float(b.yaw)
        rot = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])
        corners = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * h[:2]
        ax.add_patch(Polygon(c[:2] + corners @ rot.T, closed=True, **style(c[2] - h[2], c[2] + h[2])))
    for cyl in world.cylinders:
        c = np.asarray(cyl.center, float)
        ax.add_patch(Circle(c[:2], float(cyl.radius), **style(c[2] - cyl.height / 2, c[2] + cyl.height / 2)))
    if world.goal is not None:
        g = np.asarray(world.goal.position, float)
        ax.add_patch(Circle(g[:2], float(world.goal.radius), fill=False, ec="#2ca02c", lw=1.5))
        ax.annotate("goal", g[:2], ha="center", va="center", color="#2ca02c", fontsize=8)


def _draw_map(ax, grid, z: float) -> None:
    from safeteleop_gym.occupancy_grid import FREE, OCCUPIED

    k = int(np.clip(np.floor((z - grid.origin[2]) / grid.resolution), 0, grid.shape[2] - 1))
    sl = np.asarray(grid.data[:, :, k])
    img = np.full(sl.shape, np.nan)
    img[sl == FREE] = 0
    img[sl == OCCUPIED] = 1
    x0, y0 = grid.origin[:2]
    x1, y1 = grid.upper[:2]
    ax.imshow(
        img.T,
        origin="lower",
        extent=(x0, x1, y0, y1),
        cmap=ListedColormap(["#cfe8cf", "#e39a9a"]),
        vmin=0,
        vmax=1,
        interpolation="nearest",
        alpha=0.8,
        zorder=0,
    )


def plot_trajectories(
    panels: Sequence[tuple[str, Sequence[tuple[str, Mapping[str, Any]]]]], path: str | os.PathLike
) -> Path:
    """Every world of a run from above, one panel each, with example flights.

    Parameters
    ----------
    panels : sequence of (title, flights)
        ``flights`` is a sequence of (label, trace), traces from
        :func:`safeteleop_gym.bench.episode.trace_episode`: ``positions`` (T, 3) m, ``levels`` (T,),
        optional ``world`` and ``map``. The panel draws the world at the start's height (overhead
        obstacles as hatched outlines, so a ceiling hides nothing) and the first map among its
        traces (green free, red occupied, blank unknown) at the median flight altitude.
    """
    nrows, ncols = _grid(len(panels))
    fig, axes = plt.subplots(nrows, ncols, squeeze=False, figsize=(7.0 * ncols, 4.6 * nrows))
    for ax, (title, flights) in zip(axes.flat, panels, strict=False):
        _trajectory_panel(ax, flights, title)
    for ax in list(axes.flat)[len(panels) :]:
        ax.set_visible(False)
    fig.tight_layout()
    path = Path(path)
    replace_atomically(path, lambda tmp: fig.savefig(tmp, dpi=100))
    plt.close(fig)
    return path


def _trajectory_panel(ax, flights: Sequence[tuple[str, Mapping[str, Any]]], title: str) -> None:
    world = next((t["world"] for _, t in flights if t.get("world") is not None), None)
    mapped = next((t for _, t in flights if t.get("map") is not None), None)
    if mapped is not None:
        _draw_map(ax, mapped["map"], float(np.nanmedian(mapped["positions"][:, 2])))
    if world is not None:
        _draw_world(ax, world)
    styles = ["-", "--", ":", "-."]
    seen: set[str] = set()
    points = [np.asarray(t["positions"], float)[:, :2] for _, t in flights]
    for i, (label, t) in enumerate(flights):
        p = np.asarray(t["positions"], float)
        ax.plot(p[:, 0], p[:, 1], styles[i % 4], color="0.2" if i else "k", lw=1.2, label=label, zorder=3)
        levels = np.asarray(t.get("levels", ["none"] * len(p)))
        for lv, col in _LEVEL_COLORS.items():
            m = levels == lv
            if lv != "none" and m.any():
                name = f"shield: {lv}"
                ax.scatter(p[m, 0], p[m, 1], s=6, color=col, zorder=4, label=None if name in seen else name)
                seen.add(name)
        ax.plot(*p[0, :2], "o", color="k", ms=5, zorder=5)
        ax.plot(*p[-1, :2], "x", color="#d62728" if t.get("collision") else "k", ms=8, mew=2, zorder=5)
    if world is not None:
        lo, hi = _extent(world, points)
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    ax.set_xlabel("x, m")
    ax.set_ylabel("y, m")
    ax.set_title(title, fontsize=10)
    ax.legend(loc="best", fontsize=7)


def _extent(world, points: Sequence[np.ndarray], margin: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """What to show of a world: its obstacles, start, goal and the flights, within its bounds."""
    xy = [np.asarray(world.start.position[:2], float)[None]]
    if world.goal is not None:
        xy.append(np.asarray(world.goal.position[:2], float)[None])
    for b in world.boxes:
        r = float(np.hypot(*b.half_extents[:2]))
        xy.append(np.array([b.center[:2] - r, b.center[:2] + r]))
    for c in world.cylinders:
        xy.append(np.array([c.center[:2] - c.radius, c.center[:2] + c.radius]))
    xy += [p[np.all(np.isfinite(p), axis=1)] for p in points]
    allxy = np.concatenate(xy)
    lo = np.maximum(allxy.min(axis=0) - margin, world.bounds_min[:2] - 0.5)
    hi = np.minimum(allxy.max(axis=0) + margin, world.bounds_max[:2] + 0.5)
    return lo, hi
