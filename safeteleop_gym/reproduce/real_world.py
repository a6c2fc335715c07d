"""The paper's real-world FastSLAM test (Fig. 10-12): sonar readings at hand-placed poses.

Mendes & Ventura, section IV.A: the real vehicle carries only the four sideways sonars (30 deg
cones, 3 m); readings were "recorded with the quadrotor's motors off ... manually placed in the
different poses"; "no knowledge about the motion model", so the predict step is the random walk
(eq. 7-8, sigma_x = sigma_y = 0.3 m, sigma_z = 0) and, with no altimeter, the weights are the
sonar likelihoods alone (eq. 9). Fig. 10 is the map built with the true poses, Fig. 11 the best
particle's map from the same readings without localisation, Fig. 12 the error between the best
particle and the true position at each pose over 10 runs.

Here the readings come from :class:`~.hand_placed.PlacedSensors` (the simulator's ``paper-real``
sonar models at each pose, no dynamics) in :data:`LAB`, a 7 x 4.5 x 3 m room with a cabinet and a
pillar: small enough that a 3 m sonar sees a wall along every axis from most poses, like the
paper's room (in the 12 x 10 m ``room`` preset most poses see no wall ahead or behind, and
position along the room is not observable at all). The vehicle is carried from the right
(x = 6 m) to the left (x = 1 m) in 0.5 m steps facing its way, with :data:`FRAMES_PER_POSE`
readings at each pose; every run replays the same trajectory with its own sensor noise and filter
seed. The true-pose map is FastSLAM's own inverse sensor model on one particle moved by the exact
displacements (no noise, no weighting), so the two maps differ only by localisation.

Summary (:func:`run`): ``positions`` (true, m); ``errors_m`` (runs x positions), the best
particle's distance from the true position after the last reading at each pose;
``mean_error_per_position_m``; ``mean_error_m`` (over runs and positions) and ``run_mean_error_m``
(each run's mean, as a spread over runs); ``position_error_m`` (per position, the spread over
runs); the yardstick ``yardstick_mean_error_m``: the noise-free integration of the same inputs
(FastSLAM without measurement update and without predict noise; the inputs are zero, the vehicle
being carried, so the estimate stays at the start pose); ``random_walk_mean_error_m``: FastSLAM
without measurement update but with the paper's random walk (one particle's drift, a spread over
runs); ``map_agreement``, the share of cells of the flight layer known in the true-pose map that
the best particle's map classifies alike (a spread over runs); and, as an ablation,
``sigma_dist_0_5_mean_error_m``, the same test with ``sigma_dist = 0.5`` m.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from safeteleop_gym.occupancy_grid import UNKNOWN
from safeteleop_gym.reproduce.hand_placed import PlacedSensors
from safeteleop_gym.stats import spread
from shields.fastslam import FastSLAM

RUNS = 10
FRAMES_PER_POSE = 3
SIGMA_XY = 0.3
"""m per update: the paper's random walk (eq. 8)."""
HEIGHT = 1.5
"""m: the vehicle is held mid-way up the room (the centre of the 1 m flight layer)."""


def _box(center, half_extents) -> dict[str, Any]:
    return {"center": list(center), "half_extents": list(half_extents), "yaw": 0.0}


def _lab() -> dict[str, Any]:
    x, y, h, t = 7.0, 4.5, 3.0, 0.2
    return {
        "name": "paper-lab",
        "bounds": {"min": [-0.5, -0.5, 0.0], "max": [x + 0.5, y + 0.5, h + 0.5]},
        "boxes": [
            _box([-t / 2, y / 2, h / 2], [t / 2, y / 2 + t, h / 2]),  # west wall
            _box([x + t / 2, y / 2, h / 2], [t / 2, y / 2 + t, h / 2]),  # east wall
            _box([x / 2, -t / 2, h / 2], [x / 2 + t, t / 2, h / 2]),  # south wall
            _box([x / 2, y + t / 2, h / 2], [x / 2 + t, t / 2, h / 2]),  # north wall
            _box([x / 2, y / 2, h + t / 2], [x / 2 + t, y / 2 + t, t / 2]),  # ceiling
            _box([3.5, 3.9, 0.9], [0.6, 0.6, 0.9]),  # a 1.8 m cabinet against the north wall
        ],
        "cylinders": [{"center": [2.0, 1.0, 1.5], "radius": 0.25, "height": 3.0}],
        "start": {"position": [6.0, 2.25, HEIGHT], "yaw": math.pi},
    }


LAB = _lab()
"""The room of the real-world test (world schema)."""


def trajectory(step: float = 0.5) -> np.ndarray:
    """True positions (P, 3), m: from x = 6 to x = 1 along the room's middle, right to left."""
    xs = np.arange(6.0, 1.0 - 1e-9, -step)
    return np.stack([xs, np.full_like(xs, 2.25), np.full_like(xs, HEIGHT)], axis=1)


YAW = math.pi
"""rad: the vehicle faces its way (-x)."""


@dataclass
class RealWorldResult:
    """``summary`` for the JSON; the maps and trajectories of the figures (world frame, xy cuts)."""

    summary: dict[str, Any]
    positions: np.ndarray = field(repr=False)
    errors: np.ndarray = field(repr=False)
    estimates: np.ndarray = field(repr=False)
    """(P, 3): the best particle after each pose, in the last run."""
    truth_map: np.ndarray = field(repr=False)
    slam_map: np.ndarray = field(repr=False)
    map_origin: np.ndarray = field(repr=False)
    resolution: float = 1.0
    world: dict[str, Any] = field(default_factory=dict, repr=False)


def _layer(grid, z: float) -> np.ndarray:
    k = int(np.floor((z - grid.origin[2]) / grid.resolution))
    return np.array(grid.data[:, :, k])


