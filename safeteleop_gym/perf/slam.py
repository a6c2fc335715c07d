"""``safeteleop perf slam``: FastSLAM update time and memory, and the map/pose experiment.

The filter is fed a recorded flight: by default 60 s in the ``room`` world (four pillars) through
the simulator (``gym.make("SafeTeleop/Quadrotor-v0", world="room", task="free")``, paper-sim
sensors), the vehicle following an ellipse round the middle pillar under smooth velocity commands
while yawing slowly. ``--source synthetic`` replaces the simulator by an exact analytic ray caster
and a first-order vehicle (no PyBullet needed). Each configuration replays the flight once to warm
up (and compile), then times every :meth:`FastSLAM.update` of a second replay: median and 90th
percentile of wall-clock and of process CPU time (the machine may be shared), the memory the maps
hold (tile tables and pool) and the process's peak resident set size.

Targets (issue 3): the paper's configuration (10 particles, 1 m cells, paper-sim sensors) at most
100 us per update (median); 100 particles at 0.25 m at most 3 ms and 400 MB.

``--experiment`` runs the accuracy study instead: on the same flight, for several seeds, the mean
position error of the filter against dead reckoning with the same motion model
(``measurement_update=False``) and against the commands integrated without noise, and the share of
the cells the best particle has observed that agree with ``World.occupancy_grid``.
"""

from __future__ import annotations

import argparse
import json
import math
import resource
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from safeteleop_gym.geometry import rotation
from safeteleop_gym.sensor_frame import SensorFrame, SensorLayout, SonarStatus

TARGETS = {
    "paper": {"particles": 10, "resolution": 1.0, "median_us": 100.0},
    "large": {"particles": 100, "resolution": 0.25, "median_us": 3000.0, "memory_mb": 400.0},
}


# ----------------------------------------------------------------------------- a recorded flight


def cast_rays(world, origins: np.ndarray, dirs: np.ndarray) -> np.ndarray:
    """Distance (R,) along unit rays to the first obstacle or the floor of ``world``; inf for none.

    Exact for the world's primitives: yawed boxes by slabs in the box frame, vertical cylinders by
    their side and caps, the floor as the plane ``z = floor_z``.
    """
    o = np.asarray(origins, dtype=np.float64)
    d = np.asarray(dirs, dtype=np.float64)
    best = np.full(len(o), np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        down = d[:, 2] < 0
        t_floor = np.where(down, (world.floor_z - o[:, 2]) / d[:, 2], np.inf)
        best = np.minimum(best, np.where(t_floor >= 0, t_floor, np.inf))
        boxes, cylinders = world.packed
        for cx, cy, cz, ex, ey, ez, c, s in boxes:
            rel = o - (cx, cy, cz)
            lo_ = np.stack([c * rel[:, 0] + s * rel[:, 1], -s * rel[:, 0] + c * rel[:, 1], rel[:, 2]], axis=1)
            ld = np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1], d[:, 2]], axis=1)
            e = np.array([ex, ey, ez])
            t1 = (-e - lo_) / ld
            t2 = (e - lo_) / ld
            parallel = ld == 0
            inside = np.abs(lo_) <= e
            tmin = np.where(parallel, np.where(inside, -np.inf, np.inf), np.minimum(t1, t2))
            tmax = np.where(parallel, np.where(inside, np.inf, -np.inf), np.maximum(t1, t2))
            near = tmin.max(axis=1)
            far = tmax.min(axis=1)
            hit = (near <= far) & (far >= 0)
            best = np.minimum(best, np.where(hit, np.maximum(near, 0.0), np.inf))
        for cx, cy, cz, r, hh in cylinders:
            px = o[:, 0] - cx
            py = o[:, 1] - cy
            a = d[:, 0] ** 2 + d[:, 1] ** 2
            b = px * d[:, 0] + py * d[:, 1]
            q = px * px + py * py - r * r
            disc = b * b - a * q
            root = np.sqrt(np.maximum(disc, 0.0))
            side_lo = np.where(a > 0, (-b - root) / a, np.where(q <= 0, -np.inf, np.inf))
            side_hi = np.where(a > 0, (-b + root) / a, np.where(q <= 0, np.inf, -np.inf))
            miss_side = (a > 0) & (disc < 0)
            z1 = (cz - hh - o[:, 2]) / d[:, 2]
            z2 = (cz + hh - o[:, 2]) / d[:, 2]
            zpar = d[:, 2] == 0
            zin = np.abs(o[:, 2] - cz) <= hh
            zlo = np.where(zpar, np.where(zin, -np.inf, np.inf), np.minimum(z1, z2))
            zhi = np.where(zpar, np.where(zin, np.inf, -np.inf), np.maximum(z1, z2))
            near = np.maximum(side_lo, zlo)
            far = np.minimum(side_hi, zhi)
            hit = ~miss_side & (near <= far) & (far >= 0)
            best = np.minimum(best, np.where(hit, np.maximum(near, 0.0), np.inf))
    return best


