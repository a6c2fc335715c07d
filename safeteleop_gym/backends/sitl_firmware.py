"""What ``safeteleop sitl`` does as an autopilot: the flight logic of PX4, ArduPilot Copter or a
generic vehicle, without the link (:mod:`~safeteleop_gym.backends.sitl` carries the messages).

A :class:`Firmware` holds the armed state and the flight mode, answers the commands a ground
station sends (``COMPONENT_ARM_DISARM``, ``NAV_TAKEOFF``, ``NAV_LAND``, ``DO_SET_MODE``) with the
``MAV_RESULT`` the real firmware gives, and turns the mode and the newest set-point into the
velocity command the simulated vehicle flies each period.

============  ================================  ==============================  ============
behaviour     PX4 mode                          ArduCopter mode                 generic
============  ================================  ==============================  ============
follow        OFFBOARD                          GUIDED                          (always)
hold          LOITER (AUTO.LOITER, "Hold")      LOITER, BRAKE, GUIDED w/o s.p.
take-off      TAKEOFF (AUTO.TAKEOFF) -> LOITER  GUIDED + NAV_TAKEOFF            NAV_TAKEOFF
land          LAND (AUTO.LAND), NAV_LAND        LAND, NAV_LAND                  NAV_LAND
============  ================================  ==============================  ============

As the firmware does: PX4 enters OFFBOARD only while set-points stream and falls back to LOITER
``COM_OF_LOSS_T`` after they stop; ArduPilot stays in GUIDED and stops ``GUID_TIMEOUT`` after the
last one; both take off only armed and on the ground, disarm themselves after landing, and refuse a
disarm in the air unless ``param2`` is the force code 21196 (PX4 ``DENIED``, ArduPilot ``FAILED``);
an ``ARM_DISARM`` whose ``param1`` is not 0 or 1 (NaN included) is ``UNSUPPORTED``. A mode the
firmware has but this simulator does not fly is refused as the firmware refuses a mode it cannot
enter (PX4 ``TEMPORARILY_REJECTED``, ArduPilot ``FAILED``). ArduPilot boots in STABILIZE (its mode
switch's position), which is a pilot's mode: here only on the ground.

Set-points (``SET_POSITION_TARGET_LOCAL_NED``) are velocities or positions in ``LOCAL_NED``
(``LOCAL_OFFSET_NED`` alike) or velocities in ``BODY_NED`` (forward, right, down), with a yaw angle
or a yaw rate; :func:`parse_setpoint` refuses a non-finite value in any field the type mask uses.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from safeteleop_gym.backends import mavlink_frames as mf
from safeteleop_gym.backends import mavlink_modes as modes
from safeteleop_gym.backends.mavlink_modes import Autopilot

MAV_RESULT_ACCEPTED = 0
MAV_RESULT_TEMPORARILY_REJECTED = 1
MAV_RESULT_DENIED = 2
MAV_RESULT_UNSUPPORTED = 3
MAV_RESULT_FAILED = 4
MAV_CMD_NAV_LAND = 21
MAV_CMD_NAV_TAKEOFF = 22
MAV_CMD_DO_SET_MODE = 176
MAV_CMD_COMPONENT_ARM_DISARM = 400
FORCE_DISARM = 21196
MAV_LANDED_STATE_ON_GROUND = 1
MAV_LANDED_STATE_IN_AIR = 2
MAV_LANDED_STATE_TAKEOFF = 3
MAV_LANDED_STATE_LANDING = 4
MAV_STATE_STANDBY = 3
MAV_STATE_ACTIVE = 4
MAV_FRAME_LOCAL_OFFSET_NED = 7
MAV_FRAME_BODY_NED = 8
MAV_FRAME_BODY_OFFSET_NED = 9

# SET_POSITION_TARGET type-mask bits (set = ignore).
_POS_BITS = (1, 2, 4)
_VEL_BITS = (8, 16, 32)
_YAW_IGNORE = 1024
_YAW_RATE_IGNORE = 2048

POSITION_GAIN = 1.0
"""Position set-points and holds: commanded velocity per metre of error, 1/s."""
YAW_GAIN = 1.5
"""Yaw set-points: commanded yaw rate per radian of error, 1/s."""
CLIMB_RATE = 1.0
"""Take-off climb rate, m/s."""
DROP_RATE = 3.0
"""A disarmed vehicle in the air falls; the simulator flies that as this descent rate, m/s."""
LANDED_GAP = 0.05
"""Hull-to-floor gap (m) below which the vehicle is on the ground (with little vertical speed)."""
DISARM_AFTER_LANDING = 1.0
"""Seconds on the ground after a landing before the firmware disarms itself."""


@dataclass(frozen=True)
class Param:
    """One parameter of the minimal parameter protocol: its name on the firmware, its value in the
    firmware's unit, the factor to SI, and the behaviour it drives."""

    name: str
    default: float
    role: str
    scale: float = 1.0
    read_only: bool = False


