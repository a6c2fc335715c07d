"""``backend="ardupilot-sitl"``: the env flies a genuine ArduCopter SITL in its own world, with ground truth.

:class:`ArduPilotSitlBackend` composes what a user would run by hand: on every ``reset`` it boots
a fresh :class:`~safeteleop_gym.backends.ardupilot.launcher.ArduCopterSitl` in the env's world,
in a process of its own (:class:`~safeteleop_gym.backends.ardupilot.process.SitlProcess`; the seed
realizes a procedural world and seeds the sonar noise), connects the MAVLink backend
to it, arms and takes off to the world's start height in GUIDED, and from then on every command
goes over MAVLink to the autopilot, which flies the simulator's vehicle at its motors. Unlike
``backend="mavlink"``, the env's ``info`` carries the physics' ground truth (``collision``,
``min_clearance``, ``position``), so the benchmark's metrics mean the same as in the simulator.

:attr:`params` is the autopilot-flown vehicle's stopping model
(:class:`~safeteleop_gym.backends.ardupilot.braking.GuidedBraking`): a shield's threat levels use it.
Each reset costs the autopilot's boot (about 40 s of simulated time, ~15 s of wall time at the
default ``boot_speedup``); the flight runs in real time.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from safeteleop_gym.backends.ardupilot.braking import GuidedBraking
from safeteleop_gym.backends.ardupilot.physics import realize
from safeteleop_gym.backends.ardupilot.process import SitlProcess
from safeteleop_gym.backends.base import GroundTruth, VehicleBackend
from safeteleop_gym.errors import BackendError, ConfigError
from safeteleop_gym.sensor_frame import SensorFrame
from safeteleop_gym.sensors.presets import load_sensors
from safeteleop_gym.vehicle import QuadrotorParams
from safeteleop_gym.worlds import load_world

LINK_DEFAULTS = {"connect_timeout": 60.0, "link_timeout": 2.0, "heartbeat_timeout": 5.0}
"""MAVLink backend settings for a simulated autopilot: on a loaded machine the lock-step pair can
stall for a moment, and then the vehicle stalls with it, so a 2 s silence (5 s without a heartbeat) is
no danger here."""


class ArduPilotSitlBackend(VehicleBackend):
    """Fly ArduCopter SITL in the env's world (module docstring).

    Parameters
    ----------
    world, sensors, dt, max_speed, render_mode
        From the environment (``render_mode`` is not supported: the autopilot has no camera).
    avoidance, avoid_margin, avoid_behave, braking, parameters, binary, boot_speedup
        Passed to :class:`~safeteleop_gym.backends.ardupilot.launcher.ArduCopterSitl`.
    log_dir : path, optional
        Where each episode's dataflash log is kept (``episode-NNN/`` inside it).
    ready_timeout : float
        Wall-clock seconds the boot may take.
    mavlink_kwargs : mapping, optional
        Further arguments of :class:`~safeteleop_gym.backends.mavlink.MavlinkBackend` (over
        :data:`LINK_DEFAULTS`).
    """

    def __init__(
        self,
        world: Any = "paper-wall",
        sensors: Any = "paper-sim",
        dt: float = 0.05,
        max_speed: float | None = None,
        render_mode: str | None = None,
        *,
        avoidance: bool = False,
        avoid_margin: float = 0.5,
        avoid_behave: int = 0,
        braking: GuidedBraking | None = None,
        parameters: Mapping[str, float] | None = None,
        binary: str | None = None,
        boot_speedup: float = 8.0,
        log_dir: str | Path | None = None,
        ready_timeout: float = 180.0,
        mavlink_kwargs: Mapping[str, Any] | None = None,
    ) -> None:
        if render_mode is not None:
            raise ConfigError("render_mode: the 'ardupilot-sitl' backend does not render")
        self.template = load_world(world)
        self.world = None if self.template.is_procedural else self.template
        self.sensors = sensors
        self.layout = load_sensors(sensors)[0]
        self.dt = float(dt)
        defaults = QuadrotorParams()
        self.command_limits = (
            float(max_speed if max_speed is not None else defaults.max_speed),
            defaults.max_vertical_speed,
            defaults.max_yaw_rate,
        )
        self.params = braking if braking is not None else GuidedBraking()
        """The stopping model a shield uses for this vehicle (also the autopilot's GUIDED limits)."""
        self._sitl_kwargs = dict(
            avoidance=avoidance,
            avoid_margin=avoid_margin,
            avoid_behave=avoid_behave,
            braking=self.params,
            parameters=parameters,
            binary=binary,
            boot_speedup=boot_speedup,
        )
        self.log_dir = None if log_dir is None else Path(log_dir)
        self.ready_timeout = float(ready_timeout)
        self._mavlink_kwargs = dict(mavlink_kwargs or {})
        self.sitl: SitlProcess | None = None
        self.link: Any = None
        self.episodes = 0
        self.summaries: list[dict[str, Any]] = []
        """The ground-truth summary of every finished episode's autopilot run (with its logs)."""

    # --- VehicleBackend -------------------------------------------------------------------------

    def reset(self, seed: int | None = None) -> SensorFrame:
        """Boot a fresh autopilot in the world, take off to the start height, return the first frame."""
        from safeteleop_gym.backends.mavlink import MavlinkBackend

        self._end_episode()
        log_dir = None if self.log_dir is None else self.log_dir / f"episode-{self.episodes:03d}"
        self.episodes += 1
        self.world, _ = realize(self.template, seed)  # what the autopilot's physics flies in
        link = MavlinkBackend(
            "udpin:127.0.0.1:0", layout=self.layout, dt=self.dt, **{**LINK_DEFAULTS, **self._mavlink_kwargs}
        )
        self.link = link
        port = link.conn.port.getsockname()[1]
        self.sitl = SitlProcess(
            world=self.template, sensors=self.sensors, mavlink=f"udpout:127.0.0.1:{port}", seed=seed,
            log_dir=log_dir, **self._sitl_kwargs,
        )  # fmt: skip
        self.sitl.wait_ready(self.ready_timeout)
        link.takeoff_altitude = float(self.world.start.position[2] - self.world.floor_z)
        frame = link.reset()
        self.sitl.ground_truth()  # the episode's contact and clearance start after take-off
        return frame

    def send_command(self, command: np.ndarray) -> None:
        """The velocity set-point streamed to the autopilot (world frame NWU about its home)."""
        self._link().send_command(command)

    def read_frame(self) -> SensorFrame:
        """The newest MAVLink readings at the end of the control period (wall clock)."""
        return self._link().read_frame()

    def ground_truth(self) -> GroundTruth | None:
        """The physics' true state, with contact and clearance since the previous call."""
        return None if self.sitl is None else self.sitl.ground_truth()

    @property
    def link_lost(self) -> bool:
        """The MAVLink backend's latched link loss (the env truncates)."""
        return self.link is not None and bool(self.link.link_lost)

    def close(self) -> None:
        """End the current autopilot run and the link. Idempotent."""
        self._end_episode()

    # --- internals ------------------------------------------------------------------------------

    def _link(self) -> Any:
        if self.link is None:
            raise BackendError("the 'ardupilot-sitl' backend: call reset() first")
        return self.link

    def _end_episode(self) -> None:
        if self.link is not None:
            self.link.close()
            self.link = None
        if self.sitl is not None:
            self.summaries.append(self.sitl.stop())
            self.sitl = None
