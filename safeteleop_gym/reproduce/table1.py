"""Table I: the decision block on real-world readings, five stages of a flight toward a wall.

Mendes & Ventura, section IV.B and Table I. "The user is ordering a constant movement towards the
wall through the entire test", the vehicle is placed by hand at five poses "around 1 meter" apart,
and the difference between the true positions is fed to the predict step. Fig. 13 shows the
attitudes: level at position 1, pitched forward at 2 and 3 (moving), level again at 4 (slowed),
pitched at 5. The paper reports, per position, the reactive method's distance along the motion
(``d_reactive``: 3, -, -, 2, -), the map's (``d_mapping``), the class ``C`` of the first non-free
cell (U U U O O) and the decision (User User Override User Override). The paper gives neither the
positions nor the pitch.

**The sweep** (:func:`sweep`, the reported Table I). Poses are drawn, not chosen, from this rule
(each range a reading of the paper's set-up, none of its distances):

============================ ==================================================================
gaps between positions       :data:`GAP_M`, each uniform ("around 1 meter")
wall beyond position 5       :data:`LAST_TO_WALL_M` ("until the vehicle reaches a real obstacle")
lateral position             uniform over a cell, :data:`LATERAL_M`
map grid's phase             the map frame shifted by a uniform fraction of a cell in x and y, so
                             the wall and the poses fall anywhere relative to the cell faces
attitude                     Fig. 13's pattern: level (pitch :data:`LEVEL_PITCH_DEG`) at 1 and 4,
                             pitched forward :data:`PITCH_DEG` at 2, 3 and 5; roll
                             :data:`ROLL_DEG`, yaw :data:`YAW_DEG` (placement by hand)
pilot's command              :data:`PILOT_SPEED_MPS` along +x, constant through the test
============================ ==================================================================

The room (:data:`SWEEP_WORLD`) is long enough for the farthest draw. The vehicle arrives at each
pose at the speed the previous decision applied (at least :data:`MIN_SPEED`), which sets the time
between poses and so the velocity the filter and the classifier see. The result is the share of
poses where each method's class and decision match the paper's, per position and over all, with
Wilson intervals and the spread over seeds (:func:`sweep`).

**Hand-placed** (:func:`run`, kept for reference only). Five positions :data:`HAND_PLACED` chosen
by hand in :data:`WORLD`; four of them are a cell face minus the paper's distance (4 - 0.75 =
3.25, 4 - 1.66 = 2.34, 5 - 2.72 = 2.28, 5 - 3.89 = 1.11), so their ``d_mapping`` is close to the
paper's by construction; the attitude follows the previous decision (pitched at the tilt limit
after User, level after an Override), which makes the reactive method's blanks. :func:`hand_placed_seeds`
reruns it under other seeds.

At each pose one reading of the four ``paper-real`` sonars is taken with the simulator's sensor
models (:class:`~.hand_placed.PlacedSensors`); the ``fastslam`` shield's filter is updated with the
displacement as its control ("a motion model was introduced": the command model with a negligible
lag and 0.02 m/sqrt(s) odometry noise), and its decision block decides on the pilot's command.

Entries of a stage row: ``position`` (1-5), ``d_reactive`` (m: the reactive method's distance
along the motion: the echo's distance from the centre, the range (3 m) when its sonar reads no
echo; None where no sonar faces the motion), ``reactive_kind`` (``"echo"``, ``"range"`` or None),
``d_mapping`` (m: from the best particle to the first non-free cell of its map in the volume of
Fig. 4), ``class`` (``"U"``/``"O"``), ``decision`` (``"User"``/``"Override"``); for the record
``x_m`` (true position), ``wall_m`` (true distance to the wall's face), ``pitch_deg``,
``speed_mps``, ``level`` and ``reactive_decision`` (what the reactive shield would do).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from safeteleop_gym.geometry import rotation
from safeteleop_gym.reproduce import PAPER as _PAPER
from safeteleop_gym.reproduce.hand_placed import PlacedSensors
from safeteleop_gym.sensor_frame import SensorLayout
from safeteleop_gym.stats import share, spread
from safeteleop_gym.vehicle.params import QuadrotorParams

HAND_PLACED = (0.75, 1.66, 2.05, 2.72, 3.89)
"""m: true x of the five hand-placed poses (y = 0.5, z = 1.5), :func:`run` only."""
LATERAL = 0.5
HEIGHT = 1.5
WALL_X = 5.3
"""m: face of the wall the pilot flies at."""
PILOT_SPEED = 1.0
"""m/s along +x: the hand-placed run's constant command (an indoor pace; 0.2 of full speed)."""
MIN_SPEED = 0.1
"""m/s: the slowest the vehicle is taken to move between poses (the pilot keeps pushing)."""
PAPER = _PAPER["table1"]
"""Table I of the paper."""
PAPER_REACTIVE = tuple("range" if d == 3.0 else None if d is None else "echo" for d in PAPER["d_reactive"])
"""The paper's reactive row as kinds: 3 m (the range: no echo), -, -, 2 m (an echo), -."""