PARAMS: dict[Autopilot, tuple[Param, ...]] = {
    Autopilot.PX4: (
        Param("COM_OF_LOSS_T", 1.0, "setpoint_timeout"),
        Param("MIS_TAKEOFF_ALT", 2.5, "takeoff_altitude"),
        Param("MPC_LAND_SPEED", 0.7, "land_speed"),
        Param("MPC_XY_VEL_MAX", 12.0, "max_speed"),
        Param("MAV_SYS_ID", 1.0, "system_id", read_only=True),
    ),
    Autopilot.ARDUPILOT: (
        Param("GUID_TIMEOUT", 3.0, "setpoint_timeout"),
        Param("PILOT_TKOFF_ALT", 250.0, "takeoff_altitude", 0.01),
        Param("LAND_SPEED", 50.0, "land_speed", 0.01),
        Param("WPNAV_SPEED", 1000.0, "max_speed", 0.01),
        Param("SYSID_THISMAV", 1.0, "system_id", read_only=True),
    ),
    Autopilot.GENERIC: (
        Param("SITL_SP_TIMEOUT", 0.5, "setpoint_timeout"),
        Param("SITL_TKOFF_ALT", 1.5, "takeoff_altitude"),
        Param("SITL_LAND_SPEED", 0.5, "land_speed"),
        Param("SITL_MAX_SPEED", 12.0, "max_speed"),
        Param("SITL_SYS_ID", 1.0, "system_id", read_only=True),
    ),
}
"""The parameters each personality serves, and the behaviour each one sets."""


@dataclass(frozen=True)
class Setpoint:
    """A parsed ``SET_POSITION_TARGET_LOCAL_NED`` (NED, m, m/s, rad; None where the mask ignores it)."""

    position: np.ndarray | None
    velocity: np.ndarray | None
    body_velocity: bool
    yaw: float | None
    yaw_rate: float | None
    type_mask: int


def parse_setpoint(msg) -> Setpoint:
    """A :class:`Setpoint` from a ``SET_POSITION_TARGET_LOCAL_NED`` message.

    Raises
    ------
    ValueError
        If a field the type mask uses is not finite, the frame is not a local or body NED frame,
        or the mask uses neither position nor velocity (the message says which).
    """
    mask = int(msg.type_mask)
    frame = int(msg.coordinate_frame)
    body = frame in (MAV_FRAME_BODY_NED, MAV_FRAME_BODY_OFFSET_NED)
    if frame not in (mf.MAV_FRAME_LOCAL_NED, MAV_FRAME_LOCAL_OFFSET_NED) and not body:
        raise ValueError(f"coordinate_frame {frame}: only LOCAL_NED and BODY_NED set-points are flown")
    use_pos = not any(mask & b for b in _POS_BITS)
    use_vel = not any(mask & b for b in _VEL_BITS)
    if not (use_pos or use_vel):
        raise ValueError(f"type_mask {mask:#06x}: neither a position nor a velocity target")
    if use_pos and body:
        raise ValueError("position set-points in a body frame are not flown")

    def finite(values, what):
        v = np.array(values, dtype=np.float64)
        if not np.all(np.isfinite(v)):
            raise ValueError(f"{what}: non-finite {v.tolist()}")
        return v

    pos = finite((msg.x, msg.y, msg.z), "position") if use_pos else None
    vel = finite((msg.vx, msg.vy, msg.vz), "velocity") if use_vel else None
    yaw = float(finite([msg.yaw], "yaw")[0]) if not mask & _YAW_IGNORE else None
    rate = float(finite([msg.yaw_rate], "yaw_rate")[0]) if not mask & _YAW_RATE_IGNORE else None
    return Setpoint(pos, vel, body, yaw, rate, mask)


@dataclass
class State:
    """What the firmware knows of the vehicle each period (world frame: z up)."""

    position: np.ndarray
    velocity: np.ndarray
    yaw: float
    floor_gap: float
    """Hull to floor, m."""

    @property
    def on_ground(self) -> bool:
        return self.floor_gap <= LANDED_GAP and abs(float(self.velocity[2])) < 0.3


