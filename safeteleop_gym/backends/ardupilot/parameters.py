"""ArduCopter parameters that make the autopilot fit the project's vehicle, sensors and links.

:func:`copter_parameters` derives them from the airframe (:class:`QuadrotorParams`) and the sensor
layout; :func:`write_parameter_file` writes them in ArduPilot's ``NAME VALUE`` format for
``arducopter --defaults``. The groups:

Frame and motors
    ``FRAME_CLASS 1``, ``FRAME_TYPE 1``: quad X, whose motor order M1..M4 (front-right CCW,
    back-left CCW, front-left CW, back-right CW) is the simulator's rotor order. ``MOT_PWM_MIN`` /
    ``MOT_PWM_MAX`` 1000 / 2000 us map to ESC inputs 0 / 1. ArduPilot's thrust model: an actuator
    output ``a = s_min + (s_max - s_min) x`` for a thrust fraction ``T = (1 - e) x + e x^2``
    (``e = MOT_THST_EXPO``, ``s = MOT_SPIN_MIN/MAX``). The simulated ESC gives rotor speed ``a w_max``
    and thrust ``f_max a^2``; expanding ``a^2`` gives exactly that curve with
    ``e = (s_max - s_min) / (2 s_min + s_max - s_min)`` (0.727 for 0.15 / 0.95) above the idle
    thrust ``f_max s_min^2``. ``MOT_THST_HOVER`` is the hover thrust on the same scale:
    ``(u_h^2 - s_min^2) / (s_max^2 - s_min^2)`` with ``u_h`` = ``hover_motor_input`` (0.566).
    Voltage compensation is off (``MOT_BAT_VOLT_MAX 0``): the simulated battery does not sag.
Guided flight
    ``ANGLE_MAX`` the airframe's tilt limit; ``WPNAV_ACCEL`` and ``PSC_JERK_XY`` how hard GUIDED
    may change velocity, from a :class:`~safeteleop_gym.backends.ardupilot.braking.GuidedBraking`
    (which is also the stopping model a shield should be given).
Rangefinders
    One per sonar, instance ``n`` reading the JSON field ``rng_n``: ``RNGFNDn_TYPE 100``,
    ``RNGFNDn_ORIENT`` the sonar's boresight as an ArduPilot rotation (0-7 the 45-degree yaw
    sectors, 24 up, 25 down; the numbering of ``MAV_SENSOR_ORIENTATION``), ``RNGFNDn_MIN`` /
    ``RNGFNDn_MAX`` in metres, ``RNGFNDn_POS_X/Y/Z`` the mounting point (FRD, m).
Avoidance (``avoidance=True``)
    ``PRX1_TYPE 4``: the horizontal rangefinders become a proximity sensor; ``AVOID_ENABLE 2``
    (proximity), ``AVOID_MARGIN`` (m, from the sensor, as ArduPilot measures it), ``AVOID_BEHAVE``
    (0 slide, 1 stop). Off: ``PRX1_TYPE 0``. ``PRX_IGN_GND`` stays 0 (ArduPilot's default): it
    judges an echo's height from the sonar's mounting, so at a cruise pitch it takes the wall ahead
    for ground (see docs/hardware.md).
Telemetry
    The GCS port (SERIAL0, the first MAVLink channel: ``MAV1_*``, called ``SR0_*`` before
    ArduPilot 4.7) streams ATTITUDE (``MAV1_EXTRA1``), LOCAL_POSITION_NED (``MAV1_POSITION``),
    DISTANCE_SENSOR and EKF_STATUS_REPORT (``MAV1_EXTRA3``), SYS_STATUS and
    POSITION_TARGET_LOCAL_NED (``MAV1_EXT_STAT``) at ``stream_hz``, 1 Hz by default: a ground
    station asks for the rates it needs (``SET_MESSAGE_INTERVAL`` or ``REQUEST_DATA_STREAM``, as the
    MAVLink backend, MAVProxy and QGroundControl do). Higher defaults would arrive ``boot_speedup``
    times faster while the autopilot boots, more than a Python client parses: its socket then holds
    a backlog that delays even the first COMMAND_ACK past the client's timeout.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path

from safeteleop_gym import validation
from safeteleop_gym.backends import mavlink_frames as mf
from safeteleop_gym.backends.ardupilot.braking import GuidedBraking
from safeteleop_gym.errors import ConfigError
from safeteleop_gym.sensor_frame import SensorLayout
from safeteleop_gym.vehicle import QuadrotorParams

SPIN_MIN = 0.15
"""``MOT_SPIN_MIN``: ArduPilot's default lowest actuator output in flight."""
SPIN_MAX = 0.95
"""``MOT_SPIN_MAX``: ArduPilot's default highest actuator output."""
SPIN_ARM = 0.10
"""``MOT_SPIN_ARM``: ArduPilot's default output when armed and idle."""
PWM_MIN, PWM_MAX = 1000, 2000
ARDUPILOT_ORIENTATIONS = (0, 1, 2, 3, 4, 5, 6, 7, 24, 25)
"""Rangefinder rotations used here: ``NONE`` .. ``YAW_315``, ``PITCH_90`` (up), ``PITCH_270`` (down)."""
HORIZONTAL_ORIENTATIONS = (0, 1, 2, 3, 4, 5, 6, 7)


