"""Flight modes of PX4 and ArduPilot Copter as each firmware encodes them on MAVLink.

Both autopilots say their mode in ``HEARTBEAT.custom_mode`` (with ``MAV_MODE_FLAG_CUSTOM_MODE_ENABLED``
set in ``base_mode``) and take a new one by ``MAV_CMD_DO_SET_MODE``, ``param1`` = that flag:

- **PX4** packs a main mode and a sub mode: ``custom_mode = (main << 16) | (sub << 24)`` (the
  ``px4_custom_mode`` union of PX4's ``px4_custom_mode.h``: 16 reserved bits, ``main_mode``,
  ``sub_mode``); ``DO_SET_MODE`` takes them apart, ``param2`` = main, ``param3`` = sub (the packed
  word in ``param2`` would be cast to ``uint8`` by PX4's commander and select nothing).
- **ArduCopter** numbers its modes (``Mode::Number`` of ArduCopter's ``mode.h``):
  ``custom_mode`` = that number, and ``DO_SET_MODE`` ``param2`` = the same number.

Mode names are the ones pymavlink's ``mavutil`` prints (``mode_string_v10``, hence MAVProxy's
prompt) and accepts in ``set_mode``: PX4's ``OFFBOARD``, ``LOITER`` (``AUTO.LOITER``, QGroundControl's
"Hold"), ``LAND``...; ArduCopter's ``GUIDED``, ``LOITER``, ``BRAKE``, ``LAND``...

This module is pure data and arithmetic: :mod:`~safeteleop_gym.backends.mavlink` uses it to ask for
and recognise modes, :mod:`~safeteleop_gym.backends.sitl` to play either firmware.
"""

from __future__ import annotations

import math
from enum import IntEnum

MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1
MAV_MODE_FLAG_STABILIZE_ENABLED = 16
MAV_MODE_FLAG_GUIDED_ENABLED = 8
MAV_MODE_FLAG_AUTO_ENABLED = 4
MAV_MODE_FLAG_MANUAL_INPUT_ENABLED = 64
MAV_MODE_FLAG_SAFETY_ARMED = 128


class Autopilot(IntEnum):
    """``MAV_AUTOPILOT`` values of the autopilots this project speaks to."""

    GENERIC = 0
    ARDUPILOT = 3  # MAV_AUTOPILOT_ARDUPILOTMEGA
    PX4 = 12


# PX4 main modes (px4_custom_mode.h, PX4_CUSTOM_MAIN_MODE_*) and AUTO sub modes.
PX4_MAIN_MANUAL = 1
PX4_MAIN_ALTCTL = 2
PX4_MAIN_POSCTL = 3
PX4_MAIN_AUTO = 4
PX4_MAIN_ACRO = 5
PX4_MAIN_OFFBOARD = 6
PX4_MAIN_STABILIZED = 7
PX4_MAIN_RATTITUDE = 8
PX4_AUTO_READY = 1
PX4_AUTO_TAKEOFF = 2
PX4_AUTO_LOITER = 3
PX4_AUTO_MISSION = 4
PX4_AUTO_RTL = 5
PX4_AUTO_LAND = 6
PX4_AUTO_RTGS = 7
PX4_AUTO_FOLLOW_TARGET = 8
PX4_AUTO_PRECLAND = 9

PX4_MODES: dict[str, tuple[int, int]] = {
    "MANUAL": (PX4_MAIN_MANUAL, 0),
    "STABILIZED": (PX4_MAIN_STABILIZED, 0),
    "ACRO": (PX4_MAIN_ACRO, 0),
    "RATTITUDE": (PX4_MAIN_RATTITUDE, 0),
    "ALTCTL": (PX4_MAIN_ALTCTL, 0),
    "POSCTL": (PX4_MAIN_POSCTL, 0),
    "LOITER": (PX4_MAIN_AUTO, PX4_AUTO_LOITER),
    "MISSION": (PX4_MAIN_AUTO, PX4_AUTO_MISSION),
    "RTL": (PX4_MAIN_AUTO, PX4_AUTO_RTL),
    "LAND": (PX4_MAIN_AUTO, PX4_AUTO_LAND),
    "RTGS": (PX4_MAIN_AUTO, PX4_AUTO_RTGS),
    "FOLLOWME": (PX4_MAIN_AUTO, PX4_AUTO_FOLLOW_TARGET),
    "OFFBOARD": (PX4_MAIN_OFFBOARD, 0),
    "TAKEOFF": (PX4_MAIN_AUTO, PX4_AUTO_TAKEOFF),
    "READY": (PX4_MAIN_AUTO, PX4_AUTO_READY),
    "PRECLAND": (PX4_MAIN_AUTO, PX4_AUTO_PRECLAND),
}
"""PX4 mode name -> ``(main mode, sub mode)``."""

