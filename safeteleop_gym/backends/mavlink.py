"""A MAVLink vehicle (PX4, ArduPilot, or ``safeteleop sitl``) behind the :class:`VehicleBackend` seam.

The backend is a ground-station client over pymavlink. Two threads do the link work:

- a receiver keeps the newest ``HEARTBEAT``, ``ATTITUDE``, ``LOCAL_POSITION_NED``, ``ALTITUDE``,
  ``DISTANCE_SENSOR`` (one per range sensor), ``POSITION_TARGET_LOCAL_NED``, ``EXTENDED_SYS_STATE``
  and ``COMMAND_ACK`` of the configured vehicle (``target_system``, default 1: the first system
  heard is not trusted), through :mod:`~safeteleop_gym.backends.mavlink_link`, which frames UDP
  datagrams one by one, drops messages older than the newest of their kind (by the vehicle's
  ``time_boot_ms``), and checks MAVLink 2 signatures when ``signing_key`` is given;
- a keep-alive streams the newest velocity + yaw-rate set-point
  (``SET_POSITION_TARGET_LOCAL_NED``, ``MAV_FRAME_LOCAL_NED``, type mask
  :data:`~safeteleop_gym.backends.mavlink_frames.VELOCITY_YAW_RATE_TYPE_MASK`) at a steady
  ``setpoint_rate_hz`` (PX4 offboard needs more than 2 Hz; ArduPilot GUIDED stops after 3 s without
  one) and a ground-station ``HEARTBEAT`` at 1 Hz, whatever the environment's own pace.

``read_frame`` waits for the wall clock to end the control period and turns the newest messages
into a :class:`~safeteleop_gym.SensorFrame` (frames and units:
:mod:`~safeteleop_gym.backends.mavlink_frames`; world x = north, y = west, z = up). Flight modes
are asked for and recognised as each firmware encodes them (:mod:`~safeteleop_gym.backends.mavlink_modes`):
PX4 flies set-points in OFFBOARD, ArduPilot in GUIDED.

Failsafes
---------
- **Link lost**: no message at all from the vehicle for ``link_timeout`` (0.5 s; its telemetry
  streams at tens of Hz), or no ``HEARTBEAT`` for ``heartbeat_timeout`` (2.5 s: heartbeats come at
  1 Hz). The loss is latched until the next ``reset``: the keep-alive commands a hold (zero velocity
  and yaw rate) from then on, and :attr:`link_lost` tells the environment to truncate the episode.
  Stale, foreign, unsigned or malformed packets do not count as messages.
- **Silent sensor**: a range sensor silent for ``sensor_timeout`` (0.5 s) reads ``INVALID`` while
  the rest of the link lives, and :meth:`link_info` names it (``silent_sensors``): no shield takes
  a silent sonar for free space.
- **Unexpected disarm**: a vehicle armed during the episode that reports itself disarmed without
  this backend having landed or disarmed it (a crash detector, a forged command, a failsafe) is
  latched in :attr:`disarmed_in_flight`; the environment truncates the episode.
- **Stale command**: a set-point older than ``command_timeout`` (0.5 s: the environment stopped
  stepping) is replaced by a hold, so a hung program never leaves the vehicle flying on.
- **Set-points not accepted**: where the vehicle echoes its target in ``POSITION_TARGET_LOCAL_NED``
  (PX4 and ArduPilot do while following set-points), no echo matching a recent set-point for
  ``feedback_timeout`` (1 s), or a ``HEARTBEAT`` showing the vehicle left offboard / GUIDED mode,
  sets :attr:`setpoints_accepted` to False (it is None while the vehicle has given no feedback).

The autopilot's own failsafes stay the last line of defence when the link is really gone: configure
PX4's ``COM_OF_LOSS_T``/``COM_OBL_RC_ACT`` and ArduPilot's ``FS_GCS_ENABLE``/``GUID_TIMEOUT``
(see ``docs/hardware.md``).
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np

from safeteleop_gym.backends import mavlink_frames as mf
from safeteleop_gym.backends import mavlink_modes as modes
from safeteleop_gym.backends.base import GroundTruth
from safeteleop_gym.backends.mavlink_link import (
    LinkCounters,
    MessageGuard,
    import_mavutil,
    open_link,
    receive,
)
from safeteleop_gym.backends.mavlink_modes import Autopilot
from safeteleop_gym.backends.registry import register_backend
from safeteleop_gym.backends.streamed_setpoint import StreamedSetpoint
from safeteleop_gym.errors import BackendError, ConfigError
from safeteleop_gym.sensor_frame import SensorFrame, SensorLayout, SonarStatus

__all__ = ["LinkStatus", "MavlinkBackend", "import_mavutil", "resolve_layout"]

log = logging.getLogger(__name__)

# MAVLink constants used here (common.xml), so that this module reads without pymavlink at hand.
MAV_TYPE_GCS = 6
MAV_AUTOPILOT_INVALID = 8
MAV_CMD_NAV_LAND = 21
MAV_CMD_NAV_TAKEOFF = 22
MAV_CMD_DO_SET_MODE = 176
MAV_CMD_COMPONENT_ARM_DISARM = 400
MAV_CMD_SET_MESSAGE_INTERVAL = 511
MAV_RESULT_ACCEPTED = 0
MAV_COMP_ID_AUTOPILOT1 = 1
MAV_COMP_ID_MISSIONPLANNER = 190
MAV_LANDED_STATE_ON_GROUND = 1
MAV_SEVERITY_WARNING = 4
EKF_POS_HORIZ_ABS = 0x10  # EKF_STATUS_REPORT.flags: an absolute horizontal position (ArduPilot)

STREAMS_HZ: dict[str, tuple[int, float]] = {
    "ATTITUDE": (30, 20.0),
    "LOCAL_POSITION_NED": (32, 20.0),
    "DISTANCE_SENSOR": (132, 20.0),
    "POSITION_TARGET_LOCAL_NED": (85, 10.0),
    "EXTENDED_SYS_STATE": (245, 2.0),
}
"""Messages the backend asks PX4 and ArduPilot to stream (``MAV_CMD_SET_MESSAGE_INTERVAL``): id, Hz."""


@dataclass(frozen=True)
class LinkStatus:
    """The health of the link and of the vehicle's response, at one instant.

    Attributes
    ----------
    link_lost : bool
        Latched since the last reset: no message for ``link_timeout`` or no heartbeat for
        ``heartbeat_timeout``.
    setpoints_accepted : bool or None
        Whether the vehicle is following the streamed set-points; None while it gave no feedback.
    message_age, heartbeat_age : float
        Seconds since the last message / the last HEARTBEAT from the vehicle (inf before any).
    reason : str
        Why the link is lost, the vehicle disarmed or the set-points are refused; empty when all
        is well.
    disarmed_in_flight : bool
        Latched since the last reset: the vehicle disarmed without being told to by this backend.
    """

    link_lost: bool
    setpoints_accepted: bool | None
    message_age: float
    heartbeat_age: float
    reason: str = ""
    disarmed_in_flight: bool = False


def resolve_layout(layout: SensorLayout | None, sensors: Any) -> SensorLayout:
    """``layout`` if given, else the layout of the sensor suite ``sensors`` (preset name or dict)."""
    if layout is not None:
        if not isinstance(layout, SensorLayout):
            raise ConfigError(f"layout: expected a SensorLayout, got {type(layout).__name__}")
        return layout
    from safeteleop_gym.sensors.presets import load_sensors

    return load_sensors(sensors)[0]


def _positive(name: str, value: float) -> float:
    v = float(value)
    if not (math.isfinite(v) and v > 0):
        raise ConfigError(f"backend_kwargs.{name}: must be a positive number of seconds or Hz, got {value!r}")
    return v


class MavlinkBackend(StreamedSetpoint):
    """Fly a MAVLink vehicle through the environment.

    Parameters
    ----------
    url : str
        A pymavlink address: ``udpin:127.0.0.1:14550`` (listen; ``safeteleop sitl`` and PX4 SITL
        send there), ``udpout:HOST:PORT``, ``tcp:HOST:PORT`` (ArduPilot SITL: ``tcp:127.0.0.1:5760``),
        ``/dev/ttyACM0`` (``baud`` applies).
    layout, sensors
        The range sensors' geometry: a :class:`SensorLayout`, or a sensor suite (preset name or dict,
        default ``"paper-sim"``) whose layout is used. DISTANCE_SENSOR messages are matched to its
        sonars by ``sensor_ids`` or, by default, by orientation (nearest boresight within 22.5 deg).
    dt : float
        Control period, s.
    target_system, target_component : int
        The vehicle's MAVLink ids (PX4's ``MAV_SYS_ID``, ArduPilot's ``SYSID_THISMAV``; the autopilot
        is component 1). Only messages from them are believed: another vehicle or a forger heard
        first is ignored (and counted in :meth:`link_info`).
    signing_key : str or bytes, optional
        MAVLink 2 signing secret (32 bytes, 64 hex digits, or a passphrase hashed by SHA-256 as
        MAVProxy's ``signing setup`` does). Every packet sent is signed and unsigned packets are
        refused; configure the same key on the vehicle (ArduPilot: ``signing setup`` in MAVProxy;
        ``safeteleop sitl --signing-key``).
    setpoint_rate_hz : float
        Keep-alive streaming rate of set-points.
    link_timeout, heartbeat_timeout, sensor_timeout, command_timeout, feedback_timeout : float
        Failsafe times, s (module docstring).
    connect_timeout : float
        How long ``reset`` waits for the vehicle's HEARTBEAT and first ATTITUDE, s.
    position_timeout : float
        How long ``reset`` waits for a position estimate before arming (ArduPilot's EKF takes
        ~40 s after boot), s.
    sensor_ids : dict, optional
        ``{DISTANCE_SENSOR id: sonar index}``; sensors not listed are matched by orientation.
    min_signal_quality : int
        Readings with ``1 < signal_quality < min_signal_quality`` are INVALID (1 always is).
    altitude_source : {"auto", "altitude", "local_position", "none"}
        Where ``frame.altitude`` comes from: ``ALTITUDE.altitude_terrain`` (an altimeter's height
        above the ground below), ``-z`` of ``LOCAL_POSITION_NED`` (height above the local origin),
        or ``auto``: the former while the vehicle streams ALTITUDE, else the latter.
    offboard : bool
        On reset, ask PX4 for OFFBOARD or ArduPilot for GUIDED mode (the modes that follow
        set-points). A generic autopilot follows them as it is.
    takeoff_altitude : float, optional
        On reset, arm and take off to this height (m) if the vehicle is disarmed. Without it a
        disarmed vehicle is left on the ground.
    request_streams : bool
        On reset, ask PX4 and ArduPilot for the messages of :data:`STREAMS_HZ` by
        ``MAV_CMD_SET_MESSAGE_INTERVAL`` (ArduPilot streams little by default).
    connection : optional
        An open pymavlink connection to use instead of opening ``url``.
    world, max_speed, render_mode
        Accepted from the environment and ignored: the vehicle is where it is, and its speed limits
        are the autopilot's (the environment scales actions by its own ``max_speed``).
    """

    def __init__(
        self,
        url: str = "udpin:127.0.0.1:14550",
        *,
        layout: SensorLayout | None = None,
        sensors: Any = "paper-sim",
        dt: float = 0.05,
        target_system: int = 1,
        target_component: int = MAV_COMP_ID_AUTOPILOT1,
        signing_key: str | bytes | None = None,
        setpoint_rate_hz: float = 20.0,
        link_timeout: float = 0.5,
        heartbeat_timeout: float = 2.5,
        sensor_timeout: float = 0.5,
        command_timeout: float = 0.5,
        feedback_timeout: float = 1.0,
        connect_timeout: float = 10.0,
        position_timeout: float = 90.0,
        sensor_ids: dict[int, int] | None = None,
        min_signal_quality: int = 0,
        altitude_source: str = "auto",
        offboard: bool = True,
        takeoff_altitude: float | None = None,
        request_streams: bool = True,
        source_system: int = 255,
        source_component: int = MAV_COMP_ID_MISSIONPLANNER,
        baud: int = 57600,
        connection: Any = None,
        world: Any = None,
        max_speed: float | None = None,
        render_mode: str | None = None,
    ) -> None:
        self.layout = resolve_layout(layout, sensors)
        self.dt = _positive("dt", dt)
        self.setpoint_period = 1.0 / _positive("setpoint_rate_hz", setpoint_rate_hz)
        self.link_timeout = _positive("link_timeout", link_timeout)
        self.heartbeat_timeout = _positive("heartbeat_timeout", heartbeat_timeout)
        self.sensor_timeout = _positive("sensor_timeout", sensor_timeout)
        self.command_timeout = _positive("command_timeout", command_timeout)
        self.feedback_timeout = _positive("feedback_timeout", feedback_timeout)
        self.connect_timeout = _positive("connect_timeout", connect_timeout)
        self.position_timeout = _positive("position_timeout", position_timeout)
        if altitude_source not in ("auto", "altitude", "local_position", "none"):
            raise ConfigError(
                "backend_kwargs.altitude_source: must be 'auto', 'altitude', 'local_position' or 'none', "
                f"got {altitude_source!r}"
            )
        for name, v in (("target_system", target_system), ("target_component", target_component)):
            if isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= 255:
                raise ConfigError(f"backend_kwargs.{name}: must be a MAVLink id 1..255, got {v!r}")
        self.altitude_source = altitude_source
        self.min_signal_quality = int(min_signal_quality)
        self.offboard = bool(offboard)
        self.request_streams = bool(request_streams)
        self.takeoff_altitude = (
            None if takeoff_altitude is None else _positive("takeoff_altitude", takeoff_altitude)
        )
        n = self.layout.n
        self._sensor_ids = {}
        for sid, idx in (sensor_ids or {}).items():
            if not 0 <= int(idx) < n:
                raise ConfigError(f"backend_kwargs.sensor_ids[{sid}]: sonar index {idx} outside 0..{n - 1}")
            self._sensor_ids[int(sid)] = int(idx)
        self.url = url
        self.target_system = int(target_system)
        self.target_component = int(target_component)
        self.autopilot: int | None = None
        """The vehicle's ``MAV_AUTOPILOT`` (from its HEARTBEAT); None before one is heard."""

        self._lock = threading.Lock()
        self._send_lock = threading.Lock()
        self._ack = threading.Condition(self._lock)
        self._stop = threading.Event()
        self.counters = LinkCounters()
        """Packets the link dropped since the last reset (malformed, unsigned, foreign, stale)."""
        self._guard = MessageGuard(self.target_system, self.target_component, self.counters)
        # Telemetry, guarded by _lock. Times are time.monotonic().
        self._last_msg = -math.inf
        self._last_heartbeat = -math.inf
        self._base_mode = 0
        self._custom_mode = 0
        self._attitude: np.ndarray | None = None
        self._attitude_t = -math.inf
        self._position = np.full(3, np.nan)
        self._velocity = np.full(3, np.nan)
        self._local_t = -math.inf
        self._altitude = math.nan
        self._altitude_t = -math.inf
        self._landed_state = 0
        self._ekf_flags: int | None = None
        self._sonar_range = np.full(n, np.nan)
        self._sonar_status = np.full(n, int(SonarStatus.INVALID), dtype=np.int8)
        self._sonar_t = np.full(n, -math.inf)
        self.signal_quality = np.zeros(n, dtype=np.int16)
        """The newest ``signal_quality`` of each sonar (0 = unknown, 1 = invalid, 100 = perfect)."""
        self._sensor_map: dict[tuple[int, int], int] = {}
        self._unmatched: set[tuple[int, int]] = set()
        self._feedback_t = -math.inf
        self._feedback_ever = False
        self._acks: dict[int, int] = {}
        self.status_texts: deque[tuple[float, int, str]] = deque(maxlen=100)
        """The vehicle's newest STATUSTEXT messages: ``(monotonic time, MAV_SEVERITY, text)``."""
        # Commands, guarded by _lock.
        self._command = np.zeros(4)
        self._command_t = -math.inf
        self._hold = True
        self._paused = False  # no set-points at all (ArduPilot's take-off yields to any set-point)
        self._sent: deque[tuple[float, tuple[float, float, float, float]]] = deque(maxlen=64)
        self._mode_wanted: str | None = None
        self._lost_latched = False
        self._lost_reason = ""
        self._expect_armed = False
        self._disarmed_latched = False
        self._rejected_logged = False
        self._t0 = self._reset_t = time.monotonic()
        self._next_tick = self._t0
        self._closed = False

        if connection is None:
            try:
                connection = open_link(
                    url,
                    baud=baud,
                    source_system=source_system,
                    source_component=source_component,
                    signing_key=signing_key,
                )
            except ConfigError as e:
                raise BackendError(f"backend_kwargs.{e}") from None
        elif signing_key is not None:
            from safeteleop_gym.backends.mavlink_link import signing_secret

            connection.setup_signing(signing_secret(signing_key), sign_outgoing=True)
        self.conn = connection
        self._receiver = threading.Thread(target=self._receive_loop, name="mavlink-rx", daemon=True)
        self._keepalive = threading.Thread(target=self._keepalive_loop, name="mavlink-keepalive", daemon=True)
        self._receiver.start()
        self._keepalive.start()

    # ---- link threads ---------------------------------------------------------------------------

    def _receive_loop(self) -> None:
        while not self._stop.is_set():
            try:
                msgs = receive(self.conn, 0.05, self.counters)
            except Exception as e:  # a closed socket on shutdown
                if self._stop.is_set():
                    return
                log.debug("mavlink receive error: %s", e)
                time.sleep(0.01)
                continue
            now = time.monotonic()
            for msg in msgs:
                try:
                    self._handle(msg, now)
                except Exception:  # never let one odd message kill the receiver
                    log.exception("mavlink: cannot handle %s", msg.get_type())

    def _handle(self, msg: Any, now: float) -> None:
        mtype = msg.get_type()
        with self._lock:
            if not self._guard.accept(msg):
                return
            if mtype == "HEARTBEAT":
                if msg.type == MAV_TYPE_GCS or msg.autopilot == MAV_AUTOPILOT_INVALID:
                    return  # a ground station speaking with the vehicle's ids is no vehicle
                self._on_heartbeat(msg, now)
                return
            self._last_msg = now
            if mtype == "ATTITUDE":
                self._attitude = mf.attitude_ned_to_world(msg.roll, msg.pitch, msg.yaw)
                self._attitude_t = now
            elif mtype == "LOCAL_POSITION_NED":
                self._position = mf.ned_to_world((msg.x, msg.y, msg.z))
                self._velocity = mf.ned_to_world((msg.vx, msg.vy, msg.vz))
                self._local_t = now
            elif mtype == "ALTITUDE":
                h = float(msg.altitude_terrain)
                self._altitude = h if math.isfinite(h) and h > -1000.0 else math.nan
                self._altitude_t = now
            elif mtype == "DISTANCE_SENSOR":
                self._on_distance(msg, now)
            elif mtype == "POSITION_TARGET_LOCAL_NED":
                self._on_feedback(msg, now)
            elif mtype == "EXTENDED_SYS_STATE":
                self._landed_state = int(msg.landed_state)
            elif mtype == "EKF_STATUS_REPORT":
                self._ekf_flags = int(msg.flags)
            elif mtype == "COMMAND_ACK":
                self._acks[int(msg.command)] = int(msg.result)
                self._ack.notify_all()
            elif mtype == "STATUSTEXT":
                text = str(msg.text).rstrip("\x00")
                self.status_texts.append((now, int(msg.severity), text))
                log.info("vehicle: %s", text)

    def _on_heartbeat(self, msg: Any, now: float) -> None:
        """A vehicle HEARTBEAT (caller holds ``_lock``): mode, armed state, unexpected disarm."""
        self.autopilot = int(msg.autopilot)
        self._base_mode = int(msg.base_mode)
        self._custom_mode = int(msg.custom_mode)
        self._last_heartbeat = self._last_msg = now
        armed = bool(self._base_mode & modes.MAV_MODE_FLAG_SAFETY_ARMED)
        if armed:
            return
        if self._expect_armed and not self._disarmed_latched:
            self._disarmed_latched = True
            self._hold = True
            log.warning("the vehicle disarmed in flight without being told to: holding")
        self._expect_armed = False

    def _sonar_index(self, sensor_id: int, orientation: int, quaternion) -> int:
        """The layout sonar a DISTANCE_SENSOR feeds (cached per (id, orientation)), or -1."""
        key = (sensor_id, orientation)
        idx = self._sensor_map.get(key)
        if idx is not None:
            return idx
        if sensor_id in self._sensor_ids:
            idx = self._sensor_ids[sensor_id]
        else:
            try:
                d = mf.orientation_direction(orientation, quaternion)
            except ValueError:
                d = None
            idx = -1 if d is None else mf.match_sonar(d, self.layout.directions)
            if idx >= 0 and idx in self._sensor_map.values():
                # Two sensors facing the same way: the second takes another sonar of that facing.
                taken = set(self._sensor_map.values())
                cands = [
                    i
                    for i in range(self.layout.n)
                    if i not in taken and mf.match_sonar(d, self.layout.directions[[i]]) == 0
                ]
                idx = cands[0] if cands else -1
        if idx < 0:
            if key not in self._unmatched:
                self._unmatched.add(key)
                log.warning(
                    "DISTANCE_SENSOR id %d orientation %d matches no sonar of the layout; ignored",
                    sensor_id,
                    orientation,
                )
            return -1
        self._sensor_map[key] = idx
        return idx

    def _on_distance(self, msg: Any, now: float) -> None:
        quaternion = getattr(msg, "quaternion", None)
        i = self._sonar_index(int(msg.id), int(msg.orientation), quaternion)
        if i < 0:
            return
        quality = int(getattr(msg, "signal_quality", 0))
        r, status = mf.distance_reading(
            msg.current_distance, msg.min_distance, msg.max_distance, quality, self.min_signal_quality
        )
        lo, hi = float(self.layout.min_range[i]), float(self.layout.max_range[i])
        if status == SonarStatus.VALID and r >= hi:
            r, status = hi, SonarStatus.NO_ECHO  # an echo beyond what the layout says this sonar sees
        elif status == SonarStatus.VALID and r < lo:
            r = lo  # closer than the blind zone: as near as the sonar can say
        elif status == SonarStatus.NO_ECHO:
            r = min(r, hi)
        self._sonar_range[i] = r
        self._sonar_status[i] = int(status)
        self._sonar_t[i] = now
        self.signal_quality[i] = quality

    def _on_feedback(self, msg: Any, now: float) -> None:
        """A POSITION_TARGET_LOCAL_NED echo: does it match a recent set-point, on the fields it uses?"""
        self._feedback_ever = True
        used = [not msg.type_mask & bit for bit in (8, 16, 32)] + [not msg.type_mask & 2048]
        if not any(used[:3]):
            return  # not a velocity target: the vehicle is not following our set-points
        fb = np.array([msg.vx, msg.vy, msg.vz, msg.yaw_rate], dtype=np.float64)[used]
        for t, sent in reversed(self._sent):
            if now - t > self.feedback_timeout:
                break
            if np.allclose(fb, np.asarray(sent)[used], atol=0.02, rtol=0.01):
                self._feedback_t = now
                return

    def _keepalive_loop(self) -> None:
        mav = self.conn.mav
        next_t = time.monotonic()
        last_hb = -math.inf
        hb_heard = False  # udpin sends nowhere before the vehicle is heard: greet it at once then
        while not self._stop.is_set():
            now = time.monotonic()
            with self._lock:
                self._update_link(now)
                fresh = now - self._command_t <= self.command_timeout
                hold = self._hold or self._lost_latched or self._disarmed_latched or not fresh
                cmd = np.zeros(4) if hold else self._command
                heard = self._last_heartbeat > -math.inf
                streaming = heard and not self._paused
            ned = mf.command_world_to_ned(cmd)
            try:
                with self._send_lock:
                    if now - last_hb >= 1.0 or heard != hb_heard:
                        mav.heartbeat_send(MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID, 0, 0, 0)
                        last_hb, hb_heard = now, heard
                    if streaming:
                        mav.set_position_target_local_ned_send(
                            int((now - self._t0) * 1000) & 0xFFFFFFFF,
                            self.target_system,
                            self.target_component,
                            mf.MAV_FRAME_LOCAL_NED,
                            mf.VELOCITY_YAW_RATE_TYPE_MASK,
                            0.0,
                            0.0,
                            0.0,
                            ned[0],
                            ned[1],
                            ned[2],
                            0.0,
                            0.0,
                            0.0,
                            0.0,
                            ned[3],
                        )
                        with self._lock:
                            self._sent.append((now, ned))
            except OSError as e:  # the peer's port is gone (ICMP unreachable): the link will time out
                log.debug("mavlink send error: %s", e)
            next_t += self.setpoint_period
            delay = next_t - time.monotonic()
            if delay < -self.setpoint_period:  # fell behind (a stalled machine): do not burst
                next_t = time.monotonic()
                delay = 0.0
            self._stop.wait(max(delay, 0.0))

    def _update_link(self, now: float) -> None:
        """Latch a link loss (caller holds ``_lock``)."""
        if self._lost_latched or self._last_heartbeat == -math.inf:
            return
        if now - self._last_msg > self.link_timeout:
            reason = f"no message from the vehicle for {now - self._last_msg:.2f} s"
        elif now - self._last_heartbeat > self.heartbeat_timeout:
            reason = f"no HEARTBEAT from the vehicle for {now - self._last_heartbeat:.2f} s"
        else:
            return
        self._lost_latched = True
        self._lost_reason = reason
        self._hold = True
        log.warning("MAVLink link lost (%s): holding", reason)

    # ---- status ---------------------------------------------------------------------------------

    def link_status(self) -> LinkStatus:
        """The current :class:`LinkStatus`."""
        now = time.monotonic()
        with self._lock:
            self._update_link(now)
            accepted = self._setpoints_accepted(now)
            reason = self._lost_reason if self._lost_latched else ""
            if not reason and self._disarmed_latched:
                reason = "the vehicle disarmed in flight without being told to"
            if not reason and accepted is False:
                reason = self._rejection_reason(now)
            return LinkStatus(
                self._lost_latched,
                accepted,
                now - self._last_msg,
                now - self._last_heartbeat,
                reason,
                self._disarmed_latched,
            )

    def link_info(self) -> dict[str, Any]:
        """What the environment reports in ``info["link"]`` each step (all plain values).

        ``reason`` (str, empty when all is well), ``armed`` (bool), ``mode`` (the flight mode's
        name, e.g. ``"OFFBOARD"``, ``"GUIDED"``), ``disarmed_in_flight`` (bool),
        ``setpoints_accepted`` (bool or None), ``silent_sensors`` (names of the sonars silent for
        ``sensor_timeout`` while the link lives), ``foreign_systems`` (other system ids heard),
        ``vehicle_warnings`` (the vehicle's newest warning-or-worse STATUSTEXTs since the reset,
        up to five: what it refused and why), and the packets dropped since the reset: ``stale``,
        ``foreign``, ``unsigned``, ``malformed``.
        """
        status = self.link_status()
        now = time.monotonic()
        with self._lock:
            silent = (now - self._sonar_t > self.sensor_timeout) & (now - self._t0 > self.sensor_timeout)
            names = [self.layout.names[i] for i in np.flatnonzero(silent)] if not status.link_lost else []
            c = self.counters
            return {
                "reason": status.reason,
                "armed": bool(self._base_mode & modes.MAV_MODE_FLAG_SAFETY_ARMED),
                "mode": self._mode_name(),
                "disarmed_in_flight": status.disarmed_in_flight,
                "setpoints_accepted": status.setpoints_accepted,
                "silent_sensors": names,
                "foreign_systems": sorted(self._guard.foreign_systems),
                "vehicle_warnings": [
                    text
                    for t, sev, text in self.status_texts
                    if sev <= MAV_SEVERITY_WARNING and t >= self._reset_t
                ][-5:],
                "stale": c.stale,
                "foreign": c.foreign,
                "unsigned": c.unsigned,
                "malformed": c.malformed,
            }

    @property
    def link_lost(self) -> bool:
        """True once the link was lost since the last reset (the environment truncates)."""
        return self.link_status().link_lost

    @property
    def disarmed_in_flight(self) -> bool:
        """True once the vehicle disarmed since the last reset without being told to (truncate)."""
        with self._lock:
            return self._disarmed_latched

    @property
    def setpoints_accepted(self) -> bool | None:
        """Whether the vehicle follows the set-points; None while it has given no feedback."""
        return self.link_status().setpoints_accepted

    @property
    def armed(self) -> bool:
        """The vehicle's HEARTBEAT says it is armed."""
        with self._lock:
            return bool(self._base_mode & modes.MAV_MODE_FLAG_SAFETY_ARMED)

    @property
    def flight_mode(self) -> str:
        """The vehicle's flight mode as its firmware names it (``"OFFBOARD"``, ``"GUIDED"``, ...)."""
        with self._lock:
            return self._mode_name()

    def _mode_name(self) -> str:
        if self.autopilot is None:
            return ""
        return modes.mode_name(self.autopilot, self._custom_mode)

    def _firmware(self) -> Autopilot | None:
        """PX4 or ArduPilot (the autopilots with custom modes), else None."""
        if self.autopilot in (Autopilot.PX4, Autopilot.ARDUPILOT):
            return Autopilot(self.autopilot)
        return None

    def _in_wanted_mode(self) -> bool:
        fw = self._firmware()
        if self._mode_wanted is None or fw is None:
            return True
        return modes.is_mode(fw, self._custom_mode, self._mode_wanted)

    def _setpoints_accepted(self, now: float) -> bool | None:
        if not self._in_wanted_mode():
            return False
        if not self._feedback_ever:
            return None
        ok = now - self._feedback_t <= self.feedback_timeout
        if not ok and not self._rejected_logged:
            self._rejected_logged = True
            log.warning("the vehicle is not following the set-points (%s)", self._rejection_reason(now))
        elif ok:
            self._rejected_logged = False
        return ok

    def _rejection_reason(self, now: float) -> str:
        if not self._in_wanted_mode():
            return f"the vehicle left {self._mode_wanted} mode (now {self._mode_name()})"
        return f"no POSITION_TARGET_LOCAL_NED echoing a set-point for {now - self._feedback_t:.2f} s"

    # ---- VehicleBackend -------------------------------------------------------------------------

    def reset(self, seed: int | None = None) -> SensorFrame:
        """Wait for the vehicle, take over where it is, and return a first frame.

        ``seed`` is accepted for the protocol and ignored (a real vehicle has no seed). With
        ``takeoff_altitude`` a vehicle on the ground is armed and taken off: ArduPilot waits for
        its EKF's position first, is put in GUIDED just before arming (its mode switch may have
        moved it) and climbs by ``MAV_CMD_NAV_TAKEOFF``; PX4 and the generic sitl climb on velocity
        set-points.

        Raises
        ------
        BackendError
            If no vehicle HEARTBEAT and ATTITUDE arrive within ``connect_timeout``, or a requested
            mode change, arming or take-off is refused.
        """
        self._check_open()
        with self._lock:
            self._reset_t = time.monotonic()
            self._hold = True
            self._command = np.zeros(4)
            self._disarmed_latched = False
            self._expect_armed = False
            self.counters.reset()
            self._guard.foreign_systems.clear()
            if self._lost_latched:
                # Start afresh: require the vehicle to be heard again, on its clock as it is now.
                self._lost_latched = False
                self._lost_reason = ""
                self._last_msg = self._last_heartbeat = -math.inf
                self._guard.reset()
        no_vehicle = f"no vehicle on {self.url!r}: no HEARTBEAT from system {self.target_system}"
        self._wait_for(
            lambda now: now - self._last_heartbeat <= self.heartbeat_timeout,
            self.connect_timeout,
            f"{no_vehicle} within {self.connect_timeout:g} s",
        )
        fw = self._firmware()
        if fw is not None and self.request_streams:
            self.request_message_rates()  # ArduPilot streams next to nothing until asked
        self._wait_for(
            lambda now: now - self._attitude_t <= self.link_timeout,
            self.connect_timeout,
            f"{no_vehicle.replace('HEARTBEAT', 'ATTITUDE')} within {self.connect_timeout:g} s",
        )
        with self._lock:  # heard and streaming now, whatever a quiet boot latched meanwhile
            self._lost_latched = False
            self._lost_reason = ""
        if self.offboard and fw is not None:
            # PX4 refuses OFFBOARD unless set-points already stream: the keep-alive has been sending them.
            self.set_mode_offboard()
        if self.takeoff_altitude is not None and not self.armed:
            if fw == Autopilot.ARDUPILOT:
                self.wait_for_position()
                self.set_mode_offboard()
            self.arm(retry_for=30.0 if fw == Autopilot.ARDUPILOT else 0.0)
            self.takeoff(self.takeoff_altitude)
        with self._lock:
            self._hold = False
            self._expect_armed = bool(self._base_mode & modes.MAV_MODE_FLAG_SAFETY_ARMED)
            self._start_clock()
            self._feedback_t = self._t0  # give the vehicle a feedback period to start echoing
        return self._frame(time.monotonic())

    def _wait_for(self, ready, timeout: float, message: str) -> None:
        deadline = time.monotonic() + timeout
        while True:
            now = time.monotonic()
            with self._lock:
                if ready(now):
                    return
            if now > deadline:
                raise BackendError(message)
            time.sleep(0.02)

    def _frame(self, now: float) -> SensorFrame:
        with self._lock:
            self._update_link(now)
            fresh = now - self._sonar_t <= self.sensor_timeout
            rng = np.where(fresh, self._sonar_range, np.nan)
            status = np.where(fresh, self._sonar_status, np.int8(SonarStatus.INVALID)).astype(np.int8)
            attitude = self._attitude if self._attitude is not None else np.full(3, np.nan)
            local_fresh = now - self._local_t <= self.sensor_timeout
            velocity = self._velocity if local_fresh else np.full(3, np.nan)
            altitude = math.nan
            if self.layout.has_altimeter and self.altitude_source != "none":
                alt_fresh = now - self._altitude_t <= self.sensor_timeout
                if self.altitude_source == "altitude" or (self.altitude_source == "auto" and alt_fresh):
                    altitude = self._altitude if alt_fresh else math.nan
                elif local_fresh:
                    altitude = float(self._position[2])
            t = now - self._t0
        return SensorFrame(
            t=t,
            sonar_range=rng,
            sonar_status=status,
            altitude=altitude,
            attitude=attitude,
            velocity=velocity,
            layout=self.layout,
        )

    def ground_truth(self) -> GroundTruth | None:
        """None: a real vehicle's true state is unknown (its estimate is in the frame)."""
        return None

    def local_position(self) -> np.ndarray:
        """The vehicle's own position estimate in the world frame (NWU about its local origin), m."""
        with self._lock:
            return self._position.copy()

    def close(self) -> None:
        """Stream a hold for a moment, stop the threads and close the link. Idempotent."""
        if self._closed:
            return
        self._closed = True
        with self._lock:
            self._hold = True
        time.sleep(min(0.1, 2 * self.setpoint_period))
        self._stop.set()
        for th in (self._keepalive, self._receiver):
            if th.is_alive() and th is not threading.current_thread():
                th.join(timeout=1.0)
        try:
            self.conn.close()
        except Exception:  # closing a dead link is not an error
            pass

    def __del__(self) -> None:  # pragma: no cover - best effort at interpreter exit
        try:
            self.close()
        except Exception:
            pass

    def _check_open(self) -> None:
        if self._closed:
            raise BackendError("the MAVLink backend is closed")

    # ---- vehicle commands -----------------------------------------------------------------------

    def command_long(self, command: int, *params: float, timeout: float = 3.0) -> int:
        """Send COMMAND_LONG to the vehicle and wait for its COMMAND_ACK; returns the MAV_RESULT.

        Raises
        ------
        BackendError
            If no acknowledgement arrives within ``timeout`` s.
        """
        p = [float(x) for x in params] + [0.0] * (7 - len(params))
        with self._lock:
            self._acks.pop(int(command), None)
        with self._send_lock:
            self.conn.mav.command_long_send(self.target_system, self.target_component, int(command), 0, *p)
        deadline = time.monotonic() + timeout
        with self._ack:
            while int(command) not in self._acks:
                left = deadline - time.monotonic()
                if left <= 0:
                    raise BackendError(f"no COMMAND_ACK for command {command} within {timeout:g} s")
                self._ack.wait(left)
            return self._acks[int(command)]

    def _require(self, result: int, what: str) -> None:
        if result != MAV_RESULT_ACCEPTED:
            hint = self._last_warning()
            raise BackendError(
                f"the vehicle refused to {what} (MAV_RESULT {result})" + (f": {hint}" if hint else "")
            )

    def _last_warning(self, within: float = 2.0) -> str:
        """The vehicle's newest warning-or-worse STATUSTEXT of the last ``within`` s (why it refused)."""
        now = time.monotonic()
        for t, severity, text in reversed(self.status_texts):
            if now - t > within:
                break
            if severity <= MAV_SEVERITY_WARNING:
                return text
        return ""

    def request_message_rates(self, rates: dict[str, tuple[int, float]] | None = None) -> None:
        """Ask the vehicle to stream each message of ``rates`` (default :data:`STREAMS_HZ`).

        Sent without waiting for the acknowledgements: a vehicle that refuses, or streams the
        message anyway, costs the reset nothing.
        """
        with self._send_lock:
            for msg_id, hz in (rates or STREAMS_HZ).values():
                self.conn.mav.command_long_send(
                    self.target_system,
                    self.target_component,
                    MAV_CMD_SET_MESSAGE_INTERVAL,
                    0,
                    msg_id,
                    1e6 / hz,
                    0,
                    0,
                    0,
                    0,
                    0,
                )

    def set_mode(self, name: str) -> None:
        """Ask PX4 or ArduPilot for flight mode ``name`` (as the firmware names it: ``"LAND"``...).

        Raises
        ------
        BackendError
            If the vehicle refuses, or it is a generic autopilot without custom modes.
        ValueError
            If the firmware has no mode of that name.
        """
        fw = self._firmware()
        if fw is None:
            raise BackendError(f"the vehicle (MAV_AUTOPILOT {self.autopilot}) has no custom flight modes")
        offboard = name == modes.OFFBOARD_MODE[fw]
        if offboard:  # PX4 takes OFFBOARD only while set-points stream: let a few go out first
            self._wait_for(lambda now: len(self._sent) >= 5, 2.0, "no set-point could be streamed")
        res = self.command_long(MAV_CMD_DO_SET_MODE, *modes.set_mode_params(fw, name))
        self._require(res, f"enter {name} mode")
        self._wait_for(
            lambda now: modes.is_mode(fw, self._custom_mode, name),
            self.heartbeat_timeout,
            f"the vehicle acknowledged {name} mode but its HEARTBEAT still shows {self.flight_mode}",
        )
        with self._lock:
            self._mode_wanted = name if offboard else None

    def set_mode_offboard(self) -> None:
        """PX4: OFFBOARD; ArduPilot: GUIDED (the modes that follow velocity set-points)."""
        fw = self._firmware()
        if fw is not None:
            self.set_mode(modes.OFFBOARD_MODE[fw])

    def wait_for_position(self) -> None:
        """Wait until the vehicle has a position estimate it will arm on.

        ArduPilot: its EKF reports an absolute horizontal position (``EKF_STATUS_REPORT``) where it
        sends the report, and ``LOCAL_POSITION_NED`` streams. Others: ``LOCAL_POSITION_NED`` streams.
        """

        def ready(now: float) -> bool:
            ekf_ok = self._ekf_flags is None or bool(self._ekf_flags & EKF_POS_HORIZ_ABS)
            return ekf_ok and now - self._local_t <= self.link_timeout

        self._wait_for(
            ready, self.position_timeout, f"no position estimate within {self.position_timeout:g} s"
        )

    def arm(self, timeout: float = 5.0, retry_for: float = 0.0) -> None:
        """Arm the motors and wait until the HEARTBEAT says so.

        ``retry_for``: seconds to keep asking while the vehicle refuses (its pre-arm checks may
        pass a little after its position estimate does).
        """
        deadline = time.monotonic() + retry_for
        while True:
            res = self.command_long(MAV_CMD_COMPONENT_ARM_DISARM, 1)
            if res == MAV_RESULT_ACCEPTED or time.monotonic() > deadline:
                break
            time.sleep(1.0)
        self._require(res, "arm")
        t_end = time.monotonic() + timeout
        while not self.armed:
            if time.monotonic() > t_end:
                raise BackendError(f"the vehicle acknowledged arming but is not armed after {timeout:g} s")
            time.sleep(0.05)

    def disarm(self) -> None:
        """Disarm the motors (only on the ground: autopilots refuse it in the air)."""
        with self._lock:
            self._expect_armed = False
        self._require(self.command_long(MAV_CMD_COMPONENT_ARM_DISARM, 0), "disarm")

    def takeoff(self, altitude: float, climb_rate: float = 0.5, timeout: float = 30.0) -> None:
        """Climb to ``altitude`` m above the local origin, then hold.

        ArduPilot takes off only by ``MAV_CMD_NAV_TAKEOFF`` (relative altitude, in GUIDED); PX4 in
        OFFBOARD and the generic sitl climb on an upward velocity set-point, which is streamed
        until the height is reached.
        """
        by_command = self._firmware() == Autopilot.ARDUPILOT
        with self._lock:
            self._paused = by_command  # a velocity set-point would cancel ArduPilot's take-off
        if by_command:  # param7 is relative to where it stands: ask for the height above the origin
            z0 = float(self.local_position()[2])
            climb = altitude - z0 if math.isfinite(z0) else altitude
            res = self.command_long(MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, climb)
            self._require(res, "take off")
        deadline = time.monotonic() + timeout
        with self._lock:
            self._hold = False
            self._expect_armed = True
        try:
            while True:
                z = self.local_position()[2]
                if np.isfinite(z) and z >= altitude - 0.1:
                    return
                if time.monotonic() > deadline:
                    raise BackendError(
                        f"take-off to {altitude:g} m not reached within {timeout:g} s (at {z:.2f} m)"
                    )
                if self.link_lost:
                    raise BackendError("link lost during take-off")
                if self.disarmed_in_flight:
                    raise BackendError("the vehicle disarmed during take-off")
                if not by_command:
                    self.send_command(np.array([0.0, 0.0, climb_rate, 0.0]))
                time.sleep(0.05)
        finally:
            self.send_command(np.zeros(4))
            with self._lock:
                self._hold = True
                self._paused = False

    def hold(self, autopilot_mode: bool = False) -> None:
        """Stream a zero set-point (hover in place); with ``autopilot_mode`` also ask the autopilot's
        own hold (PX4 AUTO.LOITER, ArduPilot BRAKE), which survives the end of streaming."""
        with self._lock:
            self._hold = True
            self._command = np.zeros(4)
        fw = self._firmware()
        if autopilot_mode and fw is not None:
            self.set_mode(modes.HOLD_MODE[fw])

    def land(self) -> None:
        """Land where the vehicle is (``MAV_CMD_NAV_LAND``; the autopilot disarms on touchdown)."""
        with self._lock:
            self._hold = True
            self._mode_wanted = None
            self._expect_armed = False
        self._require(
            self.command_long(MAV_CMD_NAV_LAND, 0, 0, 0, math.nan, math.nan, math.nan, math.nan), "land"
        )


register_backend("mavlink", MavlinkBackend, "a MAVLink autopilot (PX4, ArduPilot) or safeteleop sitl")
