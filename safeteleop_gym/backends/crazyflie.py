"""A Bitcraze Crazyflie 2.x with the Multi-ranger and Flow v2 decks, over cflib.

Readings come from two cflib log blocks at ``log_period_ms`` (default 50 ms, 20 Hz):

- ``range.front/back/left/right/up`` (Multi-ranger, VL53L1x, mm) and ``range.zrange`` (Flow deck's
  down ranger, mm), plus ``stateEstimate.z``;
- ``stabilizer.roll/pitch/yaw`` (deg) and ``stateEstimate.vx/vy/vz`` (m/s).

Conversions (pure functions below, tested):

- Ranges as cflib's own ``Multiranger`` reads them: ``mm / 1000`` m, and ``None`` from 8000 mm
  up, where the firmware merges "no target" and "error". ``None`` reads ``NO_ECHO`` by default
  (the only way the shield can ever learn free space from this deck); ``none_status="invalid"``
  makes it ``INVALID`` for a more conservative flight. A reading at or beyond the layout's
  ``max_range`` (4 m) is ``NO_ECHO``; one below its ``min_range`` is ``INVALID``; a ranger silent
  for ``sensor_timeout`` (0.5 s) is ``INVALID``. Each layout sonar takes the ranger whose axis is
  nearest its boresight.
- The Crazyflie's world frame (its estimator's: x forward at power-on, y left, z up) is the
  project's world frame; its body frame is FLU. Its attitude logs use the legacy sign of pitch
  (positive nose-up), so ``pitch = -radians(stabilizer.pitch)``; roll and yaw are right-handed.
- ``altitude`` is the down range tilt-compensated: ``zrange * cos(roll) * cos(pitch)``.

Commands: a world-frame ``(vx, vy, vz, yaw_rate)`` is flown as cflib's hover set-point, which is
what ``MotionCommander.start_linear_motion`` sends: body FLU ``vx, vy`` (the world velocity turned by
``-yaw``), yaw rate in deg/s (counter-clockwise positive, as cflib >= 0.1.23 sends it to current
firmware) and an absolute height that integrates ``vz`` (clamped to ``[min_height, max_height]``).

The firmware's set-point watchdogs
----------------------------------
The Crazyflie levels itself 0.5 s after its last set-point and cuts its motors after 2 s. A
keep-alive thread therefore resends the newest set-point every ``keepalive_period`` (0.1 s) for as
long as the link lives, whatever the environment's pace; a command older than ``command_timeout``
(0.5 s: the program stopped stepping) becomes a hover at the current height. No log packet for
``link_timeout`` (0.5 s), or cflib's ``connection_lost``, is link loss: :attr:`link_lost` turns
True (the environment truncates) and the keep-alive sends hovers in case the radio comes back.
Beyond that, the firmware's own watchdog acts: a Crazyflie whose link is gone falls after 2 s.

With ``takeoff_height=None`` the backend never sends a set-point: a motors-off mode for carrying
the vehicle by hand and recording, as the paper's real-world data were recorded (Sec. IV).
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from safeteleop_gym.backends.base import GroundTruth
from safeteleop_gym.backends.mavlink import resolve_layout
from safeteleop_gym.backends.registry import register_backend
from safeteleop_gym.backends.streamed_setpoint import StreamedSetpoint
from safeteleop_gym.errors import BackendError, ConfigError, DependencyNotInstalled
from safeteleop_gym.sensor_frame import SensorFrame, SensorLayout, SonarStatus

log = logging.getLogger(__name__)

NONE_MM = 8000
"""cflib's Multiranger returns None at this many millimetres or more."""