def _truth_map(sensors: PlacedSensors, poses: np.ndarray, frames: int, seed: int):
    """The map from the same kind of readings with the true poses (Fig. 10)."""
    mapper = FastSLAM(
        sensors.layout,
        num_particles=1,
        resolution=1.0,
        seed=seed,
        measurement_update=False,
        motion_model="command",
        velocity_time_constant=1e-6,
        velocity_noise=0.0,
        position_noise=0.0,
    )
    mapper.reset(position=poses[0], yaw=YAW)
    sensors.reset(seed)
    dt = sensors.period
    previous = poses[0]
    for p in poses:
        for j in range(frames):
            frame = sensors.read(p, (0.0, 0.0, YAW))
            # The exact displacement as a velocity over one period: the particle lands on p.
            control = np.r_[(p - previous) / dt, 0.0] if j == 0 else np.zeros(4)
            mapper.update(frame, control, dt)
            previous = p
    return mapper.map_classes()


def _slam_run(
    sensors: PlacedSensors,
    poses: np.ndarray,
    frames: int,
    seed: int,
    sigma_dist: float,
    measurement_update: bool = True,
    sigma_xy: float = SIGMA_XY,
):
    slam = FastSLAM(
        sensors.layout,
        num_particles=10,
        resolution=1.0,
        seed=seed,
        measurement_update=measurement_update,
        motion_model="random-walk",
        sigma_x=sigma_xy,
        sigma_y=sigma_xy,
        sigma_z=0.0,
        sigma_dist=sigma_dist,
    )
    slam.reset(position=poses[0], yaw=YAW)
    sensors.reset(seed)
    estimates = np.empty_like(poses)
    for i, p in enumerate(poses):
        for _ in range(frames):
            slam.update(sensors.read(p, (0.0, 0.0, YAW)), np.zeros(4), sensors.period)
        estimates[i] = slam.pose()
    return slam, estimates


def _errors(estimates: np.ndarray, poses: np.ndarray) -> np.ndarray:
    return np.linalg.norm(estimates - poses, axis=-1)


def run(
    runs: int = RUNS,
    seed: int = 0,
    frames_per_pose: int = FRAMES_PER_POSE,
    step: float = 0.5,
    sigma_dist: float = 2.0,
    ablation: bool = True,
) -> RealWorldResult:
    """The real-world FastSLAM test over ``runs`` runs (run ``r`` seeded ``seed + r``).

    Parameters
    ----------
    runs : int
        Runs of the full FastSLAM over the same poses (paper: 10).
    seed : int
        Seed of the first run.
    frames_per_pose : int
        Readings taken at each pose (10 Hz sonars).
    step : float
        Distance between poses, m.
    sigma_dist : float
        Sonar likelihood std (eq. 2), m; the paper's 2.
    ablation : bool
        Also run with ``sigma_dist = 0.5`` m and report its mean error.

    Run ``r`` and its random-walk and ablation twins are seeded ``seed + r``.
    """
    if runs < 1 or frames_per_pose < 1:
        raise ValueError(f"runs, frames_per_pose: must be >= 1, got {runs}, {frames_per_pose}")
    poses = trajectory(step)
    sensors = PlacedSensors(LAB, "paper-real", seed=seed)
    try:
        truth = _truth_map(sensors, poses, frames_per_pose, seed)
        truth_xy = _layer(truth, HEIGHT)
        errors = np.empty((runs, len(poses)))
        agreement = []
        slam = estimates = None
        for r in range(runs):
            slam, estimates = _slam_run(sensors, poses, frames_per_pose, seed + r, sigma_dist)
            errors[r] = _errors(estimates, poses)
            mine = _layer(slam.map_classes(), HEIGHT)
            known = truth_xy != UNKNOWN
            agreement.append(float(np.mean(mine[known] == truth_xy[known])))
        _, still = _slam_run(sensors, poses, frames_per_pose, seed, sigma_dist, False, sigma_xy=0.0)
        yardstick = _errors(still, poses)
        walk = np.array(
            [
                _errors(_slam_run(sensors, poses, frames_per_pose, seed + r, sigma_dist, False)[1], poses)
                for r in range(runs)
            ]
        )
        extra = {}
        if ablation:
            e = np.array(
                [
                    _errors(_slam_run(sensors, poses, frames_per_pose, seed + r, 0.5)[1], poses)
                    for r in range(runs)
                ]
            )
            extra["sigma_dist_0_5_mean_error_m"] = spread(e.mean(axis=1))
            extra["mean_error_per_position_sigma_dist_0_5_m"] = e.mean(axis=0)
    finally:
        sensors.close()
    assert slam is not None and estimates is not None
    summary = {
        "runs": runs,
        "frames_per_pose": frames_per_pose,
        "sigma_x": SIGMA_XY,
        "sigma_y": SIGMA_XY,
        "sigma_z": 0.0,
        "sigma_dist": sigma_dist,
        "positions": poses,
        "errors_m": errors,
        "mean_error_per_position_m": errors.mean(axis=0),
        "mean_error_m": float(errors.mean()),
        "run_mean_error_m": spread(errors.mean(axis=1)),
        "position_error_m": [spread(errors[:, i]) for i in range(len(poses))],
        "last_run_errors_m": errors[-1],
        "yardstick_mean_error_m": float(yardstick.mean()),
        "yardstick_errors_m": yardstick,
        "random_walk_mean_error_m": spread(walk.mean(axis=1)),
        "map_agreement": spread(agreement),
        **extra,
    }
    return RealWorldResult(
        summary,
        poses,
        errors,
        estimates,
        truth_xy,
        _layer(slam.map_classes(), HEIGHT),
        truth.origin[:2].copy(),
        truth.resolution,
        LAB,
    )