GAP_M = (0.7, 1.3)
LAST_TO_WALL_M = (0.8, 2.0)
LATERAL_M = (0.0, 1.0)
PITCH_DEG = (10.0, 30.0)
LEVEL_PITCH_DEG = (-3.0, 3.0)
ROLL_DEG = (-3.0, 3.0)
YAW_DEG = (-10.0, 10.0)
PILOT_SPEED_MPS = (0.6, 1.4)
PITCHED = (False, True, True, False, True)
"""Fig. 13: which of the five poses are pitched forward."""


def _box(center, half_extents) -> dict[str, Any]:
    return {"center": list(center), "half_extents": list(half_extents), "yaw": 0.0}


def _room(name: str, x0: float, start_x: float) -> dict[str, Any]:
    x1, y0, y1, h, t = WALL_X, -1.5, 2.5, 3.0, 0.2
    cx, cy, hx, hy = (x0 + x1) / 2, (y0 + y1) / 2, (x1 - x0) / 2, (y1 - y0) / 2
    return {
        "name": name,
        "bounds": {"min": [x0 - 0.5, y0 - 0.5, 0.0], "max": [x1 + 0.5, y1 + 0.5, h + 0.5]},
        "boxes": [
            _box([x1 + t / 2, cy, h / 2], [t / 2, hy + t, h / 2]),  # the wall ahead
            _box([x0 - t / 2, cy, h / 2], [t / 2, hy + t, h / 2]),
            _box([cx, y0 - t / 2, h / 2], [hx + t, t / 2, h / 2]),
            _box([cx, y1 + t / 2, h / 2], [hx + t, t / 2, h / 2]),
            _box([cx, cy, h + t / 2], [hx + t, hy + t, t / 2]),  # ceiling
        ],
        "cylinders": [],
        "start": {"position": [start_x, LATERAL, HEIGHT], "yaw": 0.0},
    }


WORLD = _room("table1-room", -1.5, HAND_PLACED[0])
"""The hand-placed run's 6.8 x 4 x 3 m room (the wall's face at x = 5.3 m)."""
SWEEP_WORLD = _room(
    "table1-sweep-room", WALL_X - LAST_TO_WALL_M[1] - 4 * GAP_M[1] - 2.0, WALL_X - LAST_TO_WALL_M[1]
)
"""The sweep's room: as :data:`WORLD`, long enough for the farthest first pose plus 2 m behind it."""


@dataclass
class Table1Result:
    """``rows`` (the JSON list) and, for the figure, the best particle's map slice at the end."""

    rows: list[dict[str, Any]]
    map_xy: np.ndarray = field(repr=False, default_factory=lambda: np.zeros((0, 0), np.int8))
    map_origin: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(2))
    estimates: np.ndarray = field(repr=False, default_factory=lambda: np.zeros((0, 3)))


@dataclass(frozen=True)
class Stages:
    """The set-up of one five-stage run.

    ``positions`` (5, 3) true, world frame, m; ``attitude(k, previous)`` the (roll, pitch, yaw) at
    pose ``k`` given the previous stage's row (None at the first), rad; ``pilot_speed`` m/s along
    +x; ``map_shift`` (3,) m added to the start pose to make the map frame (where the cell faces
    fall).
    """

    positions: np.ndarray
    attitude: Callable[[int, dict | None], tuple[float, float, float]]
    pilot_speed: float = PILOT_SPEED
    map_shift: tuple[float, float, float] = (0.0, 0.0, 0.0)


def _reactive_distance(layout: SensorLayout, reactive, frame, u: np.ndarray) -> tuple[float | None, float]:
    """``(d_reactive for the table, distance the classifier uses)`` along unit ``u``.

    The reactive shield's reading: an echo's distance (``"O"``); for no echo (``"F"``) the table
    shows the sonar's range, as the paper's 3 m, while the classifier sees nothing in the way.
    """
    rot = rotation(*frame.attitude.tolist())
    d, cell = reactive.reading(frame, rot, u)
    if cell == "O":
        return d, d
    if cell == "F":
        i = int(np.argmax((np.asarray(layout.directions) @ rot.T) @ u))
        return float(layout.max_range[i]), math.inf
    return None, math.inf


