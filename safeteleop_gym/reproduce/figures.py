"""The paper's figures from our runs: ``fig6.png`` ... ``fig12.png`` (matplotlib, Agg backend).

Each function takes the result of one experiment and a path, draws the figure the paper draws
(with the ground truth the paper could only describe added where we have it), and returns the path.
Maps are xy cuts of the 1 m flight layer: Free white, Unknown grey, Occupied black (eq. 6).
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import BoundaryNorm, ListedColormap  # noqa: E402
from matplotlib.patches import Circle, Rectangle  # noqa: E402
from matplotlib.text import Text  # noqa: E402

from safeteleop_gym.worlds import load_world  # noqa: E402

_CMAP = ListedColormap(["#ffffff", "#b8b8b8", "#202020"])  # FREE -1, UNKNOWN 0, OCCUPIED 1
_NORM = BoundaryNorm([-1.5, -0.5, 0.5, 1.5], 3)
_DPI = 110


def _save(fig, path: Path | str) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=_DPI)
    plt.close(fig)
    return path


def _shade_overrides(ax, t: np.ndarray, overridden: np.ndarray) -> None:
    """Grey bands where the shield changed the pilot's command."""
    edges = np.diff(np.r_[0, overridden.astype(int), 0])
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1
    dt = float(t[1] - t[0]) if len(t) > 1 else 0.05
    for i, (a, b) in enumerate(zip(starts, stops, strict=True)):
        label = "override" if i == 0 else None
        ax.axvspan(t[a] - dt, t[b], color="tab:orange", alpha=0.12, lw=0, label=label)


def _draw_map(ax, data: np.ndarray, origin, resolution: float) -> None:
    nx, ny = data.shape
    extent = (origin[0], origin[0] + nx * resolution, origin[1], origin[1] + ny * resolution)
    ax.imshow(data.T, origin="lower", extent=extent, cmap=_CMAP, norm=_NORM, interpolation="nearest")


def _draw_world(ax, world, z: float, color: str = "tab:red") -> None:
    """Outline the obstacles that cross height ``z`` (boxes without yaw, cylinders)."""
    world = load_world(world)
    for b in world.boxes:
        if abs(z - b.center[2]) <= b.half_extents[2] and b.yaw == 0.0:
            (cx, cy, _), (hx, hy, _) = b.center, b.half_extents
            ax.add_patch(Rectangle((cx - hx, cy - hy), 2 * hx, 2 * hy, fill=False, ec=color, lw=1.2))
    for c in world.cylinders:
        if abs(z - c.center[2]) <= c.height / 2:
            ax.add_patch(Circle((c.center[0], c.center[1]), c.radius, fill=False, ec=color, lw=1.2))


def _map_legend(ax) -> None:
    for value, name in ((-1, "Free"), (0, "Unknown"), (1, "Occupied")):
        ax.plot([], [], "s", color=_CMAP(_NORM(value)), mec="k", mew=0.5, label=name)


def fig6(result, path) -> Path:
    """Fig. 6: distance from the best particle to the first obstacle along the motion, vs time."""
    s = result.series
    t = s["t"]
    d = np.where(np.isfinite(s["distance"]), s["distance"], np.nan)
    fig, ax = plt.subplots(figsize=(7, 3.6))
    _shade_overrides(ax, t, s["overridden"])
    ax.plot(t, d, color="0.3", lw=1.0, label="shield: first non-free cell")
    occ = s["cell"] == "O"
    ax.plot(t[occ], d[occ], ".", color="tab:red", ms=3, label="... Occupied")
    truth = result.wall_x - s["position"][:, 0]
    ax.plot(t, truth, "--", color="tab:blue", lw=1.0, label="true distance to the wall")
    stop = result.summary.get("first_stop_m")
    if stop is not None:
        t_stop = result.summary["first_stop_time_s"]
        ax.plot(t_stop, stop, "o", color="tab:blue", label=f"first at rest: {stop:.2f} m")
    ax.axhline(1.3, color="tab:green", lw=0.8, ls=":", label="paper: stops at 1.3 m")
    ax.set(
        xlabel="time (s)",
        ylabel="distance (m)",
        ylim=(0, 8),
        title=f"Fig. 6: distance between the best particle and the first obstacle (seed {result.seed})",
    )
    ax.legend(fontsize=7, loc="upper right", ncol=2)
    return _save(fig, path)


