"""``safeteleop sitl``: the simulator served as a MAVLink vehicle.

A :class:`SitlVehicle` wraps any :class:`~safeteleop_gym.backends.base.VehicleBackend` (the
simulator, normally) and runs it in real time as a MAVLink autopilot, so that the MAVLink backend
(:mod:`safeteleop_gym.backends.mavlink`) is tested end to end against a real protocol peer. Every
control period it

- applies the newest velocity set-point (``SET_POSITION_TARGET_LOCAL_NED`` in ``MAV_FRAME_LOCAL_NED``
  with the velocity fields used; the yaw rate too when its bit is clear) and advances the vehicle;
- sends ``ATTITUDE`` (the IMU's reading), ``LOCAL_POSITION_NED`` (the true position and velocity:
  an ideal estimator), ``ALTITUDE`` (``altitude_terrain`` is the altimeter's reading) and
  ``POSITION_TARGET_LOCAL_NED`` (the set-point being followed, as PX4 echoes it);
- sends one ``DISTANCE_SENSOR`` per sonar at that sonar's rate: ``id`` = its index in the layout,
  its boresight as a ``MAV_SENSOR_ORIENTATION`` (``CUSTOM`` with a quaternion where no standard
  one fits), centimetres, ``signal_quality`` 100, or 1 with ``UINT16_MAX`` for an ``INVALID``
  reading;
- and at 1 Hz a ``HEARTBEAT`` (a quadrotor with ``MAV_AUTOPILOT_GENERIC``, armed, active); on the
  first period of each contact with an obstacle a ``STATUSTEXT`` "sitl: collision" (CRITICAL).

It behaves like an autopilot in offboard mode: without a set-point for ``setpoint_timeout``
(0.5 s, PX4's ``COM_OF_LOSS_T`` default is 1 s) it holds (zero velocity). It answers
``COMMAND_LONG`` arm/disarm, take-off (climbs to ``param7`` m at 0.5 m/s), land (descends at 0.5 m/s
and disarms on the floor) and set-mode with ``COMMAND_ACK``. The world frame maps to local NED as
north = x, east = -y, down = -z (see :mod:`~safeteleop_gym.backends.mavlink_frames`).

On SIGTERM or SIGINT the command prints one JSON line to stdout summarising the ground truth
(``steps``, ``sim_time_s``, ``collisions``, ``min_clearance_m``, ``final_position``).
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import signal
import sys
import threading
import time
from typing import Any

import numpy as np

from safeteleop_gym.backends import mavlink_frames as mf
from safeteleop_gym.backends.mavlink import (
    MAV_CMD_COMPONENT_ARM_DISARM,
    MAV_CMD_DO_SET_MODE,
    MAV_CMD_NAV_LAND,
    MAV_CMD_NAV_TAKEOFF,
    MAV_TYPE_GCS,
    import_mavutil,
)

log = logging.getLogger(__name__)

MAV_TYPE_QUADROTOR = 2
MAV_STATE_STANDBY = 3
MAV_STATE_ACTIVE = 4
MAV_MODE_FLAG_SAFETY_ARMED = 128
MAV_MODE_FLAG_GUIDED_ENABLED = 8
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1
MAV_DISTANCE_SENSOR_ULTRASOUND = 1
MAV_RESULT_ACCEPTED = 0
MAV_RESULT_UNSUPPORTED = 3
MAV_SEVERITY_CRITICAL = 2
# Type-mask bits that must be clear for the velocity fields to be used.
_VELOCITY_BITS = 8 | 16 | 32
_YAW_RATE_IGNORE = 2048
CLIMB_RATE = 0.5


class SitlVehicle:
    """Serve ``backend`` as a MAVLink vehicle on ``url``.

    Parameters
    ----------
    backend : VehicleBackend
        The vehicle to serve (a :class:`~safeteleop_gym.backends.sim.SimBackend`); it is reset here.
    url : str
        pymavlink address of the link; ``udpout:127.0.0.1:14550`` sends to a ground station
        listening with ``udpin:127.0.0.1:14550`` (the MAVLink backend's default).
    seed : int, optional
        Passed to ``backend.reset``.
    realtime : bool
        Pace control periods by the wall clock (False: as fast as the link allows, for tests).
    setpoint_timeout : float
        Seconds without a set-point after which the vehicle holds.
    system_id, component_id : int
        The vehicle's MAVLink ids.
    """

    def __init__(
        self,
        backend: Any,
        url: str = "udpout:127.0.0.1:14550",
        *,
        seed: int | None = None,
        realtime: bool = True,
        setpoint_timeout: float = 0.5,
        system_id: int = 1,
        component_id: int = 1,
    ) -> None:
        mavutil = import_mavutil()
        self.backend = backend
        self.url = url
        self.dt = float(backend.dt)
        self.realtime = realtime
        self.setpoint_timeout = float(setpoint_timeout)
        self.system_id = system_id
        self.conn = mavutil.mavlink_connection(url, source_system=system_id, source_component=component_id)
        self.accept_setpoints = True
        """Set False to play a vehicle that stops following set-points (it holds and stops echoing)."""
        self.frame = backend.reset(seed)
        self.truth = backend.ground_truth()
        layout = backend.layout
        self._orientation = []
        self._quaternion = []
        for d in layout.directions:
            o = mf.direction_to_orientation(d)
            self._orientation.append(o)
            custom = o == mf.ORIENTATION_CUSTOM
            self._quaternion.append(mf.direction_to_quaternion(d) if custom else (0.0, 0.0, 0.0, 0.0))
        self._next_sonar = np.zeros(layout.n)
        self._setpoint = np.zeros(4)  # world frame
        self._setpoint_t = -math.inf
        self._armed = True
        self._mode = "offboard"  # "offboard", "takeoff", "land", "landed"
        self._takeoff_alt = 0.0
        self._last_hb = -math.inf
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.steps = 0
        self._in_contact = False
        self.collisions = 0
        self.min_clearance = math.inf
        self.gcs_heard = False

    # ---- protocol -------------------------------------------------------------------------------

    def _receive(self, now: float) -> None:
        while True:
            msg = self.conn.recv_match(blocking=False)
            if msg is None:
                return
            mtype = msg.get_type()
            if mtype == "HEARTBEAT" and msg.type == MAV_TYPE_GCS:
                self.gcs_heard = True
            elif mtype == "SET_POSITION_TARGET_LOCAL_NED":
                if msg.target_system not in (0, self.system_id) or not self.accept_setpoints:
                    continue
                if msg.coordinate_frame != mf.MAV_FRAME_LOCAL_NED or msg.type_mask & _VELOCITY_BITS:
                    continue  # only velocity control in the local frame is implemented
                yaw_rate = 0.0 if msg.type_mask & _YAW_RATE_IGNORE else msg.yaw_rate
                self._setpoint = mf.command_ned_to_world(msg.vx, msg.vy, msg.vz, yaw_rate)
                self._setpoint_t = now
            elif mtype == "COMMAND_LONG" and msg.target_system in (0, self.system_id):
                self._command(msg)

    def _command(self, msg: Any) -> None:
        cmd = int(msg.command)
        result = MAV_RESULT_ACCEPTED
        if cmd == MAV_CMD_COMPONENT_ARM_DISARM:
            self._armed = msg.param1 >= 0.5
            # Armed on the ground, the vehicle follows set-points again (PX4 offboard does).
            self._mode = "offboard" if self._armed else "landed"
        elif cmd == MAV_CMD_NAV_TAKEOFF:
            self._armed = True
            self._mode = "takeoff"
            self._takeoff_alt = float(msg.param7) if math.isfinite(msg.param7) else 1.5
        elif cmd == MAV_CMD_NAV_LAND:
            self._mode = "land"
        elif cmd == MAV_CMD_DO_SET_MODE:
            self._mode = "offboard"
        else:
            result = MAV_RESULT_UNSUPPORTED
        self.conn.mav.command_ack_send(cmd, result)

    def _world_command(self, now: float) -> np.ndarray:
        z = float(self.truth.position[2]) if self.truth is not None else math.nan
        if self._mode == "takeoff":
            if not z < self._takeoff_alt - 0.05:
                self._mode = "offboard"
            return np.array([0.0, 0.0, CLIMB_RATE, 0.0])
        if self._mode == "land":
            if self.truth is not None and (self.truth.collision or z < 0.15):
                self._mode, self._armed = "landed", False
            return np.array([0.0, 0.0, -CLIMB_RATE, 0.0])
        if self._mode == "landed" or not self._armed:
            return np.array([0.0, 0.0, -CLIMB_RATE, 0.0])
        if self.accept_setpoints and now - self._setpoint_t <= self.setpoint_timeout:
            return self._setpoint
        return np.zeros(4)  # offboard loss: hold

    def _send_telemetry(self, now: float, following: bool) -> None:
        mav = self.conn.mav
        f, truth = self.frame, self.truth
        t_ms = int(round(f.t * 1000.0)) & 0xFFFFFFFF
        if now - self._last_hb >= 1.0:
            base = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | MAV_MODE_FLAG_GUIDED_ENABLED
            if self._armed:
                base |= MAV_MODE_FLAG_SAFETY_ARMED
            mav.heartbeat_send(
                MAV_TYPE_QUADROTOR, 0, base, 0, MAV_STATE_ACTIVE if self._armed else MAV_STATE_STANDBY
            )
            self._last_hb = now
        roll, pitch, yaw = mf.attitude_world_to_ned(*f.attitude)
        mav.attitude_send(t_ms, roll, pitch, yaw, 0.0, 0.0, 0.0)
        if truth is not None:
            p = mf.world_to_ned(truth.position)
            v = mf.world_to_ned(truth.velocity)
            mav.local_position_ned_send(t_ms, *p, *v)
            alt = f.altitude if math.isfinite(f.altitude) else -9999.0
            z = float(truth.position[2])
            mav.altitude_send(int(f.t * 1e6), math.nan, math.nan, z, math.nan, alt, alt)
        if following:
            vx, vy, vz, wz = mf.command_world_to_ned(self._setpoint)
            mav.position_target_local_ned_send(
                t_ms,
                mf.MAV_FRAME_LOCAL_NED,
                mf.VELOCITY_YAW_RATE_TYPE_MASK,
                0.0,
                0.0,
                0.0,
                vx,
                vy,
                vz,
                0.0,
                0.0,
                0.0,
                0.0,
                wz,
            )
        layout = f.layout
        for i in range(layout.n):
            if f.t + 1e-9 < self._next_sonar[i]:
                continue
            self._next_sonar[i] = f.t + 1.0 / float(layout.rate_hz[i])
            cur, lo, hi, quality = mf.distance_message_fields(
                float(f.sonar_range[i]),
                int(f.sonar_status[i]),
                float(layout.min_range[i]),
                float(layout.max_range[i]),
            )
            fov = float(layout.fov[i])
            mav.distance_sensor_send(
                t_ms,
                lo,
                hi,
                cur,
                MAV_DISTANCE_SENSOR_ULTRASOUND,
                i,
                self._orientation[i],
                255,
                fov,
                fov,
                self._quaternion[i],
                quality,
            )

    # ---- running --------------------------------------------------------------------------------

    def step(self) -> None:
        """One control period: read the link, fly, and send telemetry."""
        now = time.monotonic()
        self._receive(now)
        cmd = self._world_command(now)
        following = (
            self._mode == "offboard"
            and self.accept_setpoints
            and now - self._setpoint_t <= self.setpoint_timeout
        )
        self.backend.send_command(cmd)
        self.frame = self.backend.read_frame()
        self.truth = self.backend.ground_truth()
        self.steps += 1
        onset = False
        if self.truth is not None:
            onset = self.truth.collision and not self._in_contact
            self._in_contact = bool(self.truth.collision)
            self.collisions += int(self.truth.collision)
            self.min_clearance = min(self.min_clearance, float(self.truth.min_clearance))
        try:
            if onset:  # as an autopilot's crash detector would: one message per contact
                self.conn.mav.statustext_send(MAV_SEVERITY_CRITICAL, b"sitl: collision")
            self._send_telemetry(now, following)
        except OSError as e:  # nobody listening yet (ICMP port unreachable): keep flying
            log.debug("sitl send error: %s", e)

    def run(self, duration: float | None = None) -> dict[str, Any]:
        """Serve until :meth:`stop` (or for ``duration`` s of simulated time); returns :meth:`summary`."""
        t_start = time.monotonic()
        k = 0
        while not self._stop.is_set():
            if duration is not None and k * self.dt >= duration:
                break
            self.step()
            k += 1
            if self.realtime:
                target = t_start + k * self.dt
                delay = target - time.monotonic()
                if delay > 0:
                    self._stop.wait(delay)
                elif delay < -0.5:  # far behind (a stalled machine): resynchronise, do not burst
                    t_start = time.monotonic() - k * self.dt
        return self.summary()

    def start(self) -> SitlVehicle:
        """Run in a daemon thread (for tests and notebooks)."""
        self._thread = threading.Thread(target=self.run, name="sitl", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop serving (and join the thread of :meth:`start`)."""
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)

    def close(self) -> None:
        """Stop, close the link and the backend. Idempotent."""
        self.stop()
        try:
            self.conn.close()
        except Exception:
            pass
        self.backend.close()

    def summary(self) -> dict[str, Any]:
        """Ground truth of the run: steps, simulated time, collision periods, min clearance, position."""
        pos = None if self.truth is None else [float(x) for x in self.truth.position]
        return {
            "steps": self.steps,
            "sim_time_s": self.steps * self.dt,
            "collisions": self.collisions,
            "min_clearance_m": None if math.isinf(self.min_clearance) else self.min_clearance,
            "final_position": pos,
            "gcs_heard": self.gcs_heard,
        }


