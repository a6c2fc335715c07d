"""The paper's shield: FastSLAM's best particle and map through the decision block (Fig. 1-2).

Each step, before deciding, the filter is advanced with the newest frame and the command applied
over the period that frame closes (the previous decision's applied action, in m/s and rad/s);
then the block reads the best particle's pose (eq. 5), its predict-step velocity and a window of
its map classified Free/Unknown/Occupied (eq. 6) around it. Cells beyond the window are Unknown.

The map frame is fixed at :meth:`FastSLAMShield.reset`: position ``(0, 0, altitude)`` (the
altimeter reading, or 0 without one) and the frame's IMU yaw, so its axes are the world's and the
pilot's world-frame commands need no rotation; only the origin differs from the world's.

Two choices beyond the paper (``docs/shield.md`` has the measurements behind them):

* frames pass :class:`~shields.fastslam.floor_echo.FloorEchoFilter` before FastSLAM sees them
  (``reject_floor_echoes``): echoes a tilted cone gets from the floor carry no obstacle;
* the current velocity is the weighted mean of the particles' predict-step velocities
  (``velocity_estimate="mean"``); ``"best"`` takes the best particle's, which jumps with it.
"""

from __future__ import annotations

import difflib
import inspect
import math
from dataclasses import fields

import numpy as np

from safeteleop_gym import validation
from safeteleop_gym.errors import ConfigError
from safeteleop_gym.occupancy_grid import UNKNOWN, OccupancyGrid
from safeteleop_gym.sensor_frame import SensorFrame, SensorLayout
from shields._fastslam_kernels import window_and_decide
from shields.base import Decision, ShieldBase
from shields.decision.block import DecisionBlock, hover_decision, kernel_action
from shields.decision.config import DecisionConfig
from shields.fastslam import FastSLAM
from shields.fastslam.config import FastSLAMParams
from shields.fastslam.floor_echo import FloorEchoFilter
from shields.registry import register_shield