def fig7(result, path) -> Path:
    """Fig. 7: estimated, true, commanded and applied velocity along the motion, vs time."""
    s = result.series
    t = s["t"]
    fig, ax = plt.subplots(figsize=(7, 3.6))
    _shade_overrides(ax, t, s["overridden"])
    ax.plot(t, s["pilot"][:, 0], color="tab:green", lw=1.0, label="pilot command")
    ax.plot(t, s["applied"][:, 0], color="tab:orange", lw=0.8, label="applied command")
    ax.plot(t, s["velocity_estimate"][:, 0], color="0.2", lw=1.2, label="estimated (filter)")
    ax.plot(t, s["velocity"][:, 0], "--", color="tab:blue", lw=1.0, label="true")
    ax.set(
        xlabel="time (s)",
        ylabel="velocity along x (m/s)",
        title=f"Fig. 7: velocity of the quadrotor (scenario 1, seed {result.seed})",
    )
    ax.legend(fontsize=7, loc="upper right", ncol=2)
    return _save(fig, path)


def fig8(result, path) -> Path:
    """Fig. 8: XY cut of the best particle's map at the end of scenario 2, true wall marked."""
    fig, ax = plt.subplots(figsize=(7, 3.8))
    _draw_map(ax, result.map_xy, result.map_origin, result.resolution)
    est = result.series["estimate"] + result.series["map_offset"]
    lo, hi = float(est[:, 0].min()) - 5.0, float(est[:, 0].max()) + 7.0
    x0, x1 = result.wall_x
    ax.plot([x0, x1], [result.wall_y, result.wall_y], color="tab:red", lw=1.5, label="true wall face")
    tip = 0.5 * (lo + hi)
    ax.annotate(
        "true wall",
        xy=(tip, result.wall_y),
        xytext=(tip, result.wall_y - 3.0),
        color="tab:red",
        ha="center",
        fontsize=8,
        arrowprops={"arrowstyle": "->", "color": "tab:red"},
    )
    ax.plot(est[:, 0], est[:, 1], color="tab:blue", lw=0.8, label="best particle")
    _map_legend(ax)
    ax.set(
        xlim=(lo, hi),
        ylim=(result.wall_y - 14.0, result.wall_y + 3.0),
        aspect="equal",
        xlabel="x (m)",
        ylabel="y (m)",
        title=f"Fig. 8: XY cut of the best particle's map (end of scenario 2, seed {result.seed})",
    )
    ax.legend(fontsize=7, loc="lower right", ncol=2)
    return _save(fig, path)


def fig9(result, path) -> Path:
    """Fig. 9: the best particle's localisation vs the truth, with the true and mapped wall limits."""
    s = result.series
    est = s["estimate"] + s["map_offset"]
    fig, ax = plt.subplots(figsize=(7, 3.8))
    ax.plot(s["position"][:, 0], s["position"][:, 1], "--", color="tab:blue", lw=1.0, label="true")
    ax.plot(est[:, 0], est[:, 1], color="0.2", lw=1.0, label="best particle")
    ax.axhline(result.wall_y, color="tab:red", lw=1.2, label=f"true wall face (y = {result.wall_y:.2f} m)")
    mapped = result.summary.get("map_wall_y")
    if mapped is not None:
        ax.axhline(mapped, color="0.4", ls=":", lw=1.2, label=f"mapped wall face (y = {mapped:.2f} m)")
    ax.set(
        xlabel="x (m)",
        ylabel="y (m)",
        aspect="equal",
        title=f"Fig. 9: localisation of the best particle (scenario 2, seed {result.seed})",
    )
    ax.legend(fontsize=7, loc="lower right")
    return _save(fig, path)


def _room_map(result, data, title: str, path, estimates=None) -> Path:
    fig, ax = plt.subplots(figsize=(6.2, 4.4))
    _draw_map(ax, data, result.map_origin, result.resolution)
    _draw_world(ax, result.world, float(result.positions[0, 2]), color="tab:orange")
    ax.plot(result.positions[:, 0], result.positions[:, 1], "o", color="tab:red", ms=4, label="true poses")
    if estimates is not None:
        ax.plot(estimates[:, 0], estimates[:, 1], "x-", color="tab:blue", ms=4, lw=0.8, label="best particle")
    _map_legend(ax)
    ax.set(xlim=(-2.5, 9.5), ylim=(-2.5, 7.0), aspect="equal", xlabel="x (m)", ylabel="y (m)", title=title)
    ax.legend(fontsize=7, loc="upper right", ncol=2)
    return _save(fig, path)


def fig10(result, path) -> Path:
    """Fig. 10: xy cut of the map made with the true poses (the readings' points in red)."""
    return _room_map(result, result.truth_map, "Fig. 10: map with ground-truth localisation", path)