def thrust_expo(spin_min: float = SPIN_MIN, spin_max: float = SPIN_MAX) -> float:
    """``MOT_THST_EXPO`` for an ESC whose thrust is quadratic in its input (module docstring)."""
    span = spin_max - spin_min
    return span / (2.0 * spin_min + span)


def hover_thrust(params: QuadrotorParams, spin_min: float = SPIN_MIN, spin_max: float = SPIN_MAX) -> float:
    """``MOT_THST_HOVER``: the hover thrust on ArduPilot's thrust scale (module docstring)."""
    u = params.hover_motor_input
    return (u * u - spin_min * spin_min) / (spin_max * spin_max - spin_min * spin_min)


def rangefinder_orientation(direction) -> int:
    """ArduPilot's rotation for a sonar looking along ``direction`` (FLU body frame).

    Raises
    ------
    ConfigError
        If no standard rangefinder orientation is within 1 degree of it.
    """
    o = mf.direction_to_orientation(direction)
    if o not in ARDUPILOT_ORIENTATIONS:
        raise ConfigError(
            f"sensors: a sonar looking along {list(map(float, direction))} has no ArduPilot rangefinder "
            "orientation (the 45-degree yaw sectors, up or down)"
        )
    return o


def copter_parameters(
    params: QuadrotorParams,
    layout: SensorLayout,
    *,
    avoidance: bool = False,
    avoid_margin: float = 0.5,
    avoid_behave: int = 0,
    braking: GuidedBraking | None = None,
    stream_hz: float = 1.0,
    physics_hz: int = 800,
) -> dict[str, float]:
    """The parameters of the module docstring, ``{NAME: value}``.

    Parameters
    ----------
    params : QuadrotorParams
        The airframe the JSON physics flies.
    layout : SensorLayout
        The sonars; rangefinder ``n`` is sonar ``n - 1``.
    avoidance : bool
        Turn ArduPilot's own obstacle avoidance on (proximity from the horizontal rangefinders).
    avoid_margin : float
        ``AVOID_MARGIN``, m: the distance ArduPilot keeps from obstacles.
    avoid_behave : int
        ``AVOID_BEHAVE``: 0 slide along obstacles, 1 stop.
    braking : GuidedBraking, optional
        GUIDED's acceleration and jerk limits (``WPNAV_ACCEL``, ``PSC_JERK_XY``); the defaults of
        :class:`GuidedBraking` when omitted. The acceleration must stay within the airframe's
        tilt-limited ``max_horizontal_accel``.
    stream_hz : float
        Default telemetry rate on the ground-station port, Hz (a client asks for more).
    physics_hz : int
        ``SIM_RATE_HZ``: physics ticks per second (at least the 400 Hz main loop).
    """
    avoid_margin = validation.positive("avoid_margin", avoid_margin)
    avoid_behave = validation.one_of("avoid_behave", avoid_behave, (0, 1))
    braking = braking if braking is not None else GuidedBraking()
    if braking.accel > params.max_horizontal_accel:
        raise ConfigError(
            f"braking.accel: {braking.accel:g} m/s^2 exceeds what the airframe can do "
            f"({params.max_horizontal_accel:.2f} m/s^2 at its tilt limit)"
        )
    physics_hz = validation.integer("physics_hz", physics_hz, lo=400)  # ArduCopter's 400 Hz loop
    p: dict[str, float] = {
        "FRAME_CLASS": 1,
        "FRAME_TYPE": 1,
        "MOT_PWM_MIN": PWM_MIN,
        "MOT_PWM_MAX": PWM_MAX,
        "MOT_SPIN_ARM": SPIN_ARM,
        "MOT_SPIN_MIN": SPIN_MIN,
        "MOT_SPIN_MAX": SPIN_MAX,
        "MOT_THST_EXPO": round(thrust_expo(), 4),
        "MOT_THST_HOVER": round(hover_thrust(params), 4),
        "MOT_BAT_VOLT_MAX": 0,
        "SIM_RATE_HZ": int(physics_hz),
        "ANGLE_MAX": round(math.degrees(params.max_tilt) * 100.0),
        "WPNAV_ACCEL": round(braking.accel * 100.0),
        "PSC_JERK_XY": braking.jerk,
    }
    horizontal = False
    for i in range(layout.n):
        n = i + 1
        orient = rangefinder_orientation(layout.directions[i])
        horizontal |= orient in HORIZONTAL_ORIENTATIONS
        x, y, z = (float(v) for v in mf.FLIP @ layout.positions[i])
        p.update(
            {
                f"RNGFND{n}_TYPE": 100,
                f"RNGFND{n}_ORIENT": orient,
                f"RNGFND{n}_MIN": round(float(layout.min_range[i]), 3),
                f"RNGFND{n}_MAX": round(float(layout.max_range[i]), 3),
                f"RNGFND{n}_POS_X": round(x, 3),
                f"RNGFND{n}_POS_Y": round(y, 3),
                f"RNGFND{n}_POS_Z": round(z, 3),
            }
        )
    if avoidance and not horizontal:
        raise ConfigError("avoidance: needs at least one horizontal sonar (the proximity sensor's sectors)")
    p["PRX1_TYPE"] = 4 if avoidance else 0
    if avoidance:
        p.update({"AVOID_ENABLE": 2, "AVOID_MARGIN": float(avoid_margin), "AVOID_BEHAVE": int(avoid_behave)})
    p.update(stream_rates(stream_hz))
    return p


GCS_STREAMS = ("MAV1_EXTRA1", "MAV1_POSITION", "MAV1_EXTRA3", "MAV1_EXT_STAT")
"""The ground-station port's stream-rate parameters the MAVLink backend's messages come from."""


def stream_rates(hz: float) -> dict[str, float]:
    """``{stream parameter: hz}`` for :data:`GCS_STREAMS` (whole Hz, as ArduPilot takes them)."""
    return dict.fromkeys(GCS_STREAMS, int(round(hz)))


def write_parameter_file(path: str | Path, parameters: Mapping[str, float]) -> Path:
    """Write ``NAME VALUE`` lines (ArduPilot's ``.parm`` format) to ``path``; returns the path."""
    path = Path(path)
    lines = [
        f"{name} {value:g}" if isinstance(value, float) else f"{name} {value}"
        for name, value in parameters.items()
    ]
    path.write_text("\n".join(lines) + "\n")
    return path