ARDUCOPTER_MODES: dict[str, int] = {
    "STABILIZE": 0,
    "ACRO": 1,
    "ALT_HOLD": 2,
    "AUTO": 3,
    "GUIDED": 4,
    "LOITER": 5,
    "RTL": 6,
    "CIRCLE": 7,
    "LAND": 9,
    "DRIFT": 11,
    "SPORT": 13,
    "FLIP": 14,
    "AUTOTUNE": 15,
    "POSHOLD": 16,
    "BRAKE": 17,
    "THROW": 18,
    "AVOID_ADSB": 19,
    "GUIDED_NOGPS": 20,
    "SMART_RTL": 21,
    "FLOWHOLD": 22,
    "FOLLOW": 23,
    "ZIGZAG": 24,
    "SYSTEMID": 25,
    "AUTOROTATE": 26,
    "AUTO_RTL": 27,
    "TURTLE": 28,
}
"""ArduCopter mode name -> mode number (``custom_mode``)."""

_ARDUCOPTER_NAMES = {v: k for k, v in ARDUCOPTER_MODES.items()}

OFFBOARD_MODE = {Autopilot.PX4: "OFFBOARD", Autopilot.ARDUPILOT: "GUIDED"}
"""The mode that follows ``SET_POSITION_TARGET_LOCAL_NED`` velocity set-points."""
HOLD_MODE = {Autopilot.PX4: "LOITER", Autopilot.ARDUPILOT: "BRAKE"}
"""The autopilot's own hold, which needs no stream of set-points (ArduPilot's BRAKE stops at once;
its LOITER, MAVSDK's "Hold", holds too but lets the pilot's sticks move it)."""


def px4_custom_mode(main: int, sub: int = 0) -> int:
    """``HEARTBEAT.custom_mode`` of PX4 main mode ``main`` and sub mode ``sub``."""
    return ((int(main) & 0xFF) << 16) | ((int(sub) & 0xFF) << 24)


def px4_main_sub(custom_mode: int) -> tuple[int, int]:
    """``(main mode, sub mode)`` of a PX4 ``custom_mode``."""
    c = int(custom_mode)
    return (c >> 16) & 0xFF, (c >> 24) & 0xFF


def custom_mode(autopilot: int, name: str) -> int:
    """``HEARTBEAT.custom_mode`` of mode ``name`` on ``autopilot``.

    Raises
    ------
    ValueError
        If the autopilot has no such mode (the message lists the names it has).
    """
    ap, key = Autopilot(int(autopilot)), str(name).upper()
    table = PX4_MODES if ap == Autopilot.PX4 else ARDUCOPTER_MODES if ap == Autopilot.ARDUPILOT else {}
    if key not in table:
        raise ValueError(f"mode: {ap.name} has no mode {name!r}; it has {', '.join(table) or 'none'}")
    if ap == Autopilot.PX4:
        return px4_custom_mode(*PX4_MODES[key])
    return ARDUCOPTER_MODES[key]


def mode_name(autopilot: int, custom_mode: int) -> str:
    """The name of ``custom_mode`` on ``autopilot`` as pymavlink/MAVProxy print it.

    A value the firmware does not define reads ``"Mode(N)"`` (pymavlink's own spelling);
    a generic autopilot's is ``"GENERIC"``.
    """
    c = int(custom_mode)
    if int(autopilot) == Autopilot.PX4:
        main, sub = px4_main_sub(c)
        want = (main, sub if main == PX4_MAIN_AUTO else 0)  # only AUTO has sub modes
        return next((n for n, ms in PX4_MODES.items() if ms == want), f"Mode({c})")
    if int(autopilot) == Autopilot.ARDUPILOT:
        return _ARDUCOPTER_NAMES.get(c, f"Mode({c})")
    return "GENERIC"