def fig11(result, path) -> Path:
    """Fig. 11: xy cut of the best particle's map at the end of the last run."""
    title = f"Fig. 11: best particle's map (run {len(result.errors)})"
    return _room_map(result, result.slam_map, title, path, estimates=result.estimates)


def fig12(result, path) -> Path:
    """Fig. 12: Euclidean error of the best particle at each position, over the runs."""
    e = result.errors
    k = np.arange(1, e.shape[1] + 1)
    fig, ax = plt.subplots(figsize=(7, 3.6))
    for i, row in enumerate(e):
        ax.plot(k, row, color="0.75", lw=0.8, label="each run" if i == 0 else None)
    ax.plot(k, e[-1], "o-", color="tab:blue", ms=3, lw=1.0, label=f"run {len(e)}")
    ax.plot(k, e.mean(axis=0), color="k", lw=2.0, label=f"mean of {len(e)} runs")
    tight = result.summary.get("mean_error_per_position_sigma_dist_0_5_m")
    if tight is not None:
        ax.plot(k, tight, "--", color="tab:green", lw=1.2, label="mean, sigma_dist = 0.5 m (ablation)")
    ax.plot(
        k,
        result.summary["yardstick_errors_m"],
        ":",
        color="tab:red",
        lw=1.0,
        label="yardstick: no localisation",
    )
    ax.set(
        xlabel="position",
        ylabel="error (m)",
        xticks=k,
        title="Fig. 12: error of the best particle at each position",
    )
    ax.legend(fontsize=7, loc="upper left")
    return _save(fig, path)


LABEL_Y_M = 2.3
"""Height of the bottom of Fig. 13's labels, m."""


def spread_labels(
    centers, widths, gap: float = 0.0, bounds: tuple[float, float] | None = None
) -> list[float]:
    """Centres for labels of ``widths`` in one row, as near ``centers`` as they can be without
    overlapping (``gap`` between neighbours) and, given ``bounds``, inside them; the order is kept,
    so leader lines from each label to its point do not cross.

    Overlapping labels are merged into clusters placed at the mean of their wishes (least squares),
    until no two clusters overlap.
    """
    order = sorted(range(len(centers)), key=lambda i: centers[i])
    clusters: list[list[int]] = []  # each a run of label indices, left to right

    def layout(cluster: list[int]) -> tuple[float, list[float]]:
        offsets, x = [], 0.0
        for k, i in enumerate(cluster):
            if k:
                x += 0.5 * (widths[cluster[k - 1]] + widths[i]) + gap
            offsets.append(x)
        start = sum(centers[i] - o for i, o in zip(cluster, offsets, strict=True)) / len(cluster)
        if bounds is not None:
            lo = bounds[0] + 0.5 * widths[cluster[0]]
            hi = bounds[1] - 0.5 * widths[cluster[-1]] - offsets[-1]
            start = min(max(start, lo), max(lo, hi))
        return start, offsets

    def edges(cluster: list[int]) -> tuple[float, float]:
        start, offsets = layout(cluster)
        return start - 0.5 * widths[cluster[0]], start + offsets[-1] + 0.5 * widths[cluster[-1]]

    for i in order:
        clusters.append([i])
        while len(clusters) > 1 and edges(clusters[-2])[1] + gap > edges(clusters[-1])[0]:
            last = clusters.pop()
            clusters[-1].extend(last)
    out = [0.0] * len(centers)
    for cluster in clusters:
        start, offsets = layout(cluster)
        for i, o in zip(cluster, offsets, strict=True):
            out[i] = start + o
    return out


