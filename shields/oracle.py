"""An upper bound: the decision block fed the ground-truth map and pose.

Everything the fastslam shield estimates, the oracle knows: the world's occupancy grid at the
shield's resolution (occupied cells are those an obstacle or the ground overlaps; every other
cell, and everything beyond the grid, is Free), and the simulator's true position, velocity and
yaw. Its decisions go through the same :class:`~shields.decision.block.DecisionBlock`, so the gap
between ``oracle`` and ``fastslam`` is what mapping and localisation cost. It never meets an
Unknown cell, so active perception never triggers.

It is the one shield that reads ground truth: ``uses_ground_truth = True``, and the
:class:`~shields.ShieldWrapper` calls :meth:`OracleShield.observe_truth` before each reset and
step (and :meth:`OracleShield.observe_world` after each env reset, for procedural worlds). Without
ground truth (hardware) it hovers and says so in ``fault``.
"""

from __future__ import annotations

import numpy as np

from safeteleop_gym import validation
from safeteleop_gym.backends.base import GroundTruth
from safeteleop_gym.errors import ConfigError
from safeteleop_gym.occupancy_grid import FREE, OCCUPIED, OccupancyGrid
from safeteleop_gym.sensor_frame import SensorFrame, SensorLayout
from safeteleop_gym.worlds import World
from shields.base import Decision, ShieldBase
from shields.decision.block import DecisionBlock, hover_decision
from shields.decision.config import DecisionConfig
from shields.registry import register_shield


def truth_classes(world, resolution: float) -> OccupancyGrid:
    """The world's ground-truth grid as int8 classes: OCCUPIED where occupied, FREE elsewhere."""
    g = world.occupancy_grid(resolution)
    data = np.where(np.asarray(g.data, dtype=bool), OCCUPIED, FREE).astype(np.int8)
    return OccupancyGrid(np.ascontiguousarray(data), g.origin, g.resolution)


class OracleShield(ShieldBase):
    """Ground-truth map and pose through the decision block.

    Parameters
    ----------
    layout : SensorLayout
    world : World
        The world flown (a concrete one; a procedural template is replaced by the realised world
        the wrapper hands to :meth:`observe_world`).
    config : DecisionConfig, optional
    resolution : float
        Grid cell edge, m (1, as the fastslam shield's map, so that the two differ only in what
        they know).
    """

    name = "oracle"
    knows = "the world's ground-truth grid, true pose and velocity"
    uses_ground_truth = True

    def __init__(
        self,
        layout: SensorLayout,
        world: World,
        config: DecisionConfig | None = None,
        resolution: float = 1.0,
    ) -> None:
        super().__init__(layout, DecisionConfig() if config is None else config)
        if not isinstance(world, World):
            raise ConfigError(f"world: the oracle shield needs the World it flies in, got {world!r}")
        self.resolution = validation.positive("resolution", resolution)
        self.block = DecisionBlock(layout, self.config, name=self.name)
        self._grids: dict[str, OccupancyGrid] = {}
        self.observe_world(world)
        self.truth: GroundTruth | None = None

    def observe_world(self, world: World) -> None:
        """Use ``world``'s ground truth from now on (grids are cached per world)."""
        key = world.key
        if key not in self._grids:
            if len(self._grids) > 8:
                self._grids.clear()
            self._grids[key] = truth_classes(world, self.resolution)
        self.world = world
        self.grid = self._grids[key]

    def observe_truth(self, truth: GroundTruth | None) -> None:
        """The simulator's state after the last period (None on hardware)."""
        self.truth = truth

    def reset(self, frame: SensorFrame) -> None:
        self.last_frame = frame
        self.last_decision = None

    def step(self, frame: SensorFrame, pilot_action) -> Decision:
        t = self.truth
        if t is None:
            given, *_ = self.scales.pilot(pilot_action)
            d = hover_decision(
                self.name, self.scales, given, "oracle: no ground truth from the backend; hovering"
            )
            return self._remember(frame, d)
        d = self.block.decide(
            self.grid, t.position, t.velocity, float(t.attitude[2]), pilot_action, outside=int(FREE)
        )
        return self._remember(frame, d)

    def view_map(self):
        return self.grid, int(FREE)

    def view_pose(self):
        if self.truth is None:
            return super().view_pose()
        return np.asarray(self.truth.position, dtype=np.float64), float(self.truth.attitude[2])


register_shield("oracle", OracleShield, "upper bound: ground-truth map and pose through the decision block")