def set_mode_params(autopilot: int, name: str) -> tuple[float, float, float]:
    """``(param1, param2, param3)`` of ``MAV_CMD_DO_SET_MODE`` asking ``autopilot`` for mode ``name``."""
    c = custom_mode(autopilot, name)
    if int(autopilot) == Autopilot.PX4:
        main, sub = px4_main_sub(c)
        return float(MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(main), float(sub)
    return float(MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(c), 0.0


def decode_set_mode(autopilot: int, param1: float, param2: float, param3: float) -> int | None:
    """The ``custom_mode`` a ``MAV_CMD_DO_SET_MODE`` asks for, or None if it names no custom mode.

    As the firmware reads it: ``param1`` must carry ``MAV_MODE_FLAG_CUSTOM_MODE_ENABLED``; PX4 casts
    ``param2``/``param3`` (main/sub mode) to ``uint8``, ArduPilot ``param2`` to the mode number. A
    non-finite or out-of-range parameter names no mode.
    """
    params = (param1, param2, param3)
    if not all(math.isfinite(float(p)) for p in params):
        return None
    base = int(param1)
    if not 0 <= base <= 255 or not base & MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
        return None
    if int(autopilot) == Autopilot.PX4:
        main, sub = int(param2), int(param3)
        if not (0 <= main <= 255 and 0 <= sub <= 255):
            return None
        return px4_custom_mode(main, sub)
    mode = int(param2)
    return mode if 0 <= mode <= 0xFFFF else None


def is_mode(autopilot: int, custom_mode_value: int, name: str) -> bool:
    """Whether ``custom_mode_value`` is mode ``name`` (PX4: a non-AUTO main mode ignores the sub mode)."""
    if int(autopilot) == Autopilot.PX4:
        main, sub = px4_main_sub(custom_mode_value)
        m, s = PX4_MODES[str(name).upper()]
        return main == m and (m != PX4_MAIN_AUTO or sub == s)
    return int(custom_mode_value) == custom_mode(autopilot, name)


def heartbeat_base_mode(autopilot: int, custom_mode_value: int, armed: bool) -> int:
    """``HEARTBEAT.base_mode`` as each firmware fills it for a multicopter in that mode.

    PX4 (``get_mavlink_mode_state``): custom-mode flag; manual modes add MANUAL_INPUT and STABILIZE,
    POSCTL adds GUIDED too, AUTO and OFFBOARD modes add AUTO, GUIDED and STABILIZE.
    ArduCopter (``GCS_MAVLINK_Copter::base_mode``): STABILIZE and MANUAL_INPUT always, GUIDED in the
    modes that navigate by themselves (GUIDED, LOITER, BRAKE, AUTO, RTL, ...), custom-mode flag.
    """
    base = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    if int(autopilot) == Autopilot.PX4:
        main, _ = px4_main_sub(custom_mode_value)
        if main in (PX4_MAIN_AUTO, PX4_MAIN_OFFBOARD):
            base |= (
                MAV_MODE_FLAG_AUTO_ENABLED | MAV_MODE_FLAG_GUIDED_ENABLED | MAV_MODE_FLAG_STABILIZE_ENABLED
            )
        elif main == PX4_MAIN_POSCTL:
            base |= MAV_MODE_FLAG_MANUAL_INPUT_ENABLED | MAV_MODE_FLAG_STABILIZE_ENABLED
            base |= MAV_MODE_FLAG_GUIDED_ENABLED
        else:
            base |= MAV_MODE_FLAG_MANUAL_INPUT_ENABLED | MAV_MODE_FLAG_STABILIZE_ENABLED
    elif int(autopilot) == Autopilot.ARDUPILOT:
        base |= MAV_MODE_FLAG_STABILIZE_ENABLED | MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        navigating = ("AUTO", "RTL", "LOITER", "AVOID_ADSB", "FOLLOW", "GUIDED", "CIRCLE", "POSHOLD")
        if _ARDUCOPTER_NAMES.get(int(custom_mode_value)) in (*navigating, "BRAKE", "SMART_RTL"):
            base |= MAV_MODE_FLAG_GUIDED_ENABLED
    if armed:
        base |= MAV_MODE_FLAG_SAFETY_ARMED
    return base
