"""Pure conversions between MAVLink's conventions and the project's frames.

Nothing here talks to a link; every function is a small, tested map between numbers, so the
MAVLink backend (:mod:`safeteleop_gym.backends.mavlink`) and the simulated vehicle
(:mod:`safeteleop_gym.backends.sitl`) share one definition of each convention.

Frames
------
MAVLink's local frame is NED (x north, y east, z down) and its body frame FRD (x forward, y right,
z down). The project's world frame is z up with yaw counter-clockwise from +x, and its body frame
FLU (x forward, y left, z up). The mapping chosen here is

    world x = north,   world y = west (= -east),   world z = up (= -down)

i.e. the world frame is NWU and ``world = T @ ned`` with ``T = diag(1, -1, -1)``; the same ``T``
maps FRD to FLU. ``T`` is its own inverse, so one flip serves both directions, yaw 0 faces north
in both frames, and the conversions of attitudes follow from ``R_world = T R_ned T``::

    roll_world = roll_ned,   pitch_world = -pitch_ned,   yaw_world = -yaw_ned
    yaw_rate_world = -yaw_rate_ned

(``T Rz(a) T = Rz(-a)``, ``T Ry(a) T = Ry(-a)``, ``T Rx(a) T = Rx(a)``.) On a real vehicle the world
origin is the autopilot's local origin (where its estimator started, usually the take-off point).

Distance sensors
----------------
``DISTANCE_SENSOR`` carries centimetres and a ``MAV_SENSOR_ORIENTATION``: a rotation of the sensor
relative to the FRD body frame, given as Euler angles ``R = Rz(yaw) Ry(pitch) Rx(roll)`` (PX4's
``get_rot_matrix``, ArduPilot's ``Rotation``), the sensor looking along ``R @ (1, 0, 0)``. So 0 looks
forward, 24 (``PITCH_90``) up, 25 (``PITCH_270``) down, and ``YAW_90`` (2) looks to the **right**
(FRD yaw is clockwise seen from above): PX4's ``ROTATION_RIGHT_FACING = 2``, ``ROTATION_LEFT_FACING = 6``;
ArduPilot's ``RNGFND1_ORIENT`` 2 = Right, 6 = Left. (The DISTANCE_SENSOR field description in MAVLink's
``common.xml`` says "left-facing: ROTATION_YAW_90"; both autopilots disagree with that text, and so
does the rotation's own definition, which is what is implemented here.)
"""

from __future__ import annotations

import math

import numpy as np

from safeteleop_gym.sensor_frame import SonarStatus

UINT16_MAX = 65535
"""``current_distance`` value meaning "unknown" (MAVLink)."""

ORIENTATION_CUSTOM = 100
"""``MAV_SENSOR_ROTATION_CUSTOM``: the orientation is the message's ``quaternion``."""

FLIP = np.diag([1.0, -1.0, -1.0])
"""``T``: NED <-> world (NWU) and FRD <-> FLU; its own inverse."""

# MAV_SENSOR_ORIENTATION -> (roll, pitch, yaw) in degrees, from the enum names of MAVLink common.xml.
SENSOR_ROTATIONS_DEG: dict[int, tuple[float, float, float]] = {
    0: (0, 0, 0),
    1: (0, 0, 45),
    2: (0, 0, 90),
    3: (0, 0, 135),
    4: (0, 0, 180),
    5: (0, 0, 225),
    6: (0, 0, 270),
    7: (0, 0, 315),
    8: (180, 0, 0),
    9: (180, 0, 45),
    10: (180, 0, 90),
    11: (180, 0, 135),
    12: (0, 180, 0),
    13: (180, 0, 225),
    14: (180, 0, 270),
    15: (180, 0, 315),
    16: (90, 0, 0),
    17: (90, 0, 45),
    18: (90, 0, 90),
    19: (90, 0, 135),
    20: (270, 0, 0),
    21: (270, 0, 45),
    22: (270, 0, 90),
    23: (270, 0, 135),
    24: (0, 90, 0),
    25: (0, 270, 0),
    26: (0, 180, 90),
    27: (0, 180, 270),
    28: (90, 90, 0),
    29: (180, 90, 0),
    30: (270, 90, 0),
    31: (90, 180, 0),
    32: (270, 180, 0),
    33: (90, 270, 0),
    34: (180, 270, 0),
    35: (270, 270, 0),
    36: (90, 180, 90),
    37: (90, 0, 270),
    38: (90, 68, 293),
    39: (0, 315, 0),
    40: (90, 315, 0),
}