def fig13(result, path) -> Path:
    """Fig. 13 (Table I's set-up): the five poses seen from the side, with the front sonar's cone.

    ``result`` is a :class:`~safeteleop_gym.reproduce.table1.Table1Result`; the cone is drawn at the
    pose's pitch (nose down is positive), 30 deg wide and 3 m long, in red where the decision was an
    Override.
    """
    from safeteleop_gym.reproduce import table1

    fig, ax = plt.subplots(figsize=(7.5, 4.2))
    ax.axhspan(-0.3, 0.0, color="0.6")
    ax.axvspan(table1.WALL_X, table1.WALL_X + 0.3, color="0.3")
    ax.axhspan(1.0, 2.0, color="tab:blue", alpha=0.06, lw=0, label="flight layer (1 m cells)")
    half = np.radians(15.0)
    labels = []
    for row, est in zip(result.rows, result.estimates, strict=True):
        x, z = row["x_m"], table1.HEIGHT
        pitch = np.radians(row["pitch_deg"])
        color = "tab:red" if row["decision"] == "Override" else "tab:green"
        for a in (-half, 0.0, half):
            dx, dz = np.cos(a - pitch), np.sin(a - pitch)
            # 3 m, or to the wall or the floor if nearer.
            reach = min(3.0, (table1.WALL_X - x) / dx if dx > 0 else 3.0, -z / dz if dz < 0 else 3.0)
            ax.plot(
                [x, x + reach * dx],
                [z, z + reach * dz],
                color=color,
                lw=0.7 if a else 0.4,
                ls="-" if a else ":",
                alpha=0.8,
            )
        ax.plot(
            [x - 0.2 * np.cos(pitch), x + 0.2 * np.cos(pitch)],
            [z + 0.2 * np.sin(pitch), z - 0.2 * np.sin(pitch)],
            color="k",
            lw=3,
        )
        d = row["d_reactive"]
        label = f"{row['position']}: {row['class']} {row['d_mapping']:.2f} m\n{row['decision']}"
        label += f"\nreactive {d:.1f} m" if d is not None else "\nreactive -"
        labels.append(
            ax.annotate(
                label,
                (x, z + 0.1),
                xytext=(x, LABEL_Y_M),
                ha="center",
                va="bottom",
                fontsize=7,
                color=color,
                arrowprops={"arrowstyle": "-", "color": color, "lw": 0.5},
            )
        )
        ax.plot(est[0], 0.35, "x", color="tab:blue", ms=4)
    ax.plot([], [], "x", color="tab:blue", label="best particle's x")
    ax.set(
        xlim=(0.0, 6.0),
        ylim=(-0.3, LABEL_Y_M + 0.9),
        aspect="equal",
        xlabel="x (m)",
        ylabel="z (m)",
        title="Table I: the five poses, front sonar cones (green User, red Override)",
    )
    ax.legend(fontsize=7, loc="lower left")
    # One row of labels above the poses, spread so that none overlaps another (poses 2 and 4 did).
    fig.tight_layout()
    fig.canvas.draw()  # lays out the axes box and the annotations the labels are measured in
    renderer = fig.canvas.get_renderer()
    to_data = ax.transData.inverted()
    extents = [to_data.transform(Text.get_window_extent(t, renderer).get_points())[:, 0] for t in labels]
    xs = spread_labels(
        [t.xyann[0] for t in labels], [float(b - a) for a, b in extents], gap=0.15, bounds=(0.0, 6.0)
    )
    for text, x in zip(labels, xs, strict=True):
        text.set_position((x, LABEL_Y_M))
    return _save(fig, path)


def table1_sweep(doc, path) -> Path:
    """Table I over drawn poses: per position, the share matching the paper (Wilson 95 %) and d_mapping.

    ``doc`` is :func:`~safeteleop_gym.reproduce.table1.sweep`'s result.
    """
    from safeteleop_gym.reproduce import table1

    k = np.arange(1, 6)
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(10, 3.8))
    checks = (
        ("class", "mapping: class C", "tab:blue"),
        ("decision", "mapping: decision", "tab:green"),
        ("reactive", "reactive: reading (3, -, -, 2, -)", "tab:orange"),
        ("reactive_decision", "reactive: decision", "tab:red"),
    )
    for j, (check, label, color) in enumerate(checks):
        rows = doc["position"][check]
        y = np.array([r["share"] for r in rows])
        err = np.array([[r["share"] - r["low"], r["high"] - r["share"]] for r in rows]).T
        ax.errorbar(k + (j - 1.5) * 0.12, y, yerr=err, fmt="o", ms=4, color=color, capsize=2, label=label)
    ax.set(
        xticks=k,
        ylim=(-0.03, 1.03),
        xlabel="position",
        ylabel="share of drawn set-ups matching the paper",
        title=f"Table I over {doc['seeds'] * doc['trials']} drawn set-ups",
    )
    ax.legend(fontsize=7, loc="lower left")
    values = [[v for v in d["values"] if v is not None] for d in doc["d_mapping"]]
    bx.boxplot(values, positions=k, widths=0.5, showfliers=True)
    bx.plot(k, table1.PAPER["d_mapping"], "*", color="tab:green", ms=9, label="paper")
    bx.set(xticks=k, xlabel="position", ylabel="d_mapping (m)", title="distance to the first non-free cell")
    bx.legend(fontsize=7)
    return _save(fig, path)