def _cone(fov: float) -> np.ndarray:
    """13 rays about +x: boresight, 6 at a quarter of the FoV, 6 on the edge."""
    a = 0.5 * fov
    rays = [(1.0, 0.0, 0.0)]
    for t, off in ((0.5 * a, math.pi / 6), (a, 0.0)):
        for k in range(6):
            p = off + k * math.pi / 3
            rays.append((math.cos(t), math.sin(t) * math.cos(p), math.sin(t) * math.sin(p)))
    return np.array(rays)


def _frame_of(direction: np.ndarray) -> np.ndarray:
    x = direction / np.linalg.norm(direction)
    helper = np.array([0.0, 0.0, 1.0]) if abs(x[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    y = np.cross(helper, x)
    y /= np.linalg.norm(y)
    return np.stack([x, y, np.cross(x, y)], axis=1)


@dataclass
class Flight:
    """A recorded flight: what the filter sees and what really happened."""

    frames: list[SensorFrame]
    controls: np.ndarray  # (T, 4) commanded (vx, vy, vz, yaw_rate)
    truth: np.ndarray  # (T, 3) position after each period
    dt: float
    start: np.ndarray  # (3,)


def synthetic_flight(
    world,
    layout: SensorLayout,
    seconds: float = 60.0,
    dt: float = 0.05,
    seed: int = 0,
    tau: float = 0.46,
    noise_std: float = 0.02,
) -> Flight:
    """A smooth loop around the middle of ``world`` (an ellipse, slowly yawing), with sonar frames.

    The vehicle follows the commands through a first-order lag of time constant ``tau`` (s), tilting
    with its acceleration; the commands track the ellipse with a little position feedback.
    """
    rng = np.random.default_rng(seed)
    lo, hi = world.bounds_min, world.bounds_max
    centre = 0.5 * (lo + hi)
    radii = 0.36 * (hi[:2] - lo[:2])
    omega = 2 * math.pi / 20.0

    def target(t):
        p = np.array(
            [
                centre[0] + radii[0] * math.cos(omega * t),
                centre[1] + radii[1] * math.sin(omega * t),
                1.5 + 0.3 * math.sin(0.5 * omega * t),
            ]
        )
        v = np.array(
            [
                -radii[0] * omega * math.sin(omega * t),
                radii[1] * omega * math.cos(omega * t),
                0.15 * omega * math.cos(0.5 * omega * t),
            ]
        )
        return p, v

    x, v = target(0.0)
    x = x.copy()
    v = np.zeros(3)
    start = x.copy()
    cones = [(_frame_of(d) @ _cone(f).T).T for d, f in zip(layout.directions, layout.fov, strict=True)]
    frames, controls, truth = [], [], []
    yaw = 0.0
    n = int(round(seconds / dt))
    for i in range(n):
        t = i * dt
        p_ref, v_ref = target(t + dt)
        u = v_ref + 0.8 * (p_ref - x)
        yaw_rate = 0.3 * math.sin(0.2 * t)
        a_ = math.exp(-dt / tau)
        acc = (u - v) / tau
        x = x + u * dt + (v - u) * tau * (1 - a_)
        v = u + (v - u) * a_
        yaw += yaw_rate * dt
        # Accelerating tilts the vehicle: pitch forward along the acceleration (small angles, g = 9.81).
        ab = rotation(0, 0, -yaw) @ acc
        att = np.array([-math.atan2(ab[1], 9.81), math.atan2(ab[0], 9.81), yaw])
        r = rotation(*att)
        origins, dirs, owner = [], [], []
        for s in range(layout.n):
            origin = x + r @ layout.positions[s]
            for ray in cones[s]:
                origins.append(origin)
                dirs.append(r @ ray)
                owner.append(s)
        dist = cast_rays(world, np.array(origins), np.array(dirs))
        owner = np.array(owner)
        ranges = np.array([dist[owner == s].min() for s in range(layout.n)])
        status = np.where(ranges <= layout.max_range, SonarStatus.VALID, SonarStatus.NO_ECHO).astype(np.int8)
        noisy = ranges + noise_std * rng.standard_normal(layout.n)
        sonar = np.where(
            status == SonarStatus.VALID, np.clip(noisy, layout.min_range, layout.max_range), layout.max_range
        )
        altitude = x[2] - world.floor_z + noise_std * rng.standard_normal()
        if not layout.has_altimeter:
            altitude = math.nan
        frames.append(SensorFrame(t + dt, sonar, status, altitude, att, v, layout))
        controls.append([*u, yaw_rate])
        truth.append(x.copy())
    return Flight(frames, np.array(controls), np.array(truth), dt, start)


def paper_sim_layout() -> SensorLayout:
    """The ``paper-sim`` sonar layout (six sonars, 30 deg, 5 m, altimeter)."""
    from safeteleop_gym.sensors.presets import load_sensors

    return load_sensors("paper-sim")[0]


def record_env_flight(world: str = "room", seconds: float = 60.0, seed: int = 0) -> Flight:
    """Fly the simulator round an ellipse in the middle of ``world`` and record what FastSLAM needs.

    The pilot steers by the true position (this is a recording, not a shield's view): the command
    tracks a point running round an ellipse over 20 s per lap, at most 2.5 m/s, yawing slowly.
    """
    import gymnasium as gym

    import safeteleop_gym  # noqa: F401  (registers the environment)

    env = gym.make("SafeTeleop/Quadrotor-v0", world=world, task="free")
    try:
        unwrapped = env.unwrapped
        _, info = env.reset(seed=seed)
        w = unwrapped.world
        scale = unwrapped.action_scales.vector
        dt = unwrapped.dt
        lo, hi = w.bounds_min, w.bounds_max
        centre = 0.5 * (lo + hi)
        radii = 0.36 * (hi[:2] - lo[:2])
        start = np.array(info["position"], dtype=np.float64)
        omega = 2 * math.pi / 20.0
        phase = math.atan2((start[1] - centre[1]) / radii[1], (start[0] - centre[0]) / radii[0])
        frames, controls, truth = [], [], []
        pos = start
        for i in range(int(round(seconds / dt))):
            t = i * dt + 0.5
            a = omega * t + phase
            p_ref = np.array([centre[0] + radii[0] * math.cos(a), centre[1] + radii[1] * math.sin(a), 1.5])
            v_ref = np.array([-radii[0] * omega * math.sin(a), radii[1] * omega * math.cos(a), 0.0])
            cmd = v_ref + 0.8 * (p_ref - pos)
            cmd[:2] = np.clip(cmd[:2], -2.5, 2.5)
            cmd[2] = np.clip(cmd[2], -1.0, 1.0)
            action = np.clip(np.array([*cmd, 0.3 * math.sin(0.2 * i * dt)]) / scale, -1.0, 1.0)
            _, _, terminated, truncated, info = env.step(action.astype(np.float32))
            frames.append(info["sensors"])
            controls.append(action * scale)
            truth.append(np.array(info["position"], dtype=np.float64))
            pos = truth[-1]
            if terminated or truncated:
                break
    finally:
        env.close()
    return Flight(frames, np.array(controls), np.array(truth), dt, start)


def load_flight(source: str, world_name: str, seconds: float, seed: int) -> tuple[Flight, object]:
    """The flight to replay and its world: ``source`` is ``"env"`` or ``"synthetic"``."""
    from safeteleop_gym.worlds import load_world

    world = load_world(world_name)
    if source == "env":
        return record_env_flight(world_name, seconds, seed), world
    return synthetic_flight(world, paper_sim_layout(), seconds=seconds, seed=seed), world


# ----------------------------------------------------------------------------- timing


@dataclass
class Timing:
    particles: int
    resolution: float
    median_us: float
    p90_us: float
    cpu_median_us: float
    map_mb: float
    tiles: int
    resamples: int


def time_filter(flight: Flight, particles: int, resolution: float, seed: int = 0, **params) -> Timing:
    """Replay ``flight`` twice through a fresh filter; time every update of the second replay."""
    from shields.fastslam import FastSLAM

    layout = flight.frames[0].layout
    slam = FastSLAM(layout, num_particles=particles, resolution=resolution, seed=seed, **params)
    wall = np.empty(len(flight.frames))
    cpu = np.empty(len(flight.frames))
    peak_bytes = 0
    for _ in range(2):
        slam.reset(flight.start)
        for i, (frame, u) in enumerate(zip(flight.frames, flight.controls, strict=True)):
            c0 = time.thread_time()
            t0 = time.perf_counter()
            slam.update(frame, u, flight.dt)
            wall[i] = time.perf_counter() - t0
            cpu[i] = time.thread_time() - c0
            if i % 50 == 0:
                peak_bytes = max(peak_bytes, slam.memory_bytes())
    peak_bytes = max(peak_bytes, slam.memory_bytes())
    return Timing(
        particles,
        resolution,
        float(np.median(wall) * 1e6),
        float(np.percentile(wall, 90) * 1e6),
        float(np.median(cpu) * 1e6),
        peak_bytes / 1e6,
        slam.maps.tiles_in_use,
        slam.resample_count,
    )


def peak_rss_mb() -> float:
    """Peak resident set size of this process so far, MB."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def sweep_plot(
    flight: Flight,
    path: Path,
    particles=(10, 25, 50, 100, 200),
    resolutions=(1.0, 0.5, 0.25, 0.1),
    seed: int = 0,
) -> list[Timing]:
    """Median update CPU time and map memory against particles, one line per resolution (PNG at ``path``).

    CPU time rather than wall-clock, so that a shared machine's load does not bend the curves."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = []
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    for res in resolutions:
        line = []
        for n in particles:
            tm = time_filter(flight, n, res, seed)
            rows.append(tm)
            line.append(tm)
            print(
                f"  {n:4d} particles  {res:5.2f} m  median {tm.median_us:9.1f} us "
                f"(cpu {tm.cpu_median_us:9.1f})  maps {tm.map_mb:7.1f} MB",
                flush=True,
            )
        ax[0].plot(particles, [t.cpu_median_us / 1e3 for t in line], "o-", label=f"{res:g} m")
        ax[1].plot(particles, [t.map_mb for t in line], "o-", label=f"{res:g} m")
    ax[0].set(
        xlabel="particles",
        ylabel="median update, CPU time (ms)",
        xscale="log",
        yscale="log",
        title="FastSLAM update cost (paper-sim sensors)",
    )
    ax[1].set(xlabel="particles", ylabel="map memory (MB)", xscale="log", yscale="log", title="map memory")
    for a in ax:
        a.grid(True, which="both", alpha=0.3)
        a.legend(title="cell")
    ax[0].axhline(3.0, color="grey", ls="--", lw=0.8)
    ax[0].axhline(0.1, color="grey", ls=":", lw=0.8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return rows


# ----------------------------------------------------------------------------- accuracy


def map_agreement(slam, world) -> tuple[float, int]:
    """Share of the best particle's observed cells whose class matches ground truth, and their count.

    Ground truth is ``world.occupancy_grid`` on the map's own grid (same origin and shape)."""
    from safeteleop_gym.occupancy_grid import OCCUPIED, UNKNOWN

    grid = slam.map_classes()
    truth = world.occupancy_grid(grid.resolution, origin=grid.origin, shape=grid.shape).data
    seen = grid.data != UNKNOWN
    return float(((grid.data == OCCUPIED) == truth)[seen].mean()), int(seen.sum())


def map_quality(slam, world) -> dict:
    """How the best particle's map compares with ground truth on the map's own grid.

    ``agreement``: share of the observed cells (not unknown) whose class matches the truth;
    ``recall``: share of the observed obstacle cells (occupied in truth, floor cells left out)
    that the map marks occupied: whether the map keeps what it saw; ``precision``: share of the
    cells marked occupied that are occupied in truth (floor included).
    """
    from shields.fastslam import OCCUPIED, UNKNOWN

    grid = slam.map_classes()
    truth = world.occupancy_grid(grid.resolution, origin=grid.origin, shape=grid.shape).data
    seen = grid.data != UNKNOWN
    occupied = grid.data == OCCUPIED
    z_lo = grid.origin[2] + grid.resolution * np.arange(grid.shape[2])
    above_floor = np.broadcast_to(z_lo >= world.floor_z - 1e-9, grid.shape)
    obstacles = seen & truth & above_floor
    return {
        "agreement": float((occupied == truth)[seen].mean()),
        "recall": float(occupied[obstacles].mean()) if obstacles.any() else math.nan,
        "precision": float(truth[occupied].mean()) if occupied.any() else math.nan,
        "observed_cells": int(seen.sum()),
        "observed_obstacle_cells": int(obstacles.sum()),
    }


MAP_QUALITY_CONFIGS = ((10, 1.0), (10, 0.5), (30, 0.25))
"""(particles, resolution): the paper's configuration, the guard's, and the fine map."""


def map_quality_study(
    flight: Flight,
    world,
    seeds=range(3),
    configs=MAP_QUALITY_CONFIGS,
    rules=("any", "covered", "centre"),
    guard: bool = True,
) -> list[dict]:
    """The map after ``flight`` per configuration and clearing rule (``clear_occupied``), over seeds;
    with ``guard``, also the map ``fastslam-guard`` decides on (:func:`guard_map_run`)."""
    from shields.fastslam import FastSLAM

    rows = []
    for n, res in configs:
        for rule in rules:
            runs = []
            for seed in seeds:
                slam = FastSLAM(
                    flight.frames[0].layout, num_particles=n, resolution=res, seed=seed, clear_occupied=rule
                )
                slam.reset(flight.start)
                for frame, u in zip(flight.frames, flight.controls, strict=True):
                    slam.update(frame, u, flight.dt)
                runs.append(map_quality(slam, world))
            row = {"particles": n, "resolution": res, "clear_occupied": rule, "seeds": len(runs)}
            for key in ("agreement", "recall", "precision"):
                values = [r[key] for r in runs]
                row[key], row[key + "_min"] = float(np.mean(values)), float(np.min(values))
            row["observed_obstacle_cells"] = int(np.mean([r["observed_obstacle_cells"] for r in runs]))
            rows.append(row)
    if guard:
        for name, per_particle in (("guard", False), ("guard/pp", True)):
            runs = [guard_map_run(flight, world, seed, per_particle) for seed in seeds]
            row = {"particles": 10, "resolution": 0.5, "clear_occupied": name, "seeds": len(runs)}
            for key in ("agreement", "recall", "precision"):
                values = [r[key] for r in runs]
                row[key], row[key + "_min"] = float(np.mean(values)), float(np.min(values))
            row["observed_obstacle_cells"] = int(np.mean([r["observed_obstacle_cells"] for r in runs]))
            rows.append(row)
    return rows


def guard_map_run(flight: Flight, world, seed: int, per_particle: bool = False) -> dict:
    """The map ``fastslam-guard`` decides on after ``flight``: its FastSLAM (0.5 m, 19-ray cones, grid
    faces off the start) with the obstacle memory kept over the window it reads each step; with
    ``per_particle``, one memory per particle, following resampling (``guard/pp`` in the table),
    instead of the guard's one memory of whatever the best particle showed."""
    from shields.fastslam import FREE, OCCUPIED, UNKNOWN, FastSLAM
    from shields.fastslam.floor_echo import FloorEchoFilter
    from shields.fastslam_guard import GUARD_SLAM_DEFAULTS
    from shields.obstacle_memory import ObstacleMemory

    layout = flight.frames[0].layout
    res = 0.5
    params = {**GUARD_SLAM_DEFAULTS, "grid_offset": (0.5 * res, 0.5 * res, 0.0)}
    params.pop("velocity_time_constant"), params.pop("velocity_noise")  # the recorded commands drive it
    slam = FastSLAM(layout, num_particles=10, resolution=res, seed=seed, **params)
    slam.reset(flight.start)
    memory = ObstacleMemory(layout, slam.shape, slam.params.echo_margin, particles=10 if per_particle else 1)
    floor = FloorEchoFilter(layout)
    for frame, u in zip(flight.frames, flight.controls, strict=True):
        seen = floor(frame)
        slam.update(seen, u, flight.dt)
        if per_particle:
            if slam.resample_source is not None:
                memory.resample(slam.resample_source)
            memory.particle = slam.best_index
        pos = slam.pose()
        memory.carve(slam.grid_origin, res, pos, 0.38)
        memory.apply(slam.map_classes(window=(pos, 7.7)), slam.grid_origin, seen, pos)

    class _Guarded:  # the map the block sees: FastSLAM's classes, remembered cells occupied
        def map_classes(self):
            g = slam.map_classes()
            data = g.data.copy()
            data[(data == UNKNOWN) & memory.carved] = FREE
            data[memory.kept] = OCCUPIED
            return type(g)(data, g.origin, g.resolution)

    return map_quality(_Guarded(), world)


def print_map_quality(rows: list[dict]) -> None:
    print(
        f"{'config':>14}  {'clearing':<8} {'recall (min)':>14} {'agreement (min)':>16} {'precision':>10} "
        f"{'obstacle cells':>15}"
    )
    for r in rows:
        print(
            f"{r['particles']:4d} @ {r['resolution']:4.2f} m  {r['clear_occupied']:<8} "
            f"{r['recall']:6.3f} ({r['recall_min']:.3f}) {r['agreement']:8.3f} ({r['agreement_min']:.3f}) "
            f"{r['precision']:10.3f} {r['observed_obstacle_cells']:15d}"
        )


def accuracy_run(
    flight: Flight,
    world,
    particles: int,
    resolution: float,
    seed: int,
    measurement_update: bool = True,
    **params,
) -> dict:
    """Mean and final position error (m) and map agreement of one filter over ``flight``."""
    from shields.fastslam import FastSLAM

    slam = FastSLAM(
        flight.frames[0].layout,
        num_particles=particles,
        resolution=resolution,
        seed=seed,
        measurement_update=measurement_update,
        **params,
    )
    slam.reset(flight.start)
    errors = np.empty(len(flight.frames))
    for i, (frame, u, x) in enumerate(zip(flight.frames, flight.controls, flight.truth, strict=True)):
        slam.update(frame, u, flight.dt)
        errors[i] = np.linalg.norm(slam.pose() - x)
    agree, seen = map_agreement(slam, world)
    return {
        "mean_error_m": float(errors.mean()),
        "final_error_m": float(errors[-1]),
        "agreement": agree,
        "observed_cells": seen,
    }


NOISIER = {"velocity_noise": 0.2, "position_noise": 0.02}
"""A motion model four times less sure of itself than the default (as for a real vehicle)."""

EXPERIMENT_CONFIGS = ((30, 0.25, {}), (10, 1.0, {}), (30, 1.0, {}), (30, 0.25, NOISIER))


def experiment(flight: Flight, world, seeds=range(5), configs=EXPERIMENT_CONFIGS) -> list[dict]:
    """The filter against dead reckoning with the same model, per configuration, over ``seeds``."""
    rows = []
    for n, res, params in configs:
        label = " (noise x4)" if params else ""
        for mode in ("fastslam", "dead reckoning"):
            runs = [accuracy_run(flight, world, n, res, s, mode == "fastslam", **params) for s in seeds]
            rows.append(
                {
                    "particles": n,
                    "resolution": res,
                    "mode": mode + label,
                    "params": params,
                    "seeds": len(runs),
                    "mean_error_m": float(np.mean([r["mean_error_m"] for r in runs])),
                    "mean_error_sd_m": float(np.std([r["mean_error_m"] for r in runs])),
                    "final_error_m": float(np.mean([r["final_error_m"] for r in runs])),
                    "agreement": float(np.mean([r["agreement"] for r in runs])),
                    "agreement_min": float(np.min([r["agreement"] for r in runs])),
                    "observed_cells": int(np.mean([r["observed_cells"] for r in runs])),
                    "per_seed_error_m": [r["mean_error_m"] for r in runs],
                }
            )
        if not params:
            exact = accuracy_run(flight, world, 1, res, 0, False, velocity_noise=0.0, position_noise=0.0)
            rows.append(
                {
                    "particles": 1,
                    "resolution": res,
                    "mode": "commands integrated, no noise",
                    "params": {},
                    "seeds": 1,
                    **exact,
                }
            )
    return rows


def print_experiment(rows: list[dict]) -> None:
    print(
        f"{'config':>14}  {'mode':<30} {'mean err (m)':>14} {'final (m)':>10} {'agreement':>10} {'cells':>7}"
    )
    for r in rows:
        sd = f" +- {r['mean_error_sd_m']:.3f}" if "mean_error_sd_m" in r else ""
        err = f"{r['mean_error_m']:.3f}{sd}"
        agree = f"{100 * r['agreement']:.1f} %"
        print(
            f"{r['particles']:4d} @ {r['resolution']:4.2f} m  {r['mode']:<30} {err:>14} "
            f"{r['final_error_m']:10.3f} {agree:>10} {r['observed_cells']:7d}"
        )


# ----------------------------------------------------------------------------- command line


def octomap_ratios(flight: Flight, timings: list[dict]) -> list[dict]:
    """OctoMap's insertion of the same rays per frame (:mod:`.octomap_anchor`) beside each timing."""
    from safeteleop_gym.perf.octomap_anchor import time_octomap
    from shields.fastslam.config import FastSLAMParams

    rings = FastSLAMParams().cone_rings
    rows = []
    for res in sorted({t["resolution"] for t in timings}):
        anchor = time_octomap(flight, res, rings)
        rows.append({"octomap": anchor})
        print(
            f"OctoMap {res:5.2f} m: {anchor['median_us']:8.1f} us CPU per frame (median) inserting "
            f"{anchor['rays_per_frame']:.0f} rays into one map"
        )
        for t in timings:
            if t["resolution"] == res:
                per_particle = t["cpu_median_us"] / t["particles"]
                print(
                    f"  FastSLAM {t['particles']:4d} particles: {per_particle:8.1f} us CPU per particle; "
                    f"OctoMap / FastSLAM per particle = {anchor['median_us'] / per_particle:.1f}x"
                )
    return rows


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--world", default="room", help="world preset to fly in (default: room)")
    parser.add_argument(
        "--source",
        choices=("env", "synthetic"),
        default="env",
        help="record the flight with the simulator (default) or the analytic caster",
    )
    parser.add_argument("--seconds", type=float, default=60.0, help="length of the replayed flight, s")
    parser.add_argument("--particles", type=int, nargs="*", help="time only these particle counts")
    parser.add_argument("--resolution", type=float, nargs="*", help="time only these cell sizes, m")
    parser.add_argument("--sweep", metavar="PNG", help="also sweep 10-200 particles x 1-0.1 m; plot to PNG")
    parser.add_argument(
        "--experiment",
        action="store_true",
        help="run the accuracy study (filter vs dead reckoning, map agreement)",
    )
    parser.add_argument(
        "--map-quality",
        action="store_true",
        help="the map-quality benchmark: recall of observed obstacle cells and agreement, per clearing rule",
    )
    parser.add_argument("--seeds", type=int, default=5, help="seeds of the accuracy study")
    parser.add_argument(
        "--octomap",
        action="store_true",
        help="also time OctoMap inserting the same rays into one map (needs octomap-python)",
    )
    parser.add_argument("--json", metavar="PATH", help="write the results as JSON")
    parser.add_argument("--seed", type=int, default=0)


def run(args: argparse.Namespace) -> int:
    flight, world = load_flight(args.source, args.world, args.seconds, args.seed)
    print(
        f"FastSLAM on a {len(flight.frames) * flight.dt:g} s {args.source} flight in '{args.world}' "
        f"({len(flight.frames)} updates, paper-sim sensors)"
    )
    if args.map_quality:
        rows = map_quality_study(flight, world, seeds=range(args.seeds))
        print_map_quality(rows)
        if args.json:
            Path(args.json).write_text(json.dumps({"map_quality": rows}, indent=1))
        return 0
    if args.experiment:
        rows = experiment(flight, world, seeds=range(args.seeds))
        print_experiment(rows)
        if args.json:
            Path(args.json).write_text(json.dumps({"experiment": rows}, indent=1))
        return 0
    if args.particles or args.resolution:
        configs = [(n, r) for n in (args.particles or [10]) for r in (args.resolution or [1.0])]
    else:
        configs = [(t["particles"], t["resolution"]) for t in TARGETS.values()]
    results = []
    ok = True
    for n, res in configs:
        tm = time_filter(flight, n, res, args.seed)
        results.append(asdict(tm))
        verdict = ""
        for name, target in TARGETS.items():
            if (target["particles"], target["resolution"]) == (n, res):
                limit_mb = target.get("memory_mb", math.inf)
                passed = tm.median_us <= target["median_us"] and tm.map_mb <= limit_mb
                ok &= passed
                verdict = f"  [{name} target: {'met' if passed else 'MISSED'}]"
        print(
            f"{n:4d} particles  {res:5.2f} m   median {tm.median_us:8.1f} us "
            f"(cpu {tm.cpu_median_us:8.1f})   p90 {tm.p90_us:8.1f} us   maps {tm.map_mb:6.1f} MB   "
            f"tiles {tm.tiles:6d}   resamples {tm.resamples:4d}{verdict}"
        )
    print(f"peak RSS of this process: {peak_rss_mb():.0f} MB")
    if args.octomap:
        results += octomap_ratios(flight, results)
    if args.sweep:
        print(f"sweep -> {args.sweep}")
        results += [asdict(t) for t in sweep_plot(flight, Path(args.sweep), seed=args.seed)]
    if args.json:
        out = {"results": results, "peak_rss_mb": peak_rss_mb()}
        Path(args.json).write_text(json.dumps(out, indent=1))
    return 0 if ok else 1


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_arguments(parser)
    sys.exit(run(parser.parse_args()))
