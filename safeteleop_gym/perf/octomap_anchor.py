"""An outside yardstick for FastSLAM's map update: OctoMap inserting the same rays into one map.

FastSLAM (``shields.fastslam``) traces, for every particle, each sonar's cone of rays through that
particle's grid: the likelihood of the reading, then the inverse sensor model's update. OctoMap
(Hornung et al., 2013; the ``octomap-python`` binding of the C++ library) is the reference map
representation in robotics, so the question "is a particle's update fast?" has a concrete answer:
how long OctoMap takes to insert the same rays into one map at the same resolution.

For each frame of a recorded flight, from the true pose of the vehicle: for every sonar with an
echo, its cone's rays (:func:`shields.fastslam.cone.layout_rays`, the filter's own ``cone_rings``)
end at the reading, and ``OcTree.insertPointCloud`` frees the cells before the end points and marks
the end points occupied; a ``NO_ECHO`` reading's rays are inserted to ``max_range`` as free space
only (``maxrange`` just short of their end). ``INVALID`` readings are skipped, as FastSLAM skips
them. The end points are computed beforehand; only the insertion calls are timed, by the process's
CPU time (OctoMap may run OpenMP threads; ``OMP_NUM_THREADS=1`` is set before it is loaded, so it
runs on one core like FastSLAM).

OctoMap does less per frame than a FastSLAM particle: no likelihood (no read of the map before the
write), and no copy-on-write between particles. The ratio quoted in ``docs/performance.md`` is
FastSLAM's update divided by its particles, against OctoMap's insertion of one frame.
"""

from __future__ import annotations

import math
import os
import time

import numpy as np

from safeteleop_gym.errors import DependencyNotInstalled
from safeteleop_gym.geometry import rotation
from safeteleop_gym.sensor_frame import SonarStatus


def _octomap():
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    try:
        import octomap
    except ImportError as e:
        raise DependencyNotInstalled(
            "the OctoMap yardstick needs octomap-python: pip install 'safeteleop-gym[octomap]'"
        ) from e
    return octomap


def frame_clouds(flight, rings: int) -> list[list[tuple[np.ndarray, np.ndarray, float]]]:
    """Per frame, per sonar with evidence: ``(end points (K, 3), origin (3,), maxrange)``.

    ``flight`` is a :class:`safeteleop_gym.perf.slam.Flight`; rays are cast from the true pose
    (``flight.truth``) with the frame's attitude, as the filter casts them from a particle.
    """
    from shields.fastslam.cone import layout_rays

    layout = flight.frames[0].layout
    dirs_body = layout_rays(layout, rings)  # (S, K, 3)
    offsets = np.asarray(layout.positions, dtype=np.float64)
    max_range = np.asarray(layout.max_range, dtype=np.float64)
    clouds = []
    for frame, position in zip(flight.frames, flight.truth, strict=True):
        roll, pitch, yaw = frame.attitude.tolist()
        per_sonar = []
        if all(map(math.isfinite, (roll, pitch, yaw))):
            r = rotation(roll, pitch, yaw)
            for s in range(layout.n):
                status = int(frame.sonar_status[s])
                z = float(frame.sonar_range[s])
                origin = position + r @ offsets[s]
                rays = dirs_body[s] @ r.T
                if status == SonarStatus.VALID and math.isfinite(z) and 0.0 <= z <= max_range[s]:
                    per_sonar.append((origin + rays * z, origin, -1.0))
                elif status == SonarStatus.NO_ECHO:
                    # End points just beyond max_range with maxrange = max_range: free space only.
                    reach = max_range[s] * (1.0 + 1e-6)
                    per_sonar.append((origin + rays * reach, origin, float(max_range[s])))
        clouds.append(per_sonar)
    return clouds


def time_octomap(flight, resolution: float, rings: int, repeats: int = 2) -> dict:
    """Median CPU time of one frame's insertion into one ``OcTree(resolution)``, over the flight.

    The flight is inserted ``repeats`` times into a fresh tree each time; the last pass is timed
    (the first warms caches, as FastSLAM's first replay does).
    """
    octomap = _octomap()
    clouds = frame_clouds(flight, rings)
    per_frame = np.empty(len(clouds))
    rays = sum(len(c[0]) for frame in clouds for c in frame)
    tree = None
    for _ in range(max(1, repeats)):
        tree = octomap.OcTree(resolution)
        for i, frame in enumerate(clouds):
            c0 = time.process_time()
            for points, origin, maxrange in frame:
                tree.insertPointCloud(points, origin, maxrange=maxrange)
            per_frame[i] = time.process_time() - c0
    return {
        "resolution": resolution,
        "frames": len(clouds),
        "rays_per_frame": rays / max(1, len(clouds)),
        "median_us": float(np.median(per_frame) * 1e6),
        "mean_us": float(per_frame.mean() * 1e6),
        "nodes": int(tree.size()) if tree is not None else 0,
        "memory_mb": float(tree.memoryUsage()) / 1e6 if tree is not None else 0.0,
    }
