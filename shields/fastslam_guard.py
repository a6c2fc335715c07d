"""``fastslam-guard``: the paper's shield plus an obstacle memory, hull volume check and vertical governor.

The same FastSLAM and decision block as :mod:`shields.fastslam_shield`, with these changes, each
argued from geometry or physics rather than fitted (``docs/shield.md`` has the measurements):

1. **A map that keeps what it saw** (:class:`~shields.obstacle_memory.ObstacleMemory`): a cell seen
   occupied stays an obstacle until a sonar whose cone holds the cell's centre sees past it. The
   paper's inverse model lets rays grazing a pillar's cell, or no-echo readings through a doorway,
   erase the pillar or the jamb while it sits between the cones. The hull carves free space where
   it has been. (FastSLAM's ``clear_occupied="covered"`` rule was measured too and left out: its
   phantom cells persist inside every particle's map and take the echoes.)
2. **The hull against cell boxes** (``volume="hull"``): the volume check sweeps the hull's ball
   against each cell's box (:func:`~shields.decision._kernels.sweep_hull`), so what lies beside the
   path is seen where it is; 0.5 m cells with faces off the start's x and y and on the floor, and
   19-ray cones that leave no cell beside the hull unvisited.
3. **The vertical** (:class:`~shields.decision.vertical.VerticalGovernor`): the altimeter and the
   up/down sonars bound the vertical command by the vertical stopping distance, whatever the
   level; Slow, Stop and Evasive hold height instead of passing the pilot's descent through (with
   no threat on the current motion, a slowed or stopped command brings the centre to the nearest
   horizontal cell face, where the hull lies in the two layers the sideways cones see); an
   Evasive reverse needs an occupied cell (a vehicle among unknown cells right after take-off has
   nothing to evade), and a current speed under 0.1 m/s is rest (its stopping distance is under
   5 cm: the estimate's noise, not a motion).
4. **A velocity that does not run away** (:class:`~shields.velocity_estimate.VelocityEstimator`):
   IMU tilt, optical flow where the suite has it, and the commands in filterpy's Kalman filter;
   a sonar at its minimum range pins the velocity into its surface to <= 0 (the contact rule: a
   vehicle pressed against a wall reads its tilt as acceleration); FastSLAM integrates that
   estimate (its motion model's control) and the block uses it as the current velocity.
   ``dead_reckoning`` integrates the same estimate without noise: the yardstick.

5. **No echo left unexplained** (:class:`~shields.echo_arcs.EchoArcs`): the arcs
   of recent echoes of the sideways sonars are kept as points; when the cell that explained an
   echo is cleared and every place the echo can still have come from lies in a free cell, those
   cells join the obstacle memory. Flying along a boresight gives no bearing: a corner met at a
   cone's rim gives its echoes to the boresight's cell, and leaves the cone, 1.3 m before it,
   through the rim.

``echo_consistency`` (on) attributes an echo across two poses, so that a wall met obliquely takes
its echoes instead of the boresight's cell in front of it (:mod:`shields.fastslam.echo_history`).
``no_echo_core`` (an option, off) makes a no-echo reading weak evidence at its cones' rims.
``slide`` (an option, off; measured in docs/shield.md) turns a command an occupied cell caps past
the obstacle: a push at a pillar slightly off the line of flight keeps nothing in the paper's block.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from safeteleop_gym.occupancy_grid import UNKNOWN
from safeteleop_gym.sensor_frame import SensorFrame, SensorLayout
from shields.base import Decision
from shields.decision.block import SLIDE_ANGLES_DEG, hover_decision
from shields.decision.config import DecisionConfig
from shields.decision.vertical import VerticalGovernor
from shields.echo_arcs import EchoArcs
from shields.fastslam_shield import FastSLAMShield
from shields.obstacle_memory import DEFAULT_HORIZON, ObstacleMemory
from shields.registry import register_shield
from shields.velocity_estimate import VelocityEstimator

GUARD_SLAM_DEFAULTS = {
    # 19 rays per cone (the boresight and rings at half and full cone angle): 7 leave cells of
    # 0.5 m beside the hull unvisited, unknown, and in the way.
    "cone_rings": 2,
    # The filter integrates the estimated velocity: a near-zero lag makes its motion model
    # x' = x + v dt with v the control (see FastSLAM's command model).
    "velocity_time_constant": 1e-3,
    "velocity_noise": 0.05,
    # An echo goes to the rays an earlier pose confirms once it refutes some (FastSLAM's
    # echo_consistency): 0.15 m is five times the difference of two readings' range noise (0.02 m
    # each) and covers the pose's drift over the one-cell baseline.
    "echo_consistency": 0.15,
}


class FastSLAMGuard(FastSLAMShield):
    """FastSLAM and the decision block with the changes of the module docstring.

    Parameters
    ----------
    layout : SensorLayout
    config : DecisionConfig, optional
        ``volume`` defaults to ``"hull"`` here.
    num_particles : int
        Particles (10).
    resolution : float
        Map cell edge, m (0.5).
    seed, map_window, reject_floor_echoes
        As for :class:`~shields.fastslam_shield.FastSLAMShield`.
    memory_horizon : float
        s, see :class:`~shields.obstacle_memory.ObstacleMemory`.
    slide : bool
        Turn a command an occupied cell caps past the obstacle, step sideways out of the clearance
        of a face ahead, and face the unknown cell that blocks a command
        (:meth:`~shields.decision.block.DecisionBlock.slide`). Off by default (docs/shield.md): it
        passes a pillar in the way and keeps the wall passage, but on train seeds it collided more
        than the paper's block (it moves where the map is poorest: the blind wedges between cones).
    echo_consistency : float or None
        m, FastSLAM's ``echo_consistency`` (0.15): an echo is given only to the rays an earlier
        pose confirms once it refutes some (:mod:`shields.fastslam.echo_history`), so a wall flown
        along or met obliquely leaves no occupied cell in front of it. None: the paper's
        attribution.
    no_echo_core : float or None
        FastSLAM's ``no_echo_core`` (None, the paper's model): a no-echo reading frees at full
        weight only along the rays within this share of each cone's half-angle; at the rim, where
        a surface is met obliquely and reflects the pulse away, it lowers a cell at most to one
        miss. Off by default (docs/shield.md: on train seeds no fewer collisions, fewer goals).
    memory_no_echo_core : float
        The memory's ``no_echo_core`` (1: a no-echo reading clears a remembered cell anywhere in
        its cone): the share of the half-angle within which it clears one.
    explain_echoes : bool
        No echo left unexplained (:mod:`shields.echo_arcs`): when none of the places a recent echo
        of a sideways sonar can have come from is left in a cell the block sees as not free, those
        places' cells join the obstacle memory. On by default (docs/shield.md: on 150 fresh train
        flights it avoided all three collisions of the guard without it, and reached 5 goals
        against 9: the ring of points a beam overhead leaves, rounded to 0.5 m cells, holds the
        vehicle before a beam within the margin's reach above its line of flight).
    hold_at_rest : {"recentre", "hold", None}
        With no threat on the current motion and the horizontal command slowed or stopped, the
        pilot's vertical is not flown: "recentre" (default) brings the centre to the nearer
        horizontal cell face the vertical governor lets it approach (a ball of radius under one
        cell there lies in the two layers the sideways cones cross from their first metre), "hold"
        commands no vertical speed, None passes the pilot's vertical (the guard before; docs/shield.md).
    **slam_params
        Passed to :class:`~shields.fastslam.FastSLAM`; :data:`GUARD_SLAM_DEFAULTS` unless given.
    """

    name = "fastslam-guard"

    def __init__(
        self,
        layout: SensorLayout,
        config: DecisionConfig | None = None,
        num_particles: int = 10,
        resolution: float = 0.5,
        seed: int | None = None,
        map_window: float | None = None,
        reject_floor_echoes: bool = True,
        memory_horizon: float = DEFAULT_HORIZON,
        slide: bool = False,
        echo_consistency: float | None = GUARD_SLAM_DEFAULTS["echo_consistency"],
        no_echo_core: float | None = None,
        memory_no_echo_core: float = 1.0,
        explain_echoes: bool = True,
        hold_at_rest: str | None = "recentre",
        **slam_params,
    ) -> None:
        config = DecisionConfig() if config is None else config
        if config.volume is None:
            config = dataclasses.replace(config, volume="hull")
        # Cell centres on the start's x and y (the sideways boresights run through cell centres,
        # not along faces) and faces on the floor (the map's z is the height above it, see reset).
        offset = (0.5 * float(resolution), 0.5 * float(resolution), 0.0)
        params = {
            **GUARD_SLAM_DEFAULTS,
            "grid_offset": offset,
            "echo_consistency": echo_consistency,
            "no_echo_core": no_echo_core,
            **slam_params,
        }
        super().__init__(
            layout,
            config,
            num_particles=num_particles,
            resolution=resolution,
            seed=seed,
            map_window=map_window,
            reject_floor_echoes=reject_floor_echoes,
            velocity_estimate="mean",
            **params,
        )
        c = self.config
        self.block.evasive_needs_occupied = True
        self.block.hold_height = True
        if hold_at_rest not in ("recentre", "hold", None):
            raise ValueError(f"hold_at_rest: expected 'recentre', 'hold' or None, got {hold_at_rest!r}")
        self.block.hold_height_at_rest = hold_at_rest is not None
        self.block.recentre_time = None if hold_at_rest in (None, "hold") else 1.0
        # Below this the stopping distance (about v * 0.5 s) is under 5 cm: the estimate's noise,
        # not a motion to classify.
        self.block.rest_speed = 0.1
        if slide:
            # A command an occupied cell caps is turned past the obstacle, and active perception
            # faces the unknown cell that blocks the command (DecisionBlock.slide).
            self.block.look_at_blocking_cell = True
            self.block.slide_angles = tuple(math.radians(a) for a in SLIDE_ANGLES_DEG)
        # Vertically the hull keeps the same clearance the volume check keeps across the motion.
        self.vertical = VerticalGovernor(
            layout, c.hull_radius, c.margin + c.lateral_margin, c.latency, c.vehicle
        )
        self.estimator = VelocityEstimator(c.vehicle, self.dt)
        self._seen: SensorFrame | None = None
        self.memory = ObstacleMemory(
            layout,
            self.slam.shape,
            self.slam.params.echo_margin,
            memory_horizon,
            no_echo_core=memory_no_echo_core,
        )
        self.arcs = EchoArcs(layout) if explain_echoes else None
        self.dead_reckoning = np.zeros(3)
        """Noise-free integration of the same velocity estimate from the start pose, m (the yardstick)."""

    def reset(self, frame: SensorFrame) -> None:
        super().reset(frame)
        alt = float(frame.altitude)
        if math.isfinite(alt) and alt >= 0:
            # The map's z is the height of the centre above the floor: the floor lies on a cell face.
            yaw = float(frame.attitude[2])
            self.slam.reset(
                position=(0.0, 0.0, alt + self.vertical.altimeter_offset),
                yaw=yaw if math.isfinite(yaw) else 0.0,
            )
        self.vertical.reset()
        self.estimator.reset()
        self.memory.reset()
        if self.arcs is not None:
            self.arcs.reset()
        self._seen = frame
        self.dead_reckoning = self.slam.pose()

    def step(self, frame: SensorFrame, pilot_action) -> Decision:
        new_frame = self._last_t is None or frame.t > self._last_t
        if new_frame:
            v_mean = self.estimator.update(frame, self._control[:3])
            seen = self.floor_filter(frame) if self.floor_filter is not None else frame
            self._seen = seen
            self.slam.update(seen, (*v_mean.tolist(), float(self._control[3])), self.dt)
            self.dead_reckoning = self.dead_reckoning + v_mean * self.dt
            self.vertical.observe(frame)
            self._last_t = frame.t
        pos = self.slam.pose()
        vel = self.estimator.velocity
        ok = bool(np.all(np.isfinite(pos)) and np.all(np.isfinite(vel)))
        grid = self.slam.map_classes(window=(pos, self.map_window)) if ok else None
        if grid is not None:
            self.memory.carve(self.slam.grid_origin, self.slam.resolution, pos, self.config.hull_radius)
            grid = self.memory.apply(grid, self.slam.grid_origin, self._seen, pos)
            if self.arcs is not None and new_frame:
                self._explain(grid, pos, float(frame.t))
        if grid is None:
            given = self.scales.pilot(pilot_action).given
            fault = "estimate: non-finite FastSLAM pose; hovering"
            d = hover_decision(self.name, self.scales, given, fault, pos, vel)
        else:
            yaw = float(frame.attitude[2])
            d = self.block.decide(
                grid, pos, vel, yaw, pilot_action, outside=int(UNKNOWN), vertical=self.vertical
            )
        self.last_grid = grid
        self._control[:] = self.scales.flown(d.applied_action)
        return self._remember(frame, d)

    def _explain(self, grid, pos, t: float) -> None:
        """Rule out what this frame's readings see past, record its echoes, and hand the cells of
        every echo left unexplained to the memory (:mod:`shields.echo_arcs`)."""
        arcs = self.arcs
        arcs.rule_out(self.memory.last_look, pos, self.config.hull_radius)
        arcs.record(self._seen, pos)
        cells = arcs.unexplained(grid.data, grid.origin, grid.resolution)
        if len(cells):
            self.memory.remember(grid, self.slam.grid_origin, cells, t)
            arcs.marked += len(cells)


register_shield(
    "fastslam-guard",
    FastSLAMGuard,
    "the paper's shield plus an obstacle memory, the hull's volume check and a vertical governor",
)