@dataclass
class Firmware:
    """One personality's flight logic (see the module docstring).

    Parameters
    ----------
    autopilot : Autopilot
        Whose behaviour: PX4, ArduPilot (Copter) or generic.
    airborne : bool
        Start flying (armed, following set-points) rather than on the ground (disarmed; PX4 in
        LOITER, ArduPilot in STABILIZE, as they boot).
    max_speed, max_vertical_speed : float
        The vehicle's limits, m/s (set-points are clamped to them and to the speed parameter).
    setpoint_timeout : float, optional
        Overrides the set-point loss parameter, s.
    system_id : int
        The vehicle's MAVLink system id (read-only parameter).
    """

    autopilot: Autopilot
    airborne: bool = True
    max_speed: float = 5.0
    max_vertical_speed: float = 2.0
    setpoint_timeout: float | None = None
    system_id: int = 1
    armed: bool = field(init=False)
    mode: str = field(init=False)
    params: dict[str, float] = field(init=False)
    messages: list[str] = field(init=False, default_factory=list)
    """Status texts to send (drained by the link): why a command was refused, what a failsafe did."""

    def __post_init__(self) -> None:
        self.autopilot = Autopilot(int(self.autopilot))
        self.params = {p.name: p.default for p in PARAMS[self.autopilot]}
        self._role = {p.role: p for p in PARAMS[self.autopilot]}
        self.params[self._role["system_id"].name] = float(self.system_id)
        if self.setpoint_timeout is not None:
            self.set_param(
                self._role["setpoint_timeout"].name,
                self.setpoint_timeout / self._role["setpoint_timeout"].scale,
            )
        self.armed = self.airborne
        follow = modes.OFFBOARD_MODE.get(self.autopilot, "GENERIC")
        boot = {Autopilot.PX4: "LOITER", Autopilot.ARDUPILOT: "STABILIZE"}.get(self.autopilot, "GENERIC")
        self.mode = follow if self.airborne else boot
        self._setpoint: Setpoint | None = None
        self._setpoint_t = -math.inf
        self._behaviour = "follow" if self.airborne else "idle"
        self._target_alt = 0.0
        self._hold_at: np.ndarray | None = None
        self._landed_t: float | None = None
        self._lost_setpoints = False

    # ---- what the link shows ----------------------------------------------------------------

    @property
    def custom_mode(self) -> int:
        if self.autopilot == Autopilot.GENERIC:
            return 0
        return modes.custom_mode(self.autopilot, self.mode)

    def heartbeat(self) -> tuple[int, int, int]:
        """``(base_mode, custom_mode, system_status)`` of this period's HEARTBEAT."""
        if self.autopilot == Autopilot.GENERIC:
            base = modes.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | modes.MAV_MODE_FLAG_GUIDED_ENABLED
            base |= modes.MAV_MODE_FLAG_SAFETY_ARMED if self.armed else 0
        else:
            base = modes.heartbeat_base_mode(self.autopilot, self.custom_mode, self.armed)
        return base, self.custom_mode, MAV_STATE_ACTIVE if self.armed else MAV_STATE_STANDBY

    def landed_state(self, state: State) -> int:
        """``EXTENDED_SYS_STATE.landed_state``."""
        if self._behaviour == "takeoff":
            return MAV_LANDED_STATE_TAKEOFF
        if self._behaviour == "land" and not state.on_ground:
            return MAV_LANDED_STATE_LANDING
        return MAV_LANDED_STATE_ON_GROUND if state.on_ground else MAV_LANDED_STATE_IN_AIR

    def following(self, now: float) -> bool:
        """A fresh set-point is being flown (what POSITION_TARGET_LOCAL_NED echoes)."""
        return self._behaviour == "follow" and self._fresh(now)

    @property
    def setpoint(self) -> Setpoint | None:
        return self._setpoint

    # ---- parameters ---------------------------------------------------------------------------

    def set_param(self, name: str, value: float) -> bool:
        """Set a known, writable parameter to a finite value; False if refused."""
        spec = next((p for p in PARAMS[self.autopilot] if p.name == name), None)
        if spec is None or spec.read_only or not math.isfinite(value) or value < 0:
            return False
        self.params[name] = float(value)
        return True

    def _si(self, role: str) -> float:
        p = self._role[role]
        return self.params[p.name] * p.scale

    # ---- commands -------------------------------------------------------------------------------

    def command(self, command: int, params: tuple[float, ...], state: State, now: float) -> int:
        """Act on a COMMAND_LONG and return its MAV_RESULT (``params``: its seven parameters)."""
        if command == MAV_CMD_COMPONENT_ARM_DISARM:
            return self._arm_disarm(params[0], params[1], state)
        if command == MAV_CMD_NAV_TAKEOFF:
            return self._takeoff(params[6], state)
        if command == MAV_CMD_NAV_LAND:
            if self.autopilot == Autopilot.GENERIC:
                self._behaviour = "land"
                return MAV_RESULT_ACCEPTED
            return self._set_mode("LAND", state, now)
        if command == MAV_CMD_DO_SET_MODE:
            if self.autopilot == Autopilot.GENERIC:
                self._behaviour = "follow" if self.armed else self._behaviour
                return MAV_RESULT_ACCEPTED
            c = modes.decode_set_mode(self.autopilot, *params[:3])
            if c is None:
                return MAV_RESULT_DENIED
            return self._set_mode(modes.mode_name(self.autopilot, c), state, now)
        return MAV_RESULT_UNSUPPORTED

    def _refuse(self, why: str) -> int:
        self.messages.append(why)
        return MAV_RESULT_TEMPORARILY_REJECTED if self.autopilot == Autopilot.PX4 else MAV_RESULT_FAILED

    def _arm_disarm(self, p1: float, p2: float, state: State) -> int:
        # PX4 rounds param1 and param2; ArduPilot takes exactly 1 or 0 and exactly 21196.
        exact = self.autopilot == Autopilot.ARDUPILOT
        arm = p1 if exact else (round(p1) if math.isfinite(p1) else math.nan)
        if arm not in (0, 1):
            self.messages.append(f"Unsupported ARM_DISARM param: {p1}")
            return MAV_RESULT_UNSUPPORTED
        forced = (p2 if exact else (round(p2) if math.isfinite(p2) else math.nan)) == FORCE_DISARM
        if arm == 1:
            if self.autopilot == Autopilot.GENERIC:  # armed, the generic vehicle follows set-points
                self._behaviour = "follow"
            if self.armed:
                return MAV_RESULT_ACCEPTED
            if self.mode == "LAND" and self.autopilot == Autopilot.ARDUPILOT:
                return self._refuse("Arm: Mode not armable")
            self.armed = True
            self._behaviour = "follow" if self.mode in ("GENERIC", "OFFBOARD", "GUIDED") else "idle"
            self._landed_t = None
            return MAV_RESULT_ACCEPTED
        if not self.armed:
            return MAV_RESULT_ACCEPTED
        if not state.on_ground and not forced:
            self.messages.append("Disarming denied! Not landed")
            return MAV_RESULT_FAILED if self.autopilot == Autopilot.ARDUPILOT else MAV_RESULT_DENIED
        self._disarm()
        return MAV_RESULT_ACCEPTED

    def _disarm(self) -> None:
        self.armed = False
        self._behaviour = "idle"

    def _takeoff(self, altitude: float, state: State) -> int:
        if not self.armed:
            return self._refuse("Takeoff denied: disarmed")
        if not state.on_ground:
            return self._refuse("Takeoff denied: already flying")
        if self.autopilot == Autopilot.ARDUPILOT and self.mode != "GUIDED":
            return self._refuse(f"Takeoff denied: {self.mode} has no user takeoff")
        # PX4's param7 is an altitude above mean sea level, which this simulator does not model as
        # such: a finite value is read as relative, as ArduPilot and the generic vehicle read it.
        alt = altitude if math.isfinite(altitude) and altitude > 0 else self._si("takeoff_altitude")
        self._target_alt = float(state.position[2]) + alt
        self._behaviour = "takeoff"
        if self.autopilot == Autopilot.PX4:
            self.mode = "TAKEOFF"
        return MAV_RESULT_ACCEPTED

    def _set_mode(self, name: str, state: State, now: float) -> int:
        ap = self.autopilot
        follow = modes.OFFBOARD_MODE[ap]
        if name == self.mode and name != "LAND":
            return MAV_RESULT_ACCEPTED
        if name == follow:
            if ap == Autopilot.PX4 and not self._fresh(now):
                return self._refuse("Switching to Offboard rejected: no offboard signal")
            self._behaviour = "follow" if self.armed else "idle"
        elif name in (modes.HOLD_MODE[ap], "LOITER"):
            self._behaviour = "hold" if self.armed and not state.on_ground else "idle"
            self._hold_at = state.position.copy()
        elif name == "LAND":
            self._behaviour = "land" if self.armed else "idle"
        elif name == "TAKEOFF" and ap == Autopilot.PX4:
            return self._takeoff(math.nan, state)
        elif name == "STABILIZE" and ap == Autopilot.ARDUPILOT and state.on_ground:
            self._behaviour = "idle"
        else:
            return self._refuse(f"sitl: mode {name} is not flown by this simulator")
        self.mode = name
        return MAV_RESULT_ACCEPTED

    # ---- set-points and control -----------------------------------------------------------------

    def offer_setpoint(self, sp: Setpoint, now: float) -> None:
        """Take a valid set-point (kept in every mode; flown in the follow mode)."""
        self._setpoint = sp
        self._setpoint_t = now

    def _fresh(self, now: float) -> bool:
        return now - self._setpoint_t <= self._si("setpoint_timeout")

    def control(self, state: State, now: float) -> np.ndarray:
        """The world-frame ``(vx, vy, vz, yaw_rate)`` to fly this period (and any mode change due)."""
        b = self._behaviour
        if not self.armed:
            return np.array([0.0, 0.0, 0.0 if state.on_ground else -DROP_RATE, 0.0])
        if b == "takeoff":
            if float(state.position[2]) >= self._target_alt - 0.05:
                self._behaviour = "follow" if self.autopilot != Autopilot.PX4 else "hold"
                self._hold_at = state.position.copy()
                if self.autopilot == Autopilot.PX4:
                    self.mode = "LOITER"
                else:
                    self._setpoint_t = -math.inf  # GUIDED holds until the next set-point
                    self._lost_setpoints = True
            else:
                return np.array([0.0, 0.0, CLIMB_RATE, 0.0])
        if b == "land":
            if state.on_ground:
                self._landed_t = now if self._landed_t is None else self._landed_t
                if now - self._landed_t >= DISARM_AFTER_LANDING:
                    self._disarm()
                    self.messages.append("Disarmed after landing")
            return np.array([0.0, 0.0, -self._si("land_speed"), 0.0])
        if self._behaviour == "follow":
            if self.autopilot == Autopilot.ARDUPILOT and state.on_ground:
                return np.zeros(4)  # GUIDED leaves the ground only by NAV_TAKEOFF
            if self._fresh(now):
                self._lost_setpoints = False
                return self._fly_setpoint(state)
            if self.autopilot == Autopilot.PX4:  # offboard loss: PX4's failsafe holds
                self.mode, self._behaviour = "LOITER", "hold"
                self._hold_at = state.position.copy()
                self.messages.append("Failsafe: no offboard set-points, holding")
            elif not self._lost_setpoints:  # GUIDED (and generic) stop where they are
                self._lost_setpoints = True
                self._hold_at = state.position.copy()
        if self._behaviour in ("hold", "follow"):
            if state.on_ground and self._behaviour == "hold":
                return np.zeros(4)
            return self._hold(state)
        return np.array([0.0, 0.0, 0.0 if state.on_ground else -self._si("land_speed"), 0.0])

    def _hold(self, state: State) -> np.ndarray:
        if self._hold_at is None:
            self._hold_at = state.position.copy()
        v = POSITION_GAIN * (self._hold_at - state.position)
        return self._clamp(np.array([v[0], v[1], v[2], 0.0]))

    def _fly_setpoint(self, state: State) -> np.ndarray:
        sp = self._setpoint
        assert sp is not None
        v = np.zeros(3)
        if sp.velocity is not None:
            v_ned = sp.velocity
            if sp.body_velocity:  # forward, right, down -> NED by the heading
                yaw_ned = -state.yaw
                c, s = math.cos(yaw_ned), math.sin(yaw_ned)
                v_ned = np.array([c * v_ned[0] - s * v_ned[1], s * v_ned[0] + c * v_ned[1], v_ned[2]])
            v = mf.ned_to_world(v_ned)
        if sp.position is not None:
            v = v + POSITION_GAIN * (mf.ned_to_world(sp.position) - state.position)
        rate = 0.0
        if sp.yaw_rate is not None:
            rate = -sp.yaw_rate
        elif sp.yaw is not None:
            rate = YAW_GAIN * mf.wrap_angle(-sp.yaw - state.yaw)
        return self._clamp(np.array([v[0], v[1], v[2], rate]))

    def _clamp(self, cmd: np.ndarray) -> np.ndarray:
        vmax = min(self.max_speed, self._si("max_speed"))
        h = math.hypot(cmd[0], cmd[1])
        if h > vmax:
            cmd[:2] *= vmax / h
        cmd[2] = min(max(cmd[2], -self.max_vertical_speed), self.max_vertical_speed)
        return cmd