def fly_stages(sensors: PlacedSensors, stages: Stages, seed: int) -> Table1Result:
    """The five stages of ``stages`` with a fresh ``fastslam`` shield (``seed``: its filter)."""
    from safeteleop_gym.occupancy_grid import UNKNOWN
    from shields import make_shield
    from shields.decision.block import arbitrate
    from shields.reactive import ReactiveShield

    layout = sensors.layout
    shield = make_shield(
        "fastslam",
        layout,
        seed=seed,
        motion_model="command",
        velocity_time_constant=1e-3,
        velocity_noise=0.0,
        position_noise=(0.02, 0.02, 0.0),
    )
    config = shield.config
    reactive = ReactiveShield(layout, config)
    slam, block = shield.slam, shield.block
    scale = np.array([config.max_speed, config.max_speed, config.max_vertical_speed])
    command = (stages.pilot_speed, 0.0, 0.0)
    action = np.array([stages.pilot_speed / config.max_speed, 0.0, 0.0, 0.0])
    u = np.array([1.0, 0.0, 0.0])
    positions = np.asarray(stages.positions, dtype=np.float64)
    shift = np.asarray(stages.map_shift, dtype=np.float64)
    slam.reset(position=positions[0] + shift, yaw=0.0)
    rows: list[dict[str, Any]] = []
    estimates = []
    previous, speed, row = positions[0], 0.0, None
    for k, p in enumerate(positions):
        attitude = stages.attitude(k, row)
        frame = sensors.read(p, attitude)
        if k == 0:
            dt, control = sensors.period, np.zeros(4)
        else:
            dt = float(np.linalg.norm(p - previous)) / speed
            control = np.r_[(p - previous) / dt, 0.0]
        slam.update(frame, control, dt)
        pos = slam.pose()
        vel = slam.weights @ slam.particle_velocities
        grid = slam.map_classes(window=(pos, shield.map_window))
        d = block.decide(grid, pos, vel, float(frame.attitude[2]), action, outside=int(UNKNOWN))
        shown, d_react = _reactive_distance(layout, reactive, frame, u)
        vc = tuple(float(v) for v in vel)
        d_current = d_react if float(np.linalg.norm(vel)) > 1e-3 else math.inf

        def along(w, frame=frame):
            return _reactive_distance(layout, reactive, frame, np.array(w))[1]

        arb = arbitrate(config.classifier, config.evasive_speed, command, vc, d_react, d_current, along)
        kind = None if shown is None else ("echo" if math.isfinite(d_react) else "range")
        row = {
            "position": k + 1,
            "d_reactive": shown,
            "reactive_kind": kind,
            "d_mapping": float(d.distance),
            "class": d.cell,
            "decision": "Override" if d.overridden else "User",
            "x_m": float(p[0]),
            "wall_m": WALL_X - float(p[0]),
            "pitch_deg": math.degrees(attitude[1]),
            "speed_mps": speed,
            "level": d.level,
            "reactive_decision": "User" if arb.pilot_speed_kept else "Override",
        }
        rows.append(row)
        estimates.append(pos - shift)
        # What the decision does to the vehicle on its way to the next pose.
        applied = np.asarray(d.applied_action[:3], dtype=np.float64) * scale
        speed = max(MIN_SPEED, float(np.linalg.norm(applied)))
        previous = p
    full = slam.map_classes()
    k = int(np.floor((HEIGHT + shift[2] - full.origin[2]) / full.resolution))
    return Table1Result(rows, np.array(full.data[:, :, k]), full.origin[:2] - shift[:2], np.array(estimates))


def _decision_rule(tilt: float) -> Callable[[int, dict | None], tuple[float, float, float]]:
    """The hand-placed run's attitudes: level at the start and after an Override, else ``tilt``."""

    def attitude(k: int, previous: dict | None) -> tuple[float, float, float]:
        pitched = previous is not None and previous["decision"] == "User"
        return (0.0, tilt if pitched else 0.0, 0.0)

    return attitude


def run(seed: int = 0) -> Table1Result:
    """The hand-placed stages once (``seed``: sensor noise and filter); for reference only."""
    sensors = PlacedSensors(WORLD, "paper-real", seed=seed)
    try:
        positions = np.array([[x, LATERAL, HEIGHT] for x in HAND_PLACED])
        stages = Stages(positions, _decision_rule(QuadrotorParams().max_tilt))
        return fly_stages(sensors, stages, seed)
    finally:
        sensors.close()