# The orientations a range sensor is normally declared with (ArduPilot accepts only these for
# rangefinders and proximity sectors); the inverse map prefers them.
CANONICAL_ORIENTATIONS = (0, 1, 2, 3, 4, 5, 6, 7, 24, 25)

# MAV_FRAME_LOCAL_NED and the SET_POSITION_TARGET_LOCAL_NED type mask for velocity + yaw-rate control:
# ignore position (1|2|4), acceleration (64|128|256) and yaw angle (1024); use vx, vy, vz and yaw_rate.
MAV_FRAME_LOCAL_NED = 1
VELOCITY_YAW_RATE_TYPE_MASK = 1 | 2 | 4 | 64 | 128 | 256 | 1024  # 0x05C7 = 1479


def _rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def euler_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """``R = Rz(yaw) @ Ry(pitch) @ Rx(roll)`` (angles in radians), the convention of both frames."""
    return _rot_z(yaw) @ _rot_y(pitch) @ _rot_x(roll)


def quaternion_direction(q) -> np.ndarray:
    """Body-frame direction ``R(q) @ (1, 0, 0)`` of a unit quaternion ``(w, x, y, z)``.

    Raises
    ------
    ValueError
        If ``q`` is not 4 finite numbers with a non-zero norm (MAVLink sends zeros for "invalid").
    """
    qa = np.asarray(q, dtype=np.float64)
    if qa.shape != (4,) or not np.all(np.isfinite(qa)) or np.linalg.norm(qa) < 1e-9:
        raise ValueError(f"quaternion: expected 4 finite numbers with a non-zero norm, got {q!r}")
    w, x, y, z = qa / np.linalg.norm(qa)
    # First column of the rotation matrix of q.
    return np.array([1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y + w * z), 2.0 * (x * z - w * y)])


def orientation_direction_frd(orientation: int, quaternion=None) -> np.ndarray:
    """Unit boresight in the FRD body frame of a ``MAV_SENSOR_ORIENTATION``.

    Parameters
    ----------
    orientation : int
        The enum value (0-40), or 100 (``CUSTOM``), which needs ``quaternion``.
    quaternion : sequence of 4 floats, optional
        ``(w, x, y, z)`` of the sensor relative to FRD, for ``CUSTOM``.

    Raises
    ------
    ValueError
        If ``orientation`` is not a known value or ``CUSTOM`` comes without a usable quaternion.
    """
    orientation = int(orientation)
    if orientation == ORIENTATION_CUSTOM:
        if quaternion is None:
            raise ValueError("orientation: MAV_SENSOR_ROTATION_CUSTOM needs the message's quaternion")
        return quaternion_direction(quaternion)
    if orientation not in SENSOR_ROTATIONS_DEG:
        raise ValueError(f"orientation: {orientation} is not a MAV_SENSOR_ORIENTATION value")
    roll, pitch, yaw = (math.radians(a) for a in SENSOR_ROTATIONS_DEG[orientation])
    d = euler_matrix(roll, pitch, yaw)[:, 0]
    d[np.abs(d) < 1e-12] = 0.0  # exact zeros for the axis-aligned cases
    return d