# Multi-ranger axes in the body frame (FLU) and the log variable of each.
RANGERS: dict[str, tuple[str, tuple[float, float, float]]] = {
    "front": ("range.front", (1.0, 0.0, 0.0)),
    "back": ("range.back", (-1.0, 0.0, 0.0)),
    "left": ("range.left", (0.0, 1.0, 0.0)),
    "right": ("range.right", (0.0, -1.0, 0.0)),
    "up": ("range.up", (0.0, 0.0, 1.0)),
    "down": ("range.zrange", (0.0, 0.0, -1.0)),
}
RANGE_BLOCK = [(v, "uint16_t") for v, _ in RANGERS.values()] + [("stateEstimate.z", "float")]
STATE_BLOCK = [
    ("stabilizer.roll", "float"),
    ("stabilizer.pitch", "float"),
    ("stabilizer.yaw", "float"),
    ("stateEstimate.vx", "float"),
    ("stateEstimate.vy", "float"),
    ("stateEstimate.vz", "float"),
]


def import_cflib():
    """The ``cflib`` package, or :class:`DependencyNotInstalled` with the install hint."""
    try:
        import cflib
        import cflib.crtp  # noqa: F401
        from cflib.crazyflie import Crazyflie  # noqa: F401
        from cflib.crazyflie.log import LogConfig  # noqa: F401
        from cflib.crazyflie.syncCrazyflie import SyncCrazyflie  # noqa: F401
    except ImportError as e:
        raise DependencyNotInstalled(
            "the Crazyflie backend needs cflib: pip install 'safeteleop-gym[crazyflie]'"
        ) from e
    return cflib


# ---- pure conversions ---------------------------------------------------------------------------


def range_from_mm(mm: float) -> float | None:
    """A Multi-ranger log value (mm) in metres, or None from 8000 mm up (cflib's ``Multiranger``)."""
    return None if mm >= NONE_MM else mm / 1000.0


def ranger_reading(
    r: float | None, min_range: float, max_range: float, none_status: SonarStatus = SonarStatus.NO_ECHO
) -> tuple[float, SonarStatus]:
    """``(range_m, status)`` of one ranger reading (``r`` in metres or None); see the module docstring."""
    if r is None:
        if none_status == SonarStatus.NO_ECHO:
            return float(max_range), SonarStatus.NO_ECHO
        return math.nan, SonarStatus.INVALID
    if r >= max_range:
        return float(max_range), SonarStatus.NO_ECHO
    if r < min_range:
        return math.nan, SonarStatus.INVALID
    return float(r), SonarStatus.VALID


def attitude_from_log(roll_deg: float, pitch_deg: float, yaw_deg: float) -> np.ndarray:
    """``stabilizer.roll/pitch/yaw`` (deg, legacy pitch sign) as the world frame's (roll, pitch, yaw) rad."""
    return np.array([math.radians(roll_deg), -math.radians(pitch_deg), math.radians(yaw_deg)])


def world_to_body(vx: float, vy: float, yaw: float) -> tuple[float, float]:
    """A horizontal world-frame velocity in the body frame of a vehicle at ``yaw`` (turn by ``-yaw``)."""
    c, s = math.cos(yaw), math.sin(yaw)
    return c * vx + s * vy, -s * vx + c * vy


def hover_setpoint(command, yaw: float, z: float) -> tuple[float, float, float, float]:
    """cflib's ``send_hover_setpoint(vx, vy, yawrate, zdistance)`` arguments for a world command.

    ``command`` is ``(vx, vy, vz, yaw_rate)`` (world frame, m/s, rad/s); ``z`` the height to hold
    (m, already integrated from ``vz`` by the caller). Returns body ``vx, vy`` m/s, yaw rate deg/s
    (counter-clockwise positive) and ``z``.
    """
    bx, by = world_to_body(float(command[0]), float(command[1]), yaw)
    return bx, by, math.degrees(float(command[3])), float(z)


def assign_rangers(layout: SensorLayout, max_angle_deg: float = 30.0) -> list[str | None]:
    """For each layout sonar, the Multi-ranger/Flow ranger (key of :data:`RANGERS`) along its boresight."""
    names = list(RANGERS)
    axes = np.array([RANGERS[n][1] for n in names])
    out: list[str | None] = []
    cos_max = math.cos(math.radians(max_angle_deg))
    for d in layout.directions:
        cosines = axes @ d
        best = int(np.argmax(cosines))
        out.append(names[best] if cosines[best] >= cos_max else None)
    return out


