"""Table I: the decision block on real-world readings, five stages of a flight toward a wall.

Mendes & Ventura, section IV.B and Table I. "The user is ordering a constant movement towards the
wall through the entire test", the vehicle is placed by hand at five poses about 1 m apart, and
the difference between the true positions is fed to the predict step. At position 1 the vehicle
is level and maps the space ahead; at 2 it is in that mapped free space, pitched forward, and the
nearest non-free cell (unknown) is still far enough: the user keeps control; at 3 the unknown
region is close: Override (Slow); slowed, at 4, it is level again and regains sight of the way
ahead: the real wall is mapped, far enough, User; at 5, pitched again, the wall is close:
Override. The reactive method (the same classifier on the current reading of the sonar facing the
motion) has a distance only where a sonar faces the motion, at 1 (nothing within range: 3 m) and 4.

The emulation. The world :data:`WORLD` is a 6.8 x 4 x 3 m room whose far wall's face is at
x = 5.3 m; the vehicle is carried along y = 0.5 m at 1.5 m height (the middle of the 1 m
flight layer) through the hand-placed positions :data:`POSITIONS`. What is *not* placed by hand
follows from the previous decision, as it would in flight (the paper's Fig. 13 shows these
attitudes):

* after a decision that lets the pilot's command through (User) the vehicle is pitched forward at
  the vehicle's tilt limit (30 deg), leaning into the pilot's command; after an Override, and at
  the start, it is level (the shield has slowed it, it no longer accelerates);
* it arrives at each pose at the speed the previous decision applied (at least
  :data:`MIN_SPEED`), which sets the time between the poses and so the velocity that the
  predict step and the decision block see.

At each pose one reading of the four ``paper-real`` sonars is taken with the simulator's sensor
models (:class:`~.hand_placed.PlacedSensors`); the ``fastslam`` shield's filter is updated with the
displacement as its control ("a motion model was introduced": the command model with a negligible
lag and small odometry noise), and its decision block decides on the pilot's command. Nothing of
the table is written in: the classes, distances and decisions are what the sensors, the map and
the classifier give. :func:`robustness` reruns the stages under other seeds (other sensor noise and
filter draws) and counts how often each row of the paper comes out.

Entries (``paper_results.json["table1"]``, one per position): ``position`` (1-5), ``d_reactive``
(m: the reactive method's distance along the motion: the echo's distance from the centre, the
range (3 m) when its sonar reads no echo; None where no sonar faces the motion), ``d_mapping``
(m: from the best particle to the first non-free cell of its map in the volume of Fig. 4),
``class`` (``"U"``/``"O"``: that cell's class) and ``decision`` (``"User"``/``"Override"``); and, for
the record, ``x_m`` (true position), ``pitch_deg``, ``speed_mps`` (the vehicle's speed),
``level`` (threat level) and ``reactive_decision`` (what the reactive shield would do).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from safeteleop_gym.geometry import rotation
from safeteleop_gym.reproduce import PAPER as _PAPER
from safeteleop_gym.reproduce.hand_placed import PlacedSensors
from safeteleop_gym.sensor_frame import SensorLayout
from safeteleop_gym.vehicle.params import QuadrotorParams

POSITIONS = (0.75, 1.66, 2.05, 2.72, 3.89)
"""m: true x of the five hand-placed poses (y = 0.5, z = 1.5)."""
LATERAL = 0.5
HEIGHT = 1.5
WALL_X = 5.3
"""m: face of the wall the pilot flies at."""
PILOT_SPEED = 1.0
"""m/s along +x: the constant command of the user (an indoor pace; 0.2 of full speed)."""
MIN_SPEED = 0.1
"""m/s: the slowest the vehicle is taken to move between poses (the pilot keeps pushing)."""
PAPER = _PAPER["table1"]
"""Table I of the paper."""


def _box(center, half_extents) -> dict[str, Any]:
    return {"center": list(center), "half_extents": list(half_extents), "yaw": 0.0}


def _world() -> dict[str, Any]:
    x0, x1, y0, y1, h, t = -1.5, WALL_X, -1.5, 2.5, 3.0, 0.2
    cx, cy, hx, hy = (x0 + x1) / 2, (y0 + y1) / 2, (x1 - x0) / 2, (y1 - y0) / 2
    return {
        "name": "table1-room",
        "bounds": {"min": [x0 - 0.5, y0 - 0.5, 0.0], "max": [x1 + 0.5, y1 + 0.5, h + 0.5]},
        "boxes": [
            _box([x1 + t / 2, cy, h / 2], [t / 2, hy + t, h / 2]),  # the wall ahead
            _box([x0 - t / 2, cy, h / 2], [t / 2, hy + t, h / 2]),
            _box([cx, y0 - t / 2, h / 2], [hx + t, t / 2, h / 2]),
            _box([cx, y1 + t / 2, h / 2], [hx + t, t / 2, h / 2]),
            _box([cx, cy, h + t / 2], [hx + t, hy + t, t / 2]),  # ceiling
        ],
        "cylinders": [],
        "start": {"position": [POSITIONS[0], LATERAL, HEIGHT], "yaw": 0.0},
    }


WORLD = _world()


@dataclass
class Table1Result:
    """``rows`` (the JSON list) and, for the figure, the best particle's map slice at the end."""

    rows: list[dict[str, Any]]
    map_xy: np.ndarray = field(repr=False, default_factory=lambda: np.zeros((0, 0), np.int8))
    map_origin: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(2))
    estimates: np.ndarray = field(repr=False, default_factory=lambda: np.zeros((0, 3)))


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