def draw_stages(rng: np.random.Generator) -> Stages:
    """One set-up of the sweep, drawn by the rule of the module docstring."""
    gaps = rng.uniform(*GAP_M, size=4)
    last = WALL_X - rng.uniform(*LAST_TO_WALL_M)
    xs = last - np.r_[np.cumsum(gaps[::-1])[::-1], 0.0]
    y = rng.uniform(*LATERAL_M)
    positions = np.stack([xs, np.full(5, y), np.full(5, HEIGHT)], axis=1)
    pitch = [rng.uniform(*(PITCH_DEG if p else LEVEL_PITCH_DEG)) for p in PITCHED]
    roll, yaw = rng.uniform(*ROLL_DEG, size=5), rng.uniform(*YAW_DEG, size=5)
    attitudes = np.radians(np.stack([roll, pitch, yaw], axis=1))
    shift = (float(rng.uniform(0.0, 1.0)), float(rng.uniform(0.0, 1.0)), 0.0)
    return Stages(
        positions,
        lambda k, previous: tuple(float(a) for a in attitudes[k]),
        pilot_speed=float(rng.uniform(*PILOT_SPEED_MPS)),
        map_shift=shift,
    )


def matches(rows: Sequence[dict[str, Any]]) -> dict[str, list[bool]]:
    """Per position, whether each entry of a run agrees with the paper's Table I.

    ``class`` and ``decision`` are the mapping method's; ``reactive`` is the reactive method's
    reading (a range, an echo or none, against 3, 2 and -); ``reactive_decision`` compares what the
    reactive shield would do with the paper's decision row (the paper argues it cannot make them).
    """
    return {
        "class": [r["class"] == c for r, c in zip(rows, PAPER["class"], strict=True)],
        "decision": [r["decision"] == c for r, c in zip(rows, PAPER["decision"], strict=True)],
        "reactive": [r["reactive_kind"] == c for r, c in zip(rows, PAPER_REACTIVE, strict=True)],
        "reactive_decision": [
            r["reactive_decision"] == c for r, c in zip(rows, PAPER["decision"], strict=True)
        ],
    }


CHECKS = ("class", "decision", "reactive", "reactive_decision")


def sweep(seeds: int = 10, trials: int = 20, first: int = 0) -> dict[str, Any]:
    """Table I over drawn poses: ``trials`` set-ups for each of ``seeds`` seeds.

    Returns
    -------
    dict
        ``seeds``, ``trials``; ``runs``: per seed, the list of its runs' stage rows; and, from
        :mod:`safeteleop_gym.stats`, ``position[check]`` (five shares, pooled over every
        run, and the spread of the per-seed shares) and ``overall[check]`` (over all poses),
        ``table`` (the runs whose classes and decisions all match), ``d_mapping`` and
        ``d_reactive`` (five spreads over every run).
    """
    sensors = PlacedSensors(SWEEP_WORLD, "paper-real", seed=first)
    runs: list[list[list[dict]]] = []
    try:
        for s in range(first, first + seeds):
            rng = np.random.default_rng([s, 13])
            mine = []
            for t in range(trials):
                stages = draw_stages(rng)
                sensors.reset(seed=s * 100_003 + t)
                mine.append(fly_stages(sensors, stages, seed=s * 100_003 + t).rows)
            runs.append(mine)
    finally:
        sensors.close()
    flat = [rows for mine in runs for rows in mine]
    checks = [[matches(rows) for rows in mine] for mine in runs]
    flat_checks = [m for mine in checks for m in mine]

    def per_seed(check: str, k: int | None) -> dict[str, Any]:
        shares = []
        for mine in checks:
            flags = [f for m in mine for f in (m[check] if k is None else [m[check][k]])]
            shares.append(sum(flags) / len(flags))
        return spread(shares)

    out: dict[str, Any] = {"seeds": seeds, "trials": trials, "runs": runs, "position": {}, "overall": {}}
    for check in CHECKS:
        out["position"][check] = [
            {**share([m[check][k] for m in flat_checks]), "over_seeds": per_seed(check, k)} for k in range(5)
        ]
        out["overall"][check] = {
            **share([f for m in flat_checks for f in m[check]]),
            "over_seeds": per_seed(check, None),
        }
    both = [all(m["class"]) and all(m["decision"]) for m in flat_checks]
    out["table"] = share(both)
    out["d_mapping"] = [spread(rows[k]["d_mapping"] for rows in flat) for k in range(5)]
    out["d_reactive"] = [spread(rows[k]["d_reactive"] for rows in flat) for k in range(5)]
    return out


def hand_placed_seeds(seeds: int = 20, first: int = 0) -> dict[str, Any]:
    """The hand-placed stages under ``seeds`` seeds: the spread of each entry, how often each row matches."""
    runs = [run(seed=s).rows for s in range(first, first + seeds)]
    checks = [matches(rows) for rows in runs]
    return {
        "seeds": seeds,
        "d_mapping": [spread(rows[k]["d_mapping"] for rows in runs) for k in range(5)],
        "d_reactive": [spread(rows[k]["d_reactive"] for rows in runs) for k in range(5)],
        "rows_match": {c: share([all(m[c]) for m in checks]) for c in CHECKS},
        "classes": [[r["class"] for r in rows] for rows in runs],
        "decisions": [[r["decision"] for r in rows] for rows in runs],
    }
