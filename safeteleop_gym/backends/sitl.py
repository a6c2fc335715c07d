"""``safeteleop sitl``: the simulator served as a MAVLink vehicle that real ground stations accept.

A :class:`SitlVehicle` wraps the simulator (:class:`~safeteleop_gym.backends.sim.SimBackend`) and
runs it in real time as a MAVLink autopilot with a **personality**: ``px4``, ``ardupilot``
(Copter) or ``generic`` (:mod:`~safeteleop_gym.backends.sitl_firmware` holds their flight logic;
modes are encoded as each firmware does, :mod:`~safeteleop_gym.backends.mavlink_modes`). So the
MAVLink backend, MAVSDK, MAVProxy or QGroundControl each fly it as they fly the real firmware.

Every control period it reads the link, flies the vehicle, and sends (rates changeable by
``MAV_CMD_SET_MESSAGE_INTERVAL``):

- ``HEARTBEAT`` (1 Hz, and at once after a command; type quadrotor, the personality's
  ``MAV_AUTOPILOT``, ``base_mode`` and ``custom_mode`` as that firmware fills them), ``SYS_STATUS``,
  ``EXTENDED_SYS_STATE`` and ``GPS_RAW_INT`` (1 Hz; an ideal 3D fix);
- ``ATTITUDE`` (the IMU's reading), ``LOCAL_POSITION_NED`` (the true position and velocity: an
  ideal estimator), ``ALTITUDE`` (``altitude_terrain`` is the altimeter's reading),
  ``GLOBAL_POSITION_INT`` (the local position placed at ``origin`` on a flat earth), and
  ``POSITION_TARGET_LOCAL_NED`` while following a set-point (as PX4 and ArduPilot echo it);
- one ``DISTANCE_SENSOR`` per sonar at that sonar's rate: ``id`` = its index in the layout, its
  boresight as a ``MAV_SENSOR_ORIENTATION`` (``CUSTOM`` with a quaternion where no standard one
  fits), centimetres, ``signal_quality`` 100, or 1 with ``UINT16_MAX`` for an ``INVALID`` reading;
- ``HOME_POSITION`` and ``AUTOPILOT_VERSION`` on request (``MAV_CMD_REQUEST_MESSAGE``,
  ``GET_HOME_POSITION``, ``REQUEST_AUTOPILOT_CAPABILITIES``); ``PARAM_VALUE`` for the minimal
  parameter protocol (``PARAM_REQUEST_LIST``/``READ``/``SET``; the few parameters that drive it,
  :data:`~safeteleop_gym.backends.sitl_firmware.PARAMS`); ``STATUSTEXT`` for refusals, failsafes
  and, on the first period of each contact with an obstacle, "sitl: collision" (CRITICAL).

It listens to its ground station only (system ``gcs_system``, 255 by default as MAVProxy and
pymavlink use; MAVSDK's is 245): commands and set-points from any other system are ignored and
counted, a set-point with a non-finite value in a used field is refused (and said so), and with a
``signing_key`` every packet must carry a valid MAVLink 2 signature.

The world frame maps to local NED as north = x, east = -y, down = -z
(:mod:`~safeteleop_gym.backends.mavlink_frames`). On SIGTERM or SIGINT the command prints one JSON
line to stdout summarising the ground truth (:meth:`SitlVehicle.summary`).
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
from safeteleop_gym.backends import sitl_firmware as fw
from safeteleop_gym.backends.mavlink_link import LinkCounters, open_link, receive
from safeteleop_gym.backends.mavlink_modes import Autopilot
from safeteleop_gym.backends.sitl_firmware import Firmware, State

log = logging.getLogger(__name__)

MAV_TYPE_QUADROTOR = 2
MAV_TYPE_GCS = 6
MAV_DISTANCE_SENSOR_ULTRASOUND = 1
MAV_SEVERITY_CRITICAL = 2
MAV_SEVERITY_WARNING = 4
MAV_PARAM_TYPE_REAL32 = 9
MAV_CMD_GET_HOME_POSITION = 410
MAV_CMD_SET_MESSAGE_INTERVAL = 511
MAV_CMD_REQUEST_MESSAGE = 512
MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES = 520
MSG_SET_MODE = 11
# SYS_STATUS sensors: gyro, accel, mag, baro, GPS (the ideal estimator), laser/sonar ranging, AHRS, pre-arm.
SENSORS_PRESENT = 1 | 2 | 4 | 8 | 32 | 256 | 0x200000 | 0x10000000
GEOFENCE_OK = 0x100000
# AUTOPILOT_VERSION capabilities: PARAM_FLOAT, COMMAND_INT, SET_POSITION_TARGET_LOCAL_NED, MAVLINK2.
CAPABILITIES = 2 | 8 | 128 | 8192
EARTH_RADIUS = 6378137.0
HARD_LANDING = 1.0
"""A touchdown faster than this (m/s) is a contact, not a landing."""

PERSONALITIES = {"generic": Autopilot.GENERIC, "px4": Autopilot.PX4, "ardupilot": Autopilot.ARDUPILOT}

# Streams the sitl sends, by message id: default interval, s (0: only on request; the sonars keep
# their own rates and POSITION_TARGET_LOCAL_NED goes out while following).
STREAMS = {
    0: ("HEARTBEAT", 1.0),
    1: ("SYS_STATUS", 1.0),
    245: ("EXTENDED_SYS_STATE", 1.0),
    24: ("GPS_RAW_INT", 1.0),
    30: ("ATTITUDE", 0.0),
    32: ("LOCAL_POSITION_NED", 0.0),
    141: ("ALTITUDE", 0.0),
    33: ("GLOBAL_POSITION_INT", 0.1),
    242: ("HOME_POSITION", 0.0),
    148: ("AUTOPILOT_VERSION", 0.0),
    132: ("DISTANCE_SENSOR", 0.0),
    85: ("POSITION_TARGET_LOCAL_NED", 0.0),
}
_EVERY_PERIOD = {30, 32, 141, 132, 85}


class SitlVehicle:
    """Serve ``backend`` as a MAVLink vehicle on ``url``.

    Parameters
    ----------
    backend : SimBackend
        The simulator to serve; it is reset here.
    url : str
        pymavlink address of the link; ``udpout:127.0.0.1:14550`` sends to a ground station
        listening with ``udpin:127.0.0.1:14550`` (the MAVLink backend's default).
    personality : {"generic", "px4", "ardupilot"}
        Which firmware to behave as (module docstring).
    start : {"air", "ground"}, optional
        Begin hovering at the world's start, armed and following set-points, or disarmed on the
        floor below it (PX4 in LOITER, ArduPilot in STABILIZE, as they boot). Default: ``air`` for
        the generic personality, ``ground`` for the others.
    seed : int, optional
        Passed to ``backend.reset``.
    realtime : bool
        Pace control periods by the wall clock (False: as fast as the link allows, for tests).
    setpoint_timeout : float, optional
        Seconds without a set-point after which the vehicle holds (the personality's parameter
        by default: PX4 ``COM_OF_LOSS_T`` 1 s, ArduPilot ``GUID_TIMEOUT`` 3 s, generic 0.5 s).
    system_id, component_id : int
        The vehicle's MAVLink ids.
    gcs_system : int
        The system id of the only ground station obeyed.
    signing_key : str or bytes, optional
        MAVLink 2 signing secret (see :func:`~safeteleop_gym.backends.mavlink_link.signing_secret`).
    origin : (lat, lon, alt)
        Where the local origin is on earth (degrees, metres above sea level) for
        ``GLOBAL_POSITION_INT`` and ``HOME_POSITION``; default PX4's SITL home.
    """

    def __init__(
        self,
        backend: Any,
        url: str = "udpout:127.0.0.1:14550",
        *,
        personality: str = "generic",
        start: str | None = None,
        seed: int | None = None,
        realtime: bool = True,
        setpoint_timeout: float | None = None,
        system_id: int = 1,
        component_id: int = 1,
        gcs_system: int = 255,
        signing_key: str | bytes | None = None,
        origin: tuple[float, float, float] = (47.397742, 8.545594, 488.0),
    ) -> None:
        if personality not in PERSONALITIES:
            raise ValueError(f"personality: must be one of {', '.join(PERSONALITIES)}, got {personality!r}")
        start = start or ("air" if personality == "generic" else "ground")
        if start not in ("air", "ground"):
            raise ValueError(f"start: must be 'air' or 'ground', got {start!r}")
        self.backend = backend
        self.url = url
        self.dt = float(backend.dt)
        self.realtime = realtime
        self.system_id = int(system_id)
        self.gcs_system = int(gcs_system)
        self.origin = tuple(float(x) for x in origin)
        self.counters = LinkCounters()
        """Packets the sitl refused: malformed, unsigned, and ``foreign`` (not from its ground station)."""
        self.rejected_setpoints = 0
        """Set-points refused for a non-finite or unsupported field."""
        self.conn = open_link(
            url, source_system=system_id, source_component=component_id, signing_key=signing_key
        )
        params = backend.params
        self.firmware = Firmware(
            PERSONALITIES[personality],
            airborne=start == "air",
            max_speed=float(params.max_speed),
            max_vertical_speed=float(params.max_vertical_speed),
            setpoint_timeout=setpoint_timeout,
            system_id=self.system_id,
        )
        self.accept_setpoints = True
        """Set False to play a vehicle that stops following set-points (it holds and stops echoing)."""
        self._hull = float(params.hull_radius)
        self.frame = backend.reset(seed)
        self.truth = backend.ground_truth()
        self._floor = float(backend.world.floor_z)
        if start == "ground":
            self._set_down()
        self._home = self.truth.position.copy()
        layout = backend.layout
        self._orientation = []
        self._quaternion = []
        for d in layout.directions:
            o = mf.direction_to_orientation(d)
            self._orientation.append(o)
            custom = o == mf.ORIENTATION_CUSTOM
            self._quaternion.append(mf.direction_to_quaternion(d) if custom else (0.0, 0.0, 0.0, 0.0))
        self._next_sonar = np.zeros(layout.n)
        self._interval = {mid: iv for mid, (_, iv) in STREAMS.items()}
        self._next_send: dict[int, float] = {}
        self._once: set[int] = set()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._ignored: set[int] = set()
        self._last_refusal = -math.inf
        self.steps = 0
        self._in_contact = False
        self._resting = self._state().floor_gap <= fw.LANDED_GAP
        self._applied = np.zeros(4)
        self.collisions = 0
        self.contact_steps = 0
        self.min_clearance = math.inf
        self.gcs_heard = False

    # ---- state ----------------------------------------------------------------------------------

    def _state(self) -> State:
        t = self.truth
        return State(
            t.position, t.velocity, float(t.attitude[2]), float(t.position[2]) - self._floor - self._hull
        )

    def _set_down(self) -> None:
        """Put the vehicle down on the floor below its start, before serving (not counted)."""
        for _ in range(int(30.0 / self.dt)):
            s = self._state()
            if s.floor_gap <= 0.01 and abs(float(s.velocity[2])) < 0.05:
                break
            self.backend.send_command(np.array([0.0, 0.0, -2.0 if s.floor_gap > 0.3 else -0.3, 0.0]))
            self.frame = self.backend.read_frame()
            self.truth = self.backend.ground_truth()

    # ---- protocol -------------------------------------------------------------------------------

    def _receive(self, now: float) -> None:
        for msg in receive(self.conn, 0.0, self.counters):
            src = msg.get_srcSystem()
            if src != self.gcs_system:
                self.counters.foreign += 1
                if src not in self._ignored and src != self.system_id:
                    self._ignored.add(src)
                    log.warning("sitl: ignoring system %d (the ground station is %d)", src, self.gcs_system)
                continue
            try:
                self._handle(msg, now)
            except Exception:  # one odd message never stops the vehicle
                log.exception("sitl: cannot handle %s", msg.get_type())

    def _handle(self, msg: Any, now: float) -> None:
        mtype = msg.get_type()
        if mtype == "HEARTBEAT":
            self.gcs_heard = self.gcs_heard or msg.type == MAV_TYPE_GCS
            return
        if getattr(msg, "target_system", self.system_id) not in (0, self.system_id):
            return
        if mtype == "SET_POSITION_TARGET_LOCAL_NED":
            try:
                sp = fw.parse_setpoint(msg)
            except ValueError as e:
                self.rejected_setpoints += 1
                self._refusal(now, f"sitl: set-point refused ({e})")
                return
            if self.accept_setpoints:
                self.firmware.offer_setpoint(sp, now)
        elif mtype in ("COMMAND_LONG", "COMMAND_INT"):
            self._command(msg, now)
        elif mtype == "SET_MODE":  # the older form of DO_SET_MODE (ArduPilot answers with an ACK)
            params = (float(msg.base_mode), float(msg.custom_mode), 0.0, 0.0, 0.0, 0.0, 0.0)
            if self.firmware.autopilot == Autopilot.PX4:
                params = (
                    params[0],
                    float((msg.custom_mode >> 16) & 0xFF),
                    float(msg.custom_mode >> 24),
                    0,
                    0,
                    0,
                    0,
                )
            result = self.firmware.command(fw.MAV_CMD_DO_SET_MODE, params, self._state(), now)
            self.conn.mav.command_ack_send(MSG_SET_MODE, result)
            self._once.add(0)
        elif mtype == "PARAM_REQUEST_LIST":
            for i in range(len(self.firmware.params)):
                self._send_param(i)
        elif mtype == "PARAM_REQUEST_READ":
            names = list(self.firmware.params)
            name = str(msg.param_id).rstrip("\x00")
            index = int(msg.param_index)
            if 0 <= index < len(names):
                self._send_param(index)
            elif name in names:
                self._send_param(names.index(name))
        elif mtype == "PARAM_SET":
            name = str(msg.param_id).rstrip("\x00")
            if name in self.firmware.params:
                self.firmware.set_param(name, float(msg.param_value))
                self._send_param(list(self.firmware.params).index(name))

    def _refusal(self, now: float, text: str) -> None:
        log.warning(text)
        if now - self._last_refusal >= 1.0:  # at most one a second on the link
            self._last_refusal = now
            self._statustext(MAV_SEVERITY_WARNING, text)

    def _command(self, msg: Any, now: float) -> None:
        cmd = int(msg.command)
        if msg.get_type() == "COMMAND_INT":
            p = (msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x), float(msg.y), msg.z)
        else:
            p = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7)
        params = tuple(float(x) for x in p)
        if cmd == MAV_CMD_SET_MESSAGE_INTERVAL:
            mid, interval = params[0], params[1]
            if not (math.isfinite(mid) and int(mid) in STREAMS and math.isfinite(interval)):
                result = fw.MAV_RESULT_UNSUPPORTED
            else:
                default = STREAMS[int(mid)][1]
                self._interval[int(mid)] = (
                    -1.0 if interval < 0 else (default if interval == 0 else interval / 1e6)
                )
                result = fw.MAV_RESULT_ACCEPTED
        elif cmd in (
            MAV_CMD_REQUEST_MESSAGE,
            MAV_CMD_GET_HOME_POSITION,
            MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES,
        ):
            mid = {MAV_CMD_GET_HOME_POSITION: 242, MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: 148}.get(
                cmd, params[0]
            )
            ok = math.isfinite(mid) and int(mid) in STREAMS
            if ok:
                self._once.add(int(mid))
            result = fw.MAV_RESULT_ACCEPTED if ok else fw.MAV_RESULT_UNSUPPORTED
        else:
            was_armed = self.firmware.armed
            result = self.firmware.command(cmd, params, self._state(), now)
            if self.firmware.armed and not was_armed:
                self._home = self.truth.position.copy()  # as both firmwares set home on arming
            self._once.add(0)  # a HEARTBEAT at once shows the new mode or armed state
        self.conn.mav.command_ack_send(cmd, result)

    def _send_param(self, index: int) -> None:
        names = list(self.firmware.params)
        name = names[index]
        self.conn.mav.param_value_send(
            name.encode("ascii"), self.firmware.params[name], MAV_PARAM_TYPE_REAL32, len(names), index
        )

    def _statustext(self, severity: int, text: str) -> None:
        self.conn.mav.statustext_send(severity, text.encode("ascii", "replace")[:50])

    # ---- telemetry ------------------------------------------------------------------------------

    def _due(self, mid: int, now: float) -> bool:
        if mid in self._once:
            self._once.discard(mid)
            return True
        iv = self._interval[mid]
        if iv < 0 or (iv == 0 and mid not in _EVERY_PERIOD):
            return False
        if now + 1e-9 < self._next_send.get(mid, -math.inf):
            return False
        self._next_send[mid] = now + max(iv, self.dt * 0.5)
        return True

    def _geodetic(self, position: np.ndarray) -> tuple[int, int, int]:
        """(lat, lon in degE7, altitude AMSL in mm) of a world position, on a flat earth at ``origin``."""
        lat0, lon0, alt0 = self.origin
        north, east = float(position[0]), -float(position[1])
        lat = lat0 + math.degrees(north / EARTH_RADIUS)
        lon = lon0 + math.degrees(east / (EARTH_RADIUS * math.cos(math.radians(lat0))))
        return int(round(lat * 1e7)), int(round(lon * 1e7)), int(round((alt0 + float(position[2])) * 1000))

    def _send_telemetry(self, now: float, following: bool) -> None:
        mav = self.conn.mav
        f, truth, firm = self.frame, self.truth, self.firmware
        t_ms = int(round(f.t * 1000.0)) & 0xFFFFFFFF
        state = self._state()
        if self._due(0, now):
            base, custom, status = firm.heartbeat()
            mav.heartbeat_send(MAV_TYPE_QUADROTOR, int(firm.autopilot), base, custom, status)
        if self._due(1, now):
            s = SENSORS_PRESENT
            # No geofence, so none breached: its health bit is set, as ArduPilot reports it.
            mav.sys_status_send(s, s, s | GEOFENCE_OK, 0, 65535, -1, -1, 0, 0, 0, 0, 0, 0)
        if self._due(24, now):  # the ideal estimator's GNSS: a 3D fix, good geometry
            lat, lon, alt_mm = self._geodetic(truth.position)
            speed = int(round(math.hypot(*truth.velocity[:2]) * 100))
            mav.gps_raw_int_send(int(f.t * 1e6), 3, lat, lon, alt_mm, 80, 120, speed, 65535, 12)
        if self._due(245, now):
            mav.extended_sys_state_send(0, firm.landed_state(state))
        if self._due(148, now):
            mav.autopilot_version_send(
                CAPABILITIES, 1 << 16, 0, 0, 0, b"sitl\0\0\0\0", [0] * 8, [0] * 8, 0, 0, self.system_id
            )
        if self._due(242, now):
            lat, lon, alt = self._geodetic(self._home)
            hx, hy, hz = mf.world_to_ned(self._home)
            mav.home_position_send(lat, lon, alt, hx, hy, hz, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0)
        roll, pitch, yaw = mf.attitude_world_to_ned(*f.attitude)
        if self._due(30, now):
            mav.attitude_send(t_ms, roll, pitch, yaw, 0.0, 0.0, 0.0)
        p = mf.world_to_ned(truth.position)
        v = mf.world_to_ned(truth.velocity)
        if self._due(32, now):
            mav.local_position_ned_send(t_ms, *p, *v)
        if self._due(141, now):
            alt = f.altitude if math.isfinite(f.altitude) else -9999.0
            z = float(truth.position[2])
            mav.altitude_send(int(f.t * 1e6), math.nan, math.nan, z, math.nan, alt, alt)
        if self._due(33, now):
            lat, lon, alt_mm = self._geodetic(truth.position)
            rel = int(round((float(truth.position[2]) - float(self._home[2])) * 1000))
            hdg = int(round(math.degrees(yaw) * 100)) % 36000
            vcm = [int(round(x * 100)) for x in v]
            mav.global_position_int_send(t_ms, lat, lon, alt_mm, rel, *vcm, hdg)
        if following and self._due(85, now):
            vx, vy, vz, wz = mf.command_world_to_ned(self._applied)
            mav.position_target_local_ned_send(
                t_ms, mf.MAV_FRAME_LOCAL_NED, mf.VELOCITY_YAW_RATE_TYPE_MASK, 0.0, 0.0, 0.0, vx, vy, vz,
                0.0, 0.0, 0.0, 0.0, wz,
            )  # fmt: skip
        if self._interval[132] >= 0:
            self._send_sonars(t_ms)

    def _send_sonars(self, t_ms: int) -> None:
        f = self.frame
        layout = f.layout
        for i in range(layout.n):
            if f.t + 1e-9 < self._next_sonar[i]:
                continue
            self._next_sonar[i] = f.t + max(1.0 / float(layout.rate_hz[i]), self._interval[132])
            cur, lo, hi, quality = mf.distance_message_fields(
                float(f.sonar_range[i]),
                int(f.sonar_status[i]),
                float(layout.min_range[i]),
                float(layout.max_range[i]),
            )
            fov = float(layout.fov[i])
            self.conn.mav.distance_sensor_send(
                t_ms, lo, hi, cur, MAV_DISTANCE_SENSOR_ULTRASOUND, i, self._orientation[i], 255, fov, fov,
                self._quaternion[i], quality,
            )  # fmt: skip

    # ---- running --------------------------------------------------------------------------------

    def step(self) -> None:
        """One control period: read the link, fly, and send telemetry."""
        now = time.monotonic()
        self._receive(now)
        state = self._state()
        cmd = self.firmware.control(state, now)
        following = self.firmware.following(now) and self.accept_setpoints
        self._applied = cmd
        prev_vz = float(self.truth.velocity[2])
        self.backend.send_command(cmd)
        self.frame = self.backend.read_frame()
        self.truth = self.backend.ground_truth()
        self.steps += 1
        onset = self._count_contact(prev_vz)
        try:
            for text in self.firmware.messages:
                self._statustext(MAV_SEVERITY_WARNING, text)
            self.firmware.messages.clear()
            if onset:  # as an autopilot's crash detector would: one message per contact
                self._statustext(MAV_SEVERITY_CRITICAL, "sitl: collision")
            self._send_telemetry(now, following)
        except OSError as e:  # nobody listening yet (ICMP port unreachable): keep flying
            log.debug("sitl send error: %s", e)

    def _count_contact(self, prev_vz: float) -> bool:
        """Count this period's contact with an obstacle; True on its first period.

        Resting on the floor, or touching down on it slower than :data:`HARD_LANDING`, is no
        contact; a hard landing is one.
        """
        t = self.truth
        gap = float(t.position[2]) - self._floor - self._hull
        if t.collision and gap <= fw.LANDED_GAP:
            if not (self._resting or self._in_contact):  # touchdown: soft, or a crash
                self._resting = prev_vz > -HARD_LANDING
            contact = not self._resting
        else:
            self._resting = False
            contact = bool(t.collision)
        if gap > fw.LANDED_GAP:
            self.min_clearance = min(self.min_clearance, float(t.min_clearance))
        onset = contact and not self._in_contact
        self._in_contact = contact
        self.collisions += int(onset)
        self.contact_steps += int(contact)
        return onset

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
        """Ground truth of the run and what the link refused.

        ``collisions`` counts contacts with obstacles (a hard landing included; resting on the
        floor is none), ``contact_steps`` the periods spent in them; ``min_clearance_m`` is over the
        periods off the floor.
        """
        pos = None if self.truth is None else [float(x) for x in self.truth.position]
        return {
            "personality": self.firmware.autopilot.name.lower(),
            "steps": self.steps,
            "sim_time_s": self.steps * self.dt,
            "collisions": self.collisions,
            "contact_steps": self.contact_steps,
            "min_clearance_m": None if math.isinf(self.min_clearance) else self.min_clearance,
            "final_position": pos,
            "armed": self.firmware.armed,
            "mode": self.firmware.mode,
            "gcs_heard": self.gcs_heard,
            "refused": {
                "foreign": self.counters.foreign,
                "unsigned": self.counters.unsigned,
                "malformed": self.counters.malformed,
                "setpoints": self.rejected_setpoints,
            },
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
    parser.add_argument(
        "--personality",
        choices=sorted(PERSONALITIES),
        default="generic",
        help="behave as PX4, ArduPilot Copter, or a generic vehicle (default generic)",
    )
    parser.add_argument(
        "--start",
        choices=("air", "ground"),
        default=None,
        help="start hovering (armed) or disarmed on the floor (default: air for generic, else ground)",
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
        default=None,
        help="hold after this many seconds without a set-point (default: the personality's parameter)",
    )
    parser.add_argument(
        "--system-id", type=int, default=1, help="the vehicle's MAVLink system id (default 1)"
    )
    parser.add_argument(
        "--gcs-system",
        type=int,
        default=255,
        help="system id of the only ground station obeyed (default 255; MAVSDK uses 245)",
    )
    parser.add_argument(
        "--signing-key",
        default=None,
        metavar="KEY",
        help="MAVLink 2 signing: a passphrase (SHA-256, as MAVProxy) or 64 hex digits",
    )
    parser.add_argument(
        "--autopilot",
        choices=("project", "ardupilot"),
        default="project",
        help="project: this simulator serves MAVLink itself (default); ardupilot: a genuine ArduCopter "
        "SITL flies in the world, this simulator as its physics",
    )
    from safeteleop_gym.backends.ardupilot import cli as ardupilot_cli

    ardupilot_cli.add_arguments(parser)


def run(args: argparse.Namespace) -> int:
    """Serve the simulator until interrupted; print the ground-truth summary as one JSON line."""
    if args.autopilot == "ardupilot":
        from safeteleop_gym.backends.ardupilot import cli as ardupilot_cli

        return ardupilot_cli.run(args)
    from safeteleop_gym.backends.sim import SimBackend

    # JSON text as --world is read by load_world, as gym.make(world=...) reads it.
    sim = SimBackend(world=args.world, sensors=args.sensors, dt=args.dt)
    vehicle = SitlVehicle(
        sim,
        args.mavlink,
        personality=args.personality,
        start=args.start,
        seed=args.seed,
        setpoint_timeout=args.setpoint_timeout,
        system_id=args.system_id,
        gcs_system=args.gcs_system,
        signing_key=args.signing_key,
    )

    def _stop(signum, frame):  # noqa: ARG001 - signal handler signature
        vehicle._stop.set()

    signal.signal(signal.SIGTERM, _stop)
    signal.signal(signal.SIGINT, _stop)
    print(
        f"sitl: serving {args.world} as a {args.personality} vehicle on {args.mavlink} (Ctrl-C to stop)",
        file=sys.stderr,
        flush=True,
    )
    try:
        summary = vehicle.run(args.duration)
    finally:
        vehicle.close()
    print(json.dumps(summary), flush=True)
    return 0