def run(seed: int = 0) -> Table1Result:
    """The five stages once (``seed``: sensor noise and filter)."""
    from safeteleop_gym.occupancy_grid import UNKNOWN
    from shields import make_shield
    from shields.decision.block import arbitrate
    from shields.reactive import ReactiveShield

    sensors = PlacedSensors(WORLD, "paper-real", seed=seed)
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
    tilt = QuadrotorParams().max_tilt
    scale = np.array([config.max_speed, config.max_speed, config.max_vertical_speed])
    action = np.array([PILOT_SPEED / config.max_speed, 0.0, 0.0, 0.0])
    u = np.array([1.0, 0.0, 0.0])
    start = np.array([POSITIONS[0], LATERAL, HEIGHT])
    slam.reset(position=start, yaw=0.0)
    rows: list[dict[str, Any]] = []
    estimates = []
    previous, speed, pitch = start, 0.0, 0.0
    try:
        for k, x in enumerate(POSITIONS):
            p = np.array([x, LATERAL, HEIGHT])
            frame = sensors.read(p, (0.0, pitch, 0.0))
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

            arb = arbitrate(
                config.classifier,
                config.evasive_speed,
                (PILOT_SPEED, 0.0, 0.0),
                vc,
                d_react,
                d_current,
                along,
            )
            rows.append(
                {
                    "position": k + 1,
                    "d_reactive": shown,
                    "d_mapping": float(d.distance),
                    "class": d.cell,
                    "decision": "Override" if d.overridden else "User",
                    "x_m": float(x),
                    "pitch_deg": math.degrees(pitch),
                    "speed_mps": speed,
                    "level": d.level,
                    "reactive_decision": "User" if arb.pilot_speed_kept else "Override",
                }
            )
            estimates.append(pos)
            # What the decision does to the vehicle on its way to the next pose.
            applied = np.asarray(d.applied_action[:3], dtype=np.float64) * scale
            speed = max(MIN_SPEED, float(np.linalg.norm(applied)))
            pitch = 0.0 if d.overridden else tilt
            previous = p
        full = slam.map_classes()
    finally:
        sensors.close()
    k = int(np.floor((HEIGHT - full.origin[2]) / full.resolution))
    return Table1Result(rows, np.array(full.data[:, :, k]), full.origin[:2].copy(), np.array(estimates))


def matches(rows: list[dict[str, Any]]) -> dict[str, bool]:
    """Which rows of the paper's table these entries reproduce (classes, decisions, reactive blanks)."""
    return {
        "class": [r["class"] for r in rows] == PAPER["class"],
        "decision": [r["decision"] for r in rows] == PAPER["decision"],
        "reactive": [r["d_reactive"] is None for r in rows] == [v is None for v in PAPER["d_reactive"]],
    }


def robustness(seeds: int = 20, first: int = 0) -> dict[str, Any]:
    """How many of ``seeds`` seeds reproduce each row of the paper's Table I pattern."""
    counts = {"class": 0, "decision": 0, "reactive": 0, "all": 0}
    for s in range(first, first + seeds):
        m = matches(run(seed=s).rows)
        for key, ok in m.items():
            counts[key] += int(ok)
        counts["all"] += int(all(m.values()))
    return {"seeds": seeds, **counts}