class FastSLAMShield(ShieldBase):
    """FastSLAM (paper section II.A) feeding the decision block (section II.B).

    Parameters
    ----------
    layout : SensorLayout
    config : DecisionConfig, optional
    num_particles : int
        Particles (paper: 10).
    resolution : float
        Map cell edge, m (paper: 1).
    seed : int or None
        Seed of the filter's random draws (see :meth:`seed`).
    map_window : float or None
        Half size of the map window the block reads, m; ``visibility + square_side / 2`` by
        default, the farthest a volume check reaches.
    reject_floor_echoes : bool
        Hide floor-explained echoes from FastSLAM (see the module docstring).
    velocity_estimate : {"mean", "best"}
        Which predict-step velocity the block uses.
    **slam_params
        Passed to :class:`~shields.fastslam.FastSLAM` (``measurement_update``, ``motion_model``,
        ``sigma_dist``, ...).
    """

    name = "fastslam"
    knows = "FastSLAM's best particle: pose (eq. 5), predict-step velocity, map classes (eq. 6)"

    def __init__(
        self,
        layout: SensorLayout,
        config: DecisionConfig | None = None,
        num_particles: int = 10,
        resolution: float = 1.0,
        seed: int | None = None,
        map_window: float | None = None,
        reject_floor_echoes: bool = True,
        velocity_estimate: str = "mean",
        **slam_params,
    ) -> None:
        super().__init__(layout, DecisionConfig() if config is None else config)
        self.block = DecisionBlock(layout, self.config, name=self.name)
        self._slam_args = dict(num_particles=num_particles, resolution=resolution, **slam_params)
        self._seed = seed
        self.slam = self._make_slam(seed)
        if map_window is None:  # the farthest point a volume check can reach
            map_window = self.config.visibility + 0.5 * self.config.square_side
        self.map_window = validation.positive("map_window", map_window)
        if velocity_estimate not in ("mean", "best"):
            raise ConfigError(f"velocity_estimate: must be 'mean' or 'best', got {velocity_estimate!r}")
        self.velocity_estimate = velocity_estimate
        self.floor_filter = FloorEchoFilter(layout) if reject_floor_echoes else None
        self._control = np.zeros(4)
        self._last_t: float | None = None
        self.last_grid = None
        self.use_kernel = True
        """Run the step after the filter update in one kernel when the block can (see
        :meth:`_kernel_step`); False: the Python, its twin."""

    def _make_slam(self, seed) -> FastSLAM:
        accepted = self.parameters()
        unknown = sorted(set(self._slam_args) - set(accepted))
        if unknown:  # named here with every parameter the shield takes, not only the filter's
            close = difflib.get_close_matches(unknown[0], accepted, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise ConfigError(
                f"{unknown[0]}: not a parameter of the {self.name!r} shield{hint}; "
                f"accepted: {', '.join(accepted)}"
            )
        return FastSLAM(self.layout, seed=seed, **self._slam_args)

    @classmethod
    def parameters(cls) -> list[str]:
        """Every keyword the shield takes: the decision block's, its own and FastSLAM's."""
        own = [p for p in inspect.signature(cls).parameters if p not in ("layout", "config", "slam_params")]
        slam = [p for p in inspect.signature(FastSLAM).parameters if p not in ("layout", "seed", "params")]
        every = [*DecisionConfig.names(), *own, *slam, *(f.name for f in fields(FastSLAMParams))]
        return list(dict.fromkeys(every))

    def seed(self, seed: int | None) -> None:
        """Reseed the filter for the next :meth:`reset` (the wrapper passes the env's reset seed).

        With a ``seed`` given at construction too, the filter draws from both
        (``default_rng([construction seed, seed])``), so either one changes the episode.
        """
        if seed is None or self._seed is None:
            self.slam = self._make_slam(seed)
        else:
            self.slam = self._make_slam(np.random.default_rng([int(self._seed), int(seed)]))

    def reset(self, frame: SensorFrame) -> None:
        alt = float(frame.altitude)
        yaw = float(frame.attitude[2])
        self.slam.reset(
            position=(0.0, 0.0, alt if math.isfinite(alt) and alt >= 0 else 0.0),
            yaw=yaw if math.isfinite(yaw) else 0.0,
        )
        self._control[:] = 0.0
        self._last_t = None
        self.last_frame = frame
        self.last_decision = None
        self.last_grid = None

    def step(self, frame: SensorFrame, pilot_action) -> Decision:
        # A frame is integrated once: a repeated frame (same time stamp) only re-decides.
        if self._last_t is None or frame.t > self._last_t:
            seen = self.floor_filter(frame) if self.floor_filter is not None else frame
            self.slam.update(seen, self._control, self.dt)
            self._last_t = frame.t
        if self.use_kernel and self.velocity_estimate == "mean" and self.block.square_kernel:
            d = self._kernel_step(frame, pilot_action)
            if d is not None:
                return self._remember(frame, d)
        pos = self.slam.pose()
        if self.velocity_estimate == "best":
            vel = self.slam.velocity()
        else:
            vel = self.slam.mean_velocity()
        x, y, z = pos.tolist()
        ok = math.isfinite(x) and math.isfinite(y) and math.isfinite(z)
        grid = self.slam.map_classes(window=(pos, self.map_window)) if ok else None
        if grid is None:
            given, *_ = self.scales.pilot(pilot_action)
            fault = "estimate: non-finite FastSLAM pose; hovering"
            d = hover_decision(self.name, self.scales, given, fault, pos, vel)
        else:
            d = self.block.decide(
                grid, pos, vel, float(frame.attitude[2]), pilot_action, outside=int(UNKNOWN)
            )
        self.last_grid = grid
        self._control[:] = self.scales.flown(d.applied_action)
        return self._remember(frame, d)

    def _kernel_step(self, frame: SensorFrame, pilot_action) -> Decision | None:
        """The step after the update in one kernel (:func:`shields._fastslam_kernels.window_and_decide`:
        the map window and the decision block); None leaves it to the Python, its twin (an input
        the block rejects or hovers on, a non-finite pose, a speed beyond the braking table)."""
        block = self.block
        if self.scales is not block.scales:
            return None
        action = kernel_action(pilot_action)
        if action is None:
            return None
        given, (ax, ay, az, ar) = action
        vcx, vcy, vcz = self.slam.mean_velocity().tolist()
        yaw = float(frame.attitude[2])
        isf = math.isfinite
        if not (isf(vcx) and isf(vcy) and isf(vcz) and isf(yaw)):
            return None
        slam = self.slam
        maps = slam.maps
        res = slam.resolution
        half = float(self.map_window)
        ok, data, corner, result = window_and_decide(
            maps.tables, slam.best_index, maps.pool, maps.tile_shape, slam.grid_origin, res, slam._pos,
            math.ceil(half / res - 1e-9), int(UNKNOWN), vcx, vcy, vcz, yaw, ax, ay, az, ar,
            *block.square_arguments(res), self._control,
        )  # fmt: skip
        if not ok:
            return None
        self.last_grid = OccupancyGrid.trusted(data, corner, res)
        return block.kernel_decision(given, result)

    def view_map(self):
        return (self.last_grid, int(UNKNOWN)) if self.last_grid is not None else None


register_shield("fastslam", FastSLAMShield, "the paper's shield: FastSLAM and the decision block")