def orientation_direction(orientation: int, quaternion=None) -> np.ndarray:
    """Unit boresight in the project's FLU body frame (x forward, y left, z up).

    ``orientation_direction(0)`` is ``(1, 0, 0)``; ``2`` (``YAW_90``) is ``(0, -1, 0)``, the right side;
    ``6`` (``YAW_270``) is ``(0, 1, 0)``, the left; ``24`` is up ``(0, 0, 1)``; ``25`` down.
    """
    return FLIP @ orientation_direction_frd(orientation, quaternion)


def direction_to_quaternion(direction) -> tuple[float, float, float, float]:
    """A unit quaternion ``(w, x, y, z)`` turning FRD ``+x`` onto ``direction`` (given in FLU).

    The shortest-arc rotation: for ``CUSTOM`` orientations, where only the boresight matters.
    """
    d = FLIP @ np.asarray(direction, dtype=np.float64)
    n = np.linalg.norm(d)
    if not np.isfinite(n) or n < 1e-12:
        raise ValueError(f"direction: expected a finite non-zero vector, got {direction!r}")
    d = d / n
    x = np.array([1.0, 0.0, 0.0])
    c = float(np.dot(x, d))
    if c < -1.0 + 1e-12:  # opposite: half turn about z
        return (0.0, 0.0, 0.0, 1.0)
    axis = np.cross(x, d)
    q = np.array([1.0 + c, *axis])
    q /= np.linalg.norm(q)
    return tuple(float(v) for v in q)  # type: ignore[return-value]


def direction_to_orientation(direction, tolerance_deg: float = 1.0) -> int:
    """The ``MAV_SENSOR_ORIENTATION`` of a sensor looking along ``direction`` (FLU body frame).

    Returns the canonical orientation (0-7, 24, 25) within ``tolerance_deg`` of the direction, or
    :data:`ORIENTATION_CUSTOM` when none is (send :func:`direction_to_quaternion` with it).
    """
    d = np.asarray(direction, dtype=np.float64)
    d = d / np.linalg.norm(d)
    cos_tol = math.cos(math.radians(tolerance_deg))
    for o in CANONICAL_ORIENTATIONS:
        if float(np.dot(orientation_direction(o), d)) >= cos_tol:
            return o
    return ORIENTATION_CUSTOM


def match_sonar(direction, layout_directions, max_angle_deg: float = 22.5) -> int:
    """Index of the layout sonar whose boresight is nearest ``direction`` (both FLU), or -1.

    Only sonars within ``max_angle_deg`` qualify; the default keeps the 45-degree sectors of
    orientations 0-7 apart.
    """
    dirs = np.asarray(layout_directions, dtype=np.float64)
    if dirs.size == 0:
        return -1
    d = np.asarray(direction, dtype=np.float64)
    d = d / np.linalg.norm(d)
    cosines = dirs @ d / np.linalg.norm(dirs, axis=1)
    best = int(np.argmax(cosines))
    return best if cosines[best] >= math.cos(math.radians(max_angle_deg)) else -1


def distance_reading(
    current_cm: int,
    min_cm: int,
    max_cm: int,
    signal_quality: int = 0,
    min_signal_quality: int = 0,
) -> tuple[float, SonarStatus]:
    """One ``DISTANCE_SENSOR`` reading as ``(range_m, status)``.

    Rules, in order (centimetres to metres by ``/ 100``):

    - ``current_distance == UINT16_MAX`` (unknown) or ``signal_quality == 1`` (MAVLink: invalid
      signal; ArduPilot maps it to its worst quality 0) -> ``INVALID`` (NaN): no evidence.
    - ``1 < signal_quality < min_signal_quality`` -> ``INVALID`` (0 means "unknown" and is accepted).
    - ``current_distance >= max_distance`` (a max-range reading; PX4 clamps to ``max_distance`` and
      ArduPilot reports "out of range high") -> ``NO_ECHO`` with the range ``max_distance``: nothing
      within range, evidence of free space.
    - ``current_distance < min_distance`` (ArduPilot's "out of range low") -> ``INVALID``: the
      sensor cannot tell what is there.
    - otherwise ``VALID``.

    A reading that is stale (no message for longer than the backend's sensor timeout) is made
    ``INVALID`` by the caller, which knows the time.
    """
    current_cm, min_cm, max_cm = int(current_cm), int(min_cm), int(max_cm)
    q = int(signal_quality)
    if current_cm >= UINT16_MAX or q == 1 or (q > 1 and q < min_signal_quality):
        return math.nan, SonarStatus.INVALID
    if max_cm > 0 and current_cm >= max_cm:
        return max_cm / 100.0, SonarStatus.NO_ECHO
    if current_cm < min_cm:
        return math.nan, SonarStatus.INVALID
    return current_cm / 100.0, SonarStatus.VALID