def cflib_subscribe(cf: Any, name: str, variables, period_ms: int, callback: Callable) -> Any:
    """Start a cflib log block of ``variables`` calling ``callback(timestamp, data, logconf)``."""
    import_cflib()
    from cflib.crazyflie.log import LogConfig

    lc = LogConfig(name=name, period_in_ms=period_ms)
    for var, typ in variables:
        lc.add_variable(var, typ)
    cf.log.add_config(lc)
    lc.data_received_cb.add_callback(callback)
    lc.start()
    return lc


# ---- the backend --------------------------------------------------------------------------------


class CrazyflieBackend(StreamedSetpoint):
    """Fly a Crazyflie with Multi-ranger and Flow decks through the environment.

    Parameters
    ----------
    uri : str
        The radio address, e.g. ``radio://0/80/2M/E7E7E7E7E7``.
    layout, sensors
        The sonar geometry (default: the ``multiranger`` preset's).
    dt : float
        Control period, s.
    takeoff_height : float or None
        Height (m) to take off to on reset; None: never fly (motors-off recording).
    keepalive_period, command_timeout, link_timeout, sensor_timeout : float
        Seconds; see the module docstring.
    none_status : {"no_echo", "invalid"}
        What a ranger's None (>= 8 m) means.
    min_height, max_height : float
        Limits of the height set-point, m.
    climb_rate : float
        Take-off and landing speed, m/s.
    estimator_settle : float
        Seconds to wait after resetting the Kalman estimator before take-off (cflib's
        MotionCommander waits 2 s); 0 skips the reset.
    land_on_close : bool
        ``close`` lands a flying vehicle first.
    cf : optional
        A connected cflib ``Crazyflie`` (or an object with the same ``commander``, ``param`` and
        ``log``) to use instead of connecting to ``uri``.
    subscribe : callable, optional
        ``subscribe(cf, name, variables, period_ms, callback)`` starting a log block; default
        :func:`cflib_subscribe`.
    """

    def __init__(
        self,
        uri: str = "radio://0/80/2M/E7E7E7E7E7",
        *,
        layout: SensorLayout | None = None,
        sensors: Any = "multiranger",
        dt: float = 0.05,
        takeoff_height: float | None = 0.5,
        keepalive_period: float = 0.1,
        command_timeout: float = 0.5,
        link_timeout: float = 0.5,
        sensor_timeout: float = 0.5,
        none_status: str = "no_echo",
        min_height: float = 0.1,
        max_height: float = 2.5,
        climb_rate: float = 0.3,
        estimator_settle: float = 2.0,
        log_period_ms: int = 50,
        land_on_close: bool = True,
        connect_timeout: float = 5.0,
        cf: Any = None,
        subscribe: Callable | None = None,
        world: Any = None,
        max_speed: float | None = None,
        render_mode: str | None = None,
    ) -> None:
        self.layout = resolve_layout(layout, sensors)
        positives = {
            "dt": dt,
            "keepalive_period": keepalive_period,
            "command_timeout": command_timeout,
            "link_timeout": link_timeout,
            "sensor_timeout": sensor_timeout,
            "climb_rate": climb_rate,
            "connect_timeout": connect_timeout,
        }
        for name, v in positives.items():
            if not (math.isfinite(float(v)) and float(v) > 0):
                raise ConfigError(f"backend_kwargs.{name}: must be positive, got {v!r}")
        if keepalive_period >= 0.5:
            raise ConfigError(
                "backend_kwargs.keepalive_period: must be under 0.5 s, the firmware's level-out watchdog"
            )
        if none_status not in ("no_echo", "invalid"):
            raise ConfigError(
                f"backend_kwargs.none_status: must be 'no_echo' or 'invalid', got {none_status!r}"
            )
        if not 0 < min_height < max_height:
            raise ConfigError("backend_kwargs.min_height: must be positive and below max_height")
        if takeoff_height is not None and not min_height <= takeoff_height <= max_height:
            raise ConfigError(f"backend_kwargs.takeoff_height: must lie in [{min_height}, {max_height}] m")
        self.dt = float(dt)
        self.takeoff_height = takeoff_height
        self.keepalive_period = float(keepalive_period)
        self.command_timeout = float(command_timeout)
        self.link_timeout = float(link_timeout)
        self.sensor_timeout = float(sensor_timeout)
        self.none_status = SonarStatus.NO_ECHO if none_status == "no_echo" else SonarStatus.INVALID
        self.min_height, self.max_height = float(min_height), float(max_height)
        self.climb_rate = float(climb_rate)
        self.estimator_settle = float(estimator_settle)
        self.land_on_close = land_on_close
        self.connect_timeout = float(connect_timeout)
        self.rangers = assign_rangers(self.layout)
        self.uri = uri

        self._lock = threading.Lock()
        self._stop = threading.Event()
        n = self.layout.n
        self._ranges_mm: dict[str, float] = {}
        self._ranges_t = -math.inf
        self._z_est = math.nan
        self._attitude = np.full(3, np.nan)
        self._velocity = np.full(3, np.nan)
        self._state_t = -math.inf
        self._last_packet = -math.inf
        self._lost = False
        self._lost_reason = ""
        self._connection_lost = False
        self._command = np.zeros(4)
        self._command_t = -math.inf
        self._z_target = 0.0
        self._flying = False
        self._last_send = -math.inf
        self.setpoints_sent = 0
        self._t0 = time.monotonic()
        self._next_tick = self._t0
        self._nan_n = np.full(n, np.nan)
        self._closed = False
        self._scf = None
        self._log_configs: list[Any] = []

        if cf is None:
            cf = self._connect(uri)
        self.cf = cf
        lost = getattr(cf, "connection_lost", None)
        if lost is not None and hasattr(lost, "add_callback"):
            lost.add_callback(self._on_connection_lost)
        sub = subscribe or cflib_subscribe
        period = int(log_period_ms)
        self._log_configs.append(sub(cf, "safeteleop-ranges", RANGE_BLOCK, period, self._on_ranges))
        self._log_configs.append(sub(cf, "safeteleop-state", STATE_BLOCK, period, self._on_state))
        self._keepalive = threading.Thread(
            target=self._keepalive_loop, name="crazyflie-keepalive", daemon=True
        )
        self._keepalive.start()

    def _connect(self, uri: str) -> Any:
        import_cflib()
        import cflib.crtp
        from cflib.crazyflie import Crazyflie
        from cflib.crazyflie.syncCrazyflie import SyncCrazyflie

        cflib.crtp.init_drivers()
        scf = SyncCrazyflie(uri, cf=Crazyflie(rw_cache="./cache"))
        try:
            scf.open_link()
        except Exception as e:
            raise BackendError(f"backend_kwargs.uri: cannot connect to a Crazyflie at {uri!r} ({e})") from e
        self._scf = scf
        cf = scf.cf
        for deck in ("bcMultiranger", "bcFlow2"):
            try:
                present = str(cf.param.get_value(f"deck.{deck}")) == "1"
            except Exception:  # older firmware without the deck parameter
                present = True
            if not present:
                scf.close_link()
                raise BackendError(f"the Crazyflie at {uri!r} has no {deck[2:]} deck attached")
        return cf

    # ---- log callbacks (cflib's thread) ---------------------------------------------------------

    def _on_ranges(self, timestamp: int, data: Mapping[str, float], logconf: Any = None) -> None:
        now = time.monotonic()
        with self._lock:
            for key, (var, _) in RANGERS.items():
                if var in data:
                    self._ranges_mm[key] = float(data[var])
            self._z_est = float(data.get("stateEstimate.z", math.nan))
            self._ranges_t = self._last_packet = now

    def _on_state(self, timestamp: int, data: Mapping[str, float], logconf: Any = None) -> None:
        now = time.monotonic()
        with self._lock:
            self._attitude = attitude_from_log(
                data["stabilizer.roll"], data["stabilizer.pitch"], data["stabilizer.yaw"]
            )
            self._velocity = np.array(
                [data["stateEstimate.vx"], data["stateEstimate.vy"], data["stateEstimate.vz"]],
                dtype=np.float64,
            )
            self._state_t = self._last_packet = now

    def _on_connection_lost(self, *args: Any) -> None:
        with self._lock:
            self._connection_lost = True
            self._latch_lost("cflib reported the connection lost")

    def _latch_lost(self, reason: str) -> None:
        if not self._lost:
            self._lost = True
            self._lost_reason = reason
            log.warning("Crazyflie link lost (%s)", reason)

    # ---- keep-alive -----------------------------------------------------------------------------

    def _keepalive_loop(self) -> None:
        last = time.monotonic()
        while not self._stop.wait(self.keepalive_period):
            now = time.monotonic()
            h = now - last
            last = now
            with self._lock:
                if now - self._last_packet > self.link_timeout and self._last_packet > -math.inf:
                    self._latch_lost(f"no log packet for {now - self._last_packet:.2f} s")
                if not self._flying:
                    continue
                fresh = now - self._command_t <= self.command_timeout and not self._lost
                cmd = self._command if fresh else np.zeros(4)
                z = self._z_target + float(cmd[2]) * h  # the hover set-point holds a height: integrate vz
                self._z_target = min(max(z, self.min_height), self.max_height)
                yaw = float(self._attitude[2]) if np.isfinite(self._attitude[2]) else 0.0
                sp = hover_setpoint(cmd, yaw, self._z_target)
            self._send_hover(sp)

    def _send_hover(self, sp: tuple[float, float, float, float]) -> None:
        try:
            self.cf.commander.send_hover_setpoint(*sp)
        except Exception as e:  # a dead radio: the link-loss logic reports it
            log.debug("crazyflie send error: %s", e)
            return
        with self._lock:
            self._last_send = time.monotonic()
            self.setpoints_sent += 1

    # ---- status ---------------------------------------------------------------------------------

    @property
    def link_lost(self) -> bool:
        """True once the link was lost since the last reset (the environment truncates)."""
        now = time.monotonic()
        with self._lock:
            if now - self._last_packet > self.link_timeout and self._last_packet > -math.inf:
                self._latch_lost(f"no log packet for {now - self._last_packet:.2f} s")
            return self._lost

    @property
    def link_lost_reason(self) -> str:
        """Why the link is considered lost (empty while it lives)."""
        with self._lock:
            return self._lost_reason

    @property
    def flying(self) -> bool:
        """Set-points are being streamed (between take-off and landing)."""
        with self._lock:
            return self._flying

    # ---- VehicleBackend -------------------------------------------------------------------------

    def reset(self, seed: int | None = None) -> SensorFrame:
        """Wait for telemetry, take off if asked and not flying, and return a first frame.

        Raises
        ------
        BackendError
            If the link is gone or no log packet arrives within ``connect_timeout``.
        """
        self._check_open()
        with self._lock:
            if self._connection_lost:
                raise BackendError(f"the Crazyflie link to {self.uri!r} is gone; make a new backend")
            self._lost = False
            self._lost_reason = ""
            self._command = np.zeros(4)
        deadline = time.monotonic() + self.connect_timeout
        while True:
            now = time.monotonic()
            with self._lock:
                ok = now - self._ranges_t <= self.link_timeout and now - self._state_t <= self.link_timeout
            if ok:
                break
            if now > deadline:
                raise BackendError(f"no telemetry from the Crazyflie within {self.connect_timeout:g} s")
            time.sleep(0.01)
        if self.takeoff_height is not None and not self.flying:
            self.take_off(self.takeoff_height)
        with self._lock:
            self._start_clock()
        return self._frame(time.monotonic())

    def _frame(self, now: float) -> SensorFrame:
        layout = self.layout
        n = layout.n
        rng = np.full(n, np.nan)
        status = np.full(n, int(SonarStatus.INVALID), dtype=np.int8)
        with self._lock:
            fresh = now - self._ranges_t <= self.sensor_timeout
            if fresh:
                for i, key in enumerate(self.rangers):
                    if key is None or key not in self._ranges_mm:
                        continue
                    r, s = ranger_reading(
                        range_from_mm(self._ranges_mm[key]),
                        float(layout.min_range[i]),
                        float(layout.max_range[i]),
                        self.none_status,
                    )
                    rng[i], status[i] = r, int(s)
            state_fresh = now - self._state_t <= self.sensor_timeout
            attitude = self._attitude.copy()
            velocity = self._velocity.copy() if state_fresh else np.full(3, np.nan)
            altitude = math.nan
            if layout.has_altimeter and fresh and "down" in self._ranges_mm:
                down = range_from_mm(self._ranges_mm["down"])
                if down is not None and np.all(np.isfinite(attitude[:2])):
                    altitude = down * math.cos(attitude[0]) * math.cos(attitude[1])
            t = now - self._t0
        return SensorFrame(
            t=t,
            sonar_range=rng,
            sonar_status=status,
            altitude=altitude,
            attitude=attitude,
            velocity=velocity,
            layout=layout,
        )

    def ground_truth(self) -> GroundTruth | None:
        """None: the true state of a real vehicle is unknown."""
        return None

    def close(self) -> None:
        """Land (if flying and ``land_on_close``), stop streaming and logging, close the link."""
        if self._closed:
            return
        try:
            if self.flying and self.land_on_close and not self.link_lost:
                self.land()
        finally:
            self._closed = True
            with self._lock:
                self._flying = False
            self._stop.set()
            if self._keepalive.is_alive():
                self._keepalive.join(timeout=1.0)
            for lc in self._log_configs:
                try:
                    lc.delete()
                except Exception:
                    pass
            if self._scf is not None:
                self._scf.close_link()

    def _check_open(self) -> None:
        if self._closed:
            raise BackendError("the Crazyflie backend is closed")

    # ---- flight ---------------------------------------------------------------------------------

    def take_off(self, height: float) -> None:
        """Arm, reset the estimator and climb to ``height`` m at ``climb_rate``, then hover."""
        self._check_open()
        cf = self.cf
        if self.estimator_settle > 0:
            cf.param.set_value("kalman.resetEstimation", "1")
            time.sleep(0.1)
            cf.param.set_value("kalman.resetEstimation", "0")
            time.sleep(self.estimator_settle)
        arm = getattr(getattr(cf, "supervisor", None), "send_arming_request", None)
        if arm is None:
            arm = getattr(getattr(cf, "platform", None), "send_arming_request", None)
        if arm is not None:
            arm(True)
        with self._lock:
            self._z_target = self.min_height
            self._flying = True
            self._command = np.array([0.0, 0.0, self.climb_rate, 0.0])
            self._command_t = time.monotonic()
        self._ramp_to(height)

    def _ramp_to(self, height: float) -> None:
        deadline = time.monotonic() + abs(height - self._z_target) / self.climb_rate + 5.0
        while True:
            with self._lock:
                z = self._z_target
                rate = self.climb_rate if z < height else -self.climb_rate
                done = abs(z - height) <= self.climb_rate * self.keepalive_period
                self._command = np.array([0.0, 0.0, 0.0 if done else rate, 0.0])
                self._command_t = time.monotonic()
                if done:
                    self._z_target = min(max(height, self.min_height), self.max_height)
            if done:
                return
            if self.link_lost or time.monotonic() > deadline:
                raise BackendError(f"height {height:g} m not reached (link lost or too slow)")
            time.sleep(min(0.02, self.keepalive_period / 2))

    def land(self) -> None:
        """Descend to ``min_height``, stop the motors and hand over to the high-level commander."""
        if not self.flying:
            return
        try:
            self._ramp_to(self.min_height)
        finally:
            with self._lock:
                self._flying = False
            self.cf.commander.send_stop_setpoint()
            # As cflib's MotionCommander does: lowest priority for the low-level set-points, so the
            # firmware's watchdog does not fire once streaming stops.
            self.cf.commander.send_notify_setpoint_stop()


register_backend("crazyflie", CrazyflieBackend, "a Crazyflie with the Multi-ranger deck, through cflib")