# ---- command line -------------------------------------------------------------------------------


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``safeteleop sitl``."""
    parser.add_argument(
        "--world", default="paper-wall", help="world preset, file or JSON (default paper-wall)"
    )
    parser.add_argument("--sensors", default="paper-sim", help="sensor preset (default paper-sim)")
    parser.add_argument(
        "--mavlink",
        default="udpout:127.0.0.1:14550",
        metavar="URL",
        help="pymavlink address to talk to (default udpout:127.0.0.1:14550)",
    )
    parser.add_argument("--dt", type=float, default=0.05, help="control period, s (default 0.05)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the simulator (default 0)")
    parser.add_argument(
        "--duration",
        type=float,
        default=None,
        help="stop after this many simulated seconds (default: run until interrupted)",
    )
    parser.add_argument(
        "--setpoint-timeout",
        type=float,
        default=0.5,
        help="hold after this many seconds without a set-point (default 0.5)",
    )


def run(args: argparse.Namespace) -> int:
    """Serve the simulator until interrupted; print the ground-truth summary as one JSON line."""
    from safeteleop_gym.backends.sim import SimBackend

    world: Any = args.world
    if isinstance(world, str) and world.lstrip().startswith("{"):
        world = json.loads(world)
    sim = SimBackend(world=world, sensors=args.sensors, dt=args.dt)
    vehicle = SitlVehicle(sim, args.mavlink, seed=args.seed, setpoint_timeout=args.setpoint_timeout)

    def _stop(signum, frame):  # noqa: ARG001 - signal handler signature
        vehicle._stop.set()

    signal.signal(signal.SIGTERM, _stop)
    signal.signal(signal.SIGINT, _stop)
    print(
        f"sitl: serving {args.world} as a MAVLink vehicle on {args.mavlink} (Ctrl-C to stop)",
        file=sys.stderr,
        flush=True,
    )
    try:
        summary = vehicle.run(args.duration)
    finally:
        vehicle.close()
    print(json.dumps(summary), flush=True)
    return 0