def distance_message_fields(
    range_m: float, status: int, min_range: float, max_range: float
) -> tuple[int, int, int, int]:
    """``(current_cm, min_cm, max_cm, signal_quality)`` encoding a sonar reading for DISTANCE_SENSOR.

    The inverse of :func:`distance_reading` up to the 1 cm quantisation: ``VALID`` ranges are rounded
    to centimetres and kept below ``max_cm`` (so an echo never reads as a max-range ``NO_ECHO``);
    ``NO_ECHO`` sends ``max_cm``; ``INVALID`` sends ``UINT16_MAX`` with ``signal_quality = 1``.
    """
    min_cm = int(round(min_range * 100.0))
    max_cm = int(round(max_range * 100.0))
    status = int(status)
    if status == SonarStatus.NO_ECHO:
        return max_cm, min_cm, max_cm, 100
    if status == SonarStatus.VALID and math.isfinite(range_m):
        cm = int(round(range_m * 100.0))
        return min(max(cm, min_cm), max_cm - 1), min_cm, max_cm, 100
    return UINT16_MAX, min_cm, max_cm, 1


def ned_to_world(v) -> np.ndarray:
    """A vector (position or velocity) from NED to the world frame (NWU): ``(x, -y, -z)``."""
    return FLIP @ np.asarray(v, dtype=np.float64)


def world_to_ned(v) -> np.ndarray:
    """A vector from the world frame (NWU) to NED: ``(x, -y, -z)`` (the same flip)."""
    return FLIP @ np.asarray(v, dtype=np.float64)


def wrap_angle(a: float) -> float:
    """``a`` wrapped to ``(-pi, pi]``."""
    w = math.remainder(float(a), 2.0 * math.pi)
    return math.pi if w == -math.pi else w


def attitude_ned_to_world(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """ATTITUDE's ``(roll, pitch, yaw)`` (FRD body in NED) to the world frame's: ``(roll, -pitch, -yaw)``."""
    return np.array([float(roll), -float(pitch), wrap_angle(-float(yaw))])


def attitude_world_to_ned(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """The inverse of :func:`attitude_ned_to_world` (the same sign flips)."""
    return np.array([float(roll), -float(pitch), wrap_angle(-float(yaw))])


def command_world_to_ned(command) -> tuple[float, float, float, float]:
    """A world-frame set-point ``(vx, vy, vz, yaw_rate)`` as NED ``(vx, vy, vz, yaw_rate)``."""
    c = np.asarray(command, dtype=np.float64)
    if c.shape != (4,) or not np.all(np.isfinite(c)):
        raise ValueError(f"command: expected 4 finite numbers (vx, vy, vz, yaw_rate), got {command!r}")
    return float(c[0]), float(-c[1]), float(-c[2]), float(-c[3])


def command_ned_to_world(vx: float, vy: float, vz: float, yaw_rate: float) -> np.ndarray:
    """The inverse of :func:`command_world_to_ned`."""
    return np.array([float(vx), -float(vy), -float(vz), -float(yaw_rate)])
