"""ArduPilot's JSON external-physics protocol (``arducopter --model JSON``): the two messages.

The autopilot sends one binary *servo packet* per physics tick over UDP and blocks until the
physics answers with one JSON *state* line; its clock advances by the state's timestamp steps
(lock-step). Frames: earth NED, body FRD, SI units.

Servo packet (little-endian, packed)::

    uint16 magic        18458 (16 channels) or 29569 (32 channels, SERVO_32_ENABLE 1)
    uint16 frame_rate   SIM_RATE_HZ: the physics step is 1 / frame_rate s
    uint32 frame_count  +1 per tick; a repeat is a resend (no new tick); a drop to 0 a restart
    uint16 pwm[16|32]   SERVOn outputs, microseconds

State line: ``"\\n" + compact JSON + "\\n"``. The autopilot's parser is hand-written (it ``sscanf``'s
``[%f, %f, %f]`` right after ``"key":``), so keys are written without spaces and vectors as
``[a,b,c]``; it takes the text between the last two newlines.

- ``timestamp`` (s), ``imu.gyro`` (rad/s, FRD), ``imu.accel_body`` (m/s^2, FRD, specific force:
  ``[0, 0, -g]`` at rest), ``position`` (m, NED from the autopilot's home), ``velocity`` (m/s,
  NED), ``quaternion`` (``w, x, y, z``, FRD -> NED) are required;
- ``rng_1`` ... ``rng_6`` (m): rangefinder instances whose ``RNGFNDn_TYPE`` is 100. A negative
  value means *no data*; a value beyond ``RNGFNDn_MAX`` is *out of range high* (no echo).
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

import numpy as np

MAGIC_16 = 18458
MAGIC_32 = 29569
_HEADER = struct.Struct("<HHI")
_PWM_16 = struct.Struct("<16H")
PACKET_16_SIZE = _HEADER.size + 2 * 16  # 40
PACKET_32_SIZE = _HEADER.size + 2 * 32  # 72
MAX_RANGEFINDERS = 6
"""Rangefinder values the protocol carries (``rng_1`` ... ``rng_6``)."""
NO_DATA = -1.0
"""The ``rng_n`` value of a reading without data: the SITL driver reports *no data* for negatives."""

FLIP = np.diag([1.0, -1.0, -1.0])
"""World NWU <-> NED and body FLU <-> FRD: the same flip (a half turn about x)."""


@dataclass(frozen=True)
class ServoPacket:
    """One decoded servo packet.

    Attributes
    ----------
    frame_rate : int
        The autopilot's physics rate, Hz.
    frame_count : int
        Tick counter.
    pwm : ndarray of uint16
        Servo outputs, microseconds (16 or 32 of them; a read-only view of the datagram).
    """

    frame_rate: int
    frame_count: int
    pwm: np.ndarray


def decode_servo_packet(data: bytes) -> ServoPacket | None:
    """The servo packet in ``data``, or None if it is not one (wrong size or magic)."""
    if len(data) == PACKET_16_SIZE:
        channels, magic_ok = 16, MAGIC_16
    elif len(data) == PACKET_32_SIZE:
        channels, magic_ok = 32, MAGIC_32
    else:
        return None
    magic, rate, count = _HEADER.unpack_from(data)
    if magic != magic_ok:
        return None
    return ServoPacket(rate, count, np.frombuffer(data, dtype="<u2", count=channels, offset=_HEADER.size))


def encode_servo_packet(frame_rate: int, frame_count: int, pwm) -> bytes:
    """A 16-channel servo packet (the autopilot's side of the protocol; for tests and tools)."""
    values = [int(v) for v in pwm] + [0] * (16 - len(pwm))
    return _HEADER.pack(MAGIC_16, int(frame_rate), int(frame_count) & 0xFFFFFFFF) + _PWM_16.pack(*values[:16])


_STATE_FORMAT = (
    '\n{{"timestamp":{:.6f},"imu":{{"gyro":[{:.9g},{:.9g},{:.9g}],"accel_body":[{:.9g},{:.9g},{:.9g}]}},'
    '"position":[{:.9g},{:.9g},{:.9g}],"velocity":[{:.9g},{:.9g},{:.9g}],'
    '"quaternion":[{:.9g},{:.9g},{:.9g},{:.9g}]'
)


def encode_ranges(ranges) -> str:
    """The ``rng_1``, ``rng_2``, ... fields (m) of a state line; NaN is sent as :data:`NO_DATA`."""
    if len(ranges) > MAX_RANGEFINDERS:
        raise ValueError(f"ranges: the JSON protocol carries at most {MAX_RANGEFINDERS}, got {len(ranges)}")
    return "".join(f',"rng_{i + 1}":{(r if math.isfinite(r) else NO_DATA):.4f}' for i, r in enumerate(ranges))


def encode_state(timestamp: float, readings, ranges: str = "") -> bytes:
    """One state line for the autopilot.

    Parameters
    ----------
    timestamp : float
        Physics time, s.
    readings : sequence of 16 floats
        gyro FRD (3), specific force FRD (3), position NED (3), velocity NED (3), quaternion
        FRD -> NED ``(w, x, y, z)`` (4): the layout of ``_kernels.measure``.
    ranges : str
        The rangefinder fields, :func:`encode_ranges` (held between sonar readings).
    """
    return (_STATE_FORMAT.format(timestamp, *readings) + ranges + "}\n").encode("ascii")


def quaternion_world_to_ned(q_world) -> tuple[float, float, float, float]:
    """The attitude quaternion ``(w, x, y, z)`` body FLU -> world NWU as body FRD -> NED.

    ``R_ned = F R F`` with ``F`` the half turn about x (:data:`FLIP`); conjugating by that
    rotation negates the quaternion's y and z parts.
    """
    w, x, y, z = (float(v) for v in q_world)
    return (w, x, -y, -z)
