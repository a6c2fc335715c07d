"""``safeteleop perf slam``: FastSLAM update time and memory.

The filter is fed a recorded flight: by default a synthetic one, a smooth loop around the pillars of
the ``room`` world whose sonar frames come from an exact analytic ray caster (boxes, cylinders and
the floor; the cone sampled by 13 rays, 2 cm noise), so the benchmark needs neither PyBullet nor the
environment. Each configuration replays the whole flight once to warm up (and compile), then times
every :meth:`FastSLAM.update` of a second replay; it reports the median and 90th percentile and the
memory the maps hold (tile tables and pool), and the process's peak resident set size.

Targets (issue 3): the paper's configuration (10 particles, 1 m cells, paper-sim sensors) at most
100 us per update (median); 100 particles at 0.25 m at most 3 ms and 400 MB.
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


def _rotation(roll: float, pitch: float, yaw: float) -> np.ndarray:
    cr, sr, cp, sp, cy, sy = (math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch),
                              math.cos(yaw), math.sin(yaw))  # fmt: skip
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])  # fmt: skip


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


def synthetic_flight(world, layout: SensorLayout, seconds: float = 60.0, dt: float = 0.05, seed: int = 0,
                     tau: float = 0.46, noise_std: float = 0.02) -> Flight:  # fmt: skip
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
        p = np.array([centre[0] + radii[0] * math.cos(omega * t), centre[1] + radii[1] * math.sin(omega * t),
                      1.5 + 0.3 * math.sin(0.5 * omega * t)])  # fmt: skip
        v = np.array([-radii[0] * omega * math.sin(omega * t), radii[1] * omega * math.cos(omega * t),
                      0.15 * omega * math.cos(0.5 * omega * t)])  # fmt: skip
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
        ab = _rotation(0, 0, -yaw) @ acc
        att = np.array([-math.atan2(ab[1], 9.81), math.atan2(ab[0], 9.81), yaw])
        r = _rotation(*att)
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
        sonar = np.where(status == SonarStatus.VALID, np.clip(noisy, layout.min_range, layout.max_range),
                         layout.max_range)  # fmt: skip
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


# ----------------------------------------------------------------------------- timing


@dataclass
class Timing:
    particles: int
    resolution: float
    median_us: float
    p90_us: float
    map_mb: float
    tiles: int
    resamples: int


def time_filter(flight: Flight, particles: int, resolution: float, seed: int = 0, **params) -> Timing:
    """Replay ``flight`` twice through a fresh filter; time every update of the second replay."""
    from shields.fastslam import FastSLAM

    layout = flight.frames[0].layout
    slam = FastSLAM(layout, num_particles=particles, resolution=resolution, seed=seed, **params)
    times = np.empty(len(flight.frames))
    peak_bytes = 0
    for rep in range(2):
        slam.reset(flight.start)
        for i, (frame, u) in enumerate(zip(flight.frames, flight.controls, strict=True)):
            t0 = time.perf_counter()
            slam.update(frame, u, flight.dt)
            times[i] = time.perf_counter() - t0
            if rep == 1 and i % 50 == 0:
                peak_bytes = max(peak_bytes, slam.memory_bytes())
    peak_bytes = max(peak_bytes, slam.memory_bytes())
    return Timing(particles, resolution, float(np.median(times) * 1e6), float(np.percentile(times, 90) * 1e6),
                  peak_bytes / 1e6, slam.maps.tiles_in_use, slam.resample_count)  # fmt: skip


def peak_rss_mb() -> float:
    """Peak resident set size of this process so far, MB."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def sweep_plot(flight: Flight, path: Path, particles=(10, 25, 50, 100, 200),
               resolutions=(1.0, 0.5, 0.25, 0.1), seed: int = 0) -> list[Timing]:  # fmt: skip
    """Median update time against particles, one line per resolution; saved as a PNG at ``path``."""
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
            print(f"  {n:4d} particles  {res:5.2f} m  median {tm.median_us:9.1f} us  "
                  f"maps {tm.map_mb:7.1f} MB", flush=True)  # fmt: skip
        ax[0].plot(particles, [t.median_us / 1e3 for t in line], "o-", label=f"{res:g} m")
        ax[1].plot(particles, [t.map_mb for t in line], "o-", label=f"{res:g} m")
    ax[0].set(xlabel="particles", ylabel="median update time (ms)", xscale="log", yscale="log",
              title="FastSLAM update cost")  # fmt: skip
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


# ----------------------------------------------------------------------------- command line


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--world", default="room", help="world preset or file to fly in (default: room)")
    parser.add_argument("--seconds", type=float, default=60.0, help="length of the replayed flight, s")
    parser.add_argument("--particles", type=int, nargs="*", help="time only these particle counts")
    parser.add_argument("--resolution", type=float, nargs="*", help="time only these cell sizes, m")
    parser.add_argument("--sweep", metavar="PNG", help="also sweep 10-200 particles x 1-0.1 m; plot to PNG")
    parser.add_argument("--json", metavar="PATH", help="write the results as JSON")
    parser.add_argument("--seed", type=int, default=0)


def run(args: argparse.Namespace) -> int:
    from safeteleop_gym.worlds import load_world

    world = load_world(args.world)
    layout = paper_sim_layout()
    flight = synthetic_flight(world, layout, seconds=args.seconds, seed=args.seed)
    print(f"FastSLAM on a {args.seconds:g} s synthetic flight in '{args.world}' "
          f"({len(flight.frames)} updates, paper-sim sensors)")  # fmt: skip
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
        print(f"{n:4d} particles  {res:5.2f} m   median {tm.median_us:9.1f} us   p90 {tm.p90_us:9.1f} us   "
              f"maps {tm.map_mb:7.1f} MB   tiles {tm.tiles:6d}   resamples {tm.resamples:4d}"
              f"{verdict}")  # fmt: skip
    print(f"peak RSS of this process: {peak_rss_mb():.0f} MB")
    if args.sweep:
        print(f"sweep -> {args.sweep}")
        results += [asdict(t) for t in sweep_plot(flight, Path(args.sweep), seed=args.seed)]
    if args.json:
        Path(args.json).write_text(json.dumps({"results": results, "peak_rss_mb": peak_rss_mb()}, indent=1))
    return 0 if ok else 1


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_arguments(parser)
    sys.exit(run(parser.parse_args()))
