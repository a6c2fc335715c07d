"""Flight logs: every step of every episode, written as it happens, read back exactly.

Format
------
A flight log is a `JSON Lines <https://jsonlines.org>`_ file (gzip-compressed when the path ends
in ``.gz``): one JSON object per line, flushed after every line so that a crash or a pulled
battery loses at most the step in flight; a truncated last line is ignored on reading.

Strict JSON throughout: a non-finite number is written as ``null`` (NaN) or the strings
``"inf"`` / ``"-inf"``; every finite float is written with Python's shortest round-trip ``repr``, so
a float64 reads back bit for bit (a float32 action reads back exactly when cast to float32).

The first line is the **header**::

    {"format": "safeteleop-flight-log", "version": 1, "created": "2025-01-01T12:00:00+00:00",
     "dt": 0.05, "layout": LAYOUT, "meta": {...}}

``LAYOUT`` holds the :class:`~safeteleop_gym.SensorLayout` fields (``directions`` and
``positions`` as lists of 3-lists in the body frame, ``fov`` rad, ``min_range``, ``max_range`` m,
``rate_hz``, ``names``, ``has_altimeter``); ``meta`` is free-form (world, backend, shield,
anything the recorder was given); :class:`FlightRecorder` also stores the backend's
``command_limits`` and vehicle parameters (``vehicle``), from which shields derive their
thresholds, so that a replay gets the same.

Then one **reset** line per episode and one **step** line per control period::

    {"type": "reset", "episode": 0, "seed": 7, "frame": FRAME, "truth": TRUTH}
    {"type": "step", "episode": 0, "step": 1, "frame": FRAME, "pilot_action": [4 floats],
     "applied_action": [4 floats], "shield": SHIELD, "truth": TRUTH, "reward": r,
     "terminated": false, "truncated": false, "link_lost": false}

- ``FRAME``: the :class:`~safeteleop_gym.SensorFrame` the step ended with: ``t`` s,
  ``sonar_range`` m, ``sonar_status`` (0 VALID, 1 NO_ECHO, 2 INVALID), ``altitude`` m,
  ``attitude`` (roll, pitch, yaw) rad, ``velocity`` m/s (world frame).
- ``pilot_action``: the pilot's action in ``[-1, 1]^4`` (world-frame ``vx, vy, vz`` and yaw rate,
  scaled by the env's limits); ``applied_action``: what reached the vehicle (the shield's output).
- ``SHIELD``: the shield's decision, the ``info["shield"]`` dict (``level``, ``overridden``, ``ttc``,
  ``distance``, ``cell``, ``pilot_action``, ``applied_action``, ``active_perception`` and any further
  fields the shield reports), or ``null`` without a shield.
- ``TRUTH``: ground truth where known (``position``, ``velocity``, ``attitude``, ``collision``,
  ``min_clearance``, ``out_of_bounds``), or ``null`` on hardware.

A step's decision was taken on the *previous* line's frame (the newest the shield had) and the
step's ``pilot_action``; so replaying the frames in order through the same shield with the same
pilot actions re-takes every decision (:mod:`safeteleop_gym.backends.replay`).
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import gzip
import io
import json
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from safeteleop_gym.backends.base import GroundTruth
from safeteleop_gym.errors import BackendError, ConfigError
from safeteleop_gym.sensor_frame import SensorFrame, SensorLayout
from safeteleop_gym.shield_info import CONTRACT_KEYS

FORMAT = "safeteleop-flight-log"
VERSION = 1


# ---- JSON encoding ------------------------------------------------------------------------------


def _num(x: float) -> float | str | None:
    x = float(x)
    if math.isnan(x):
        return None
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return x


def to_jsonable(value: Any) -> Any:
    """``value`` with arrays as lists and non-finite floats as ``None`` / ``"inf"`` / ``"-inf"``."""
    if isinstance(value, bool | np.bool_):
        return bool(value)
    if isinstance(value, int | np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        return _num(value)
    if isinstance(value, np.ndarray):
        if value.dtype.kind in "iub":
            return value.tolist()
        return [to_jsonable(v) for v in value.tolist()]
    if isinstance(value, Mapping):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [to_jsonable(v) for v in value]
    if value is None or isinstance(value, str):
        return value
    if isinstance(value, SensorFrame):
        return frame_to_dict(value)
    return repr(value)


def num(value: Any) -> float:
    """A logged number back to a float (``None`` -> NaN, ``"inf"`` -> inf)."""
    return math.nan if value is None else float(value)


def array(value: Any, dtype=np.float64) -> np.ndarray:
    """A logged list back to an array (``None`` entries -> NaN)."""
    return np.array([num(v) for v in value], dtype=dtype)


def layout_to_dict(layout: SensorLayout) -> dict[str, Any]:
    """The JSON form of a :class:`SensorLayout`."""
    return {
        "directions": to_jsonable(layout.directions),
        "positions": to_jsonable(layout.positions),
        "fov": to_jsonable(layout.fov),
        "min_range": to_jsonable(layout.min_range),
        "max_range": to_jsonable(layout.max_range),
        "rate_hz": to_jsonable(layout.rate_hz),
        "names": list(layout.names),
        "has_altimeter": bool(layout.has_altimeter),
    }


def layout_from_dict(d: Mapping[str, Any]) -> SensorLayout:
    """The inverse of :func:`layout_to_dict`."""
    return SensorLayout(
        directions=np.array(d["directions"], dtype=np.float64),
        positions=np.array(d["positions"], dtype=np.float64),
        fov=array(d["fov"]),
        min_range=array(d["min_range"]),
        max_range=array(d["max_range"]),
        rate_hz=array(d["rate_hz"]),
        names=tuple(d["names"]),
        has_altimeter=bool(d["has_altimeter"]),
    )


def frame_to_dict(frame: SensorFrame) -> dict[str, Any]:
    """The JSON form of a :class:`SensorFrame` (its layout is the log header's)."""
    return {
        "t": _num(frame.t),
        "sonar_range": to_jsonable(frame.sonar_range),
        "sonar_status": frame.sonar_status.astype(int).tolist(),
        "altitude": _num(frame.altitude),
        "attitude": to_jsonable(frame.attitude),
        "velocity": to_jsonable(frame.velocity),
    }


def frame_from_dict(d: Mapping[str, Any], layout: SensorLayout) -> SensorFrame:
    """The inverse of :func:`frame_to_dict`."""
    return SensorFrame(
        t=num(d["t"]),
        sonar_range=array(d["sonar_range"]),
        sonar_status=np.array(d["sonar_status"], dtype=np.int8),
        altitude=num(d["altitude"]),
        attitude=array(d["attitude"]),
        velocity=array(d["velocity"]),
        layout=layout,
    )


def truth_to_dict(truth: GroundTruth | None) -> dict[str, Any] | None:
    """The JSON form of a :class:`GroundTruth` (None stays None)."""
    if truth is None:
        return None
    return {
        "position": to_jsonable(np.asarray(truth.position, dtype=np.float64)),
        "velocity": to_jsonable(np.asarray(truth.velocity, dtype=np.float64)),
        "attitude": to_jsonable(np.asarray(truth.attitude, dtype=np.float64)),
        "collision": bool(truth.collision),
        "min_clearance": _num(truth.min_clearance),
        "out_of_bounds": bool(truth.out_of_bounds),
    }


def truth_from_dict(d: Mapping[str, Any] | None) -> GroundTruth | None:
    """The inverse of :func:`truth_to_dict`."""
    if d is None:
        return None
    nan3 = [None, None, None]
    return GroundTruth(
        position=array(d.get("position", nan3)),
        velocity=array(d.get("velocity", nan3)),
        attitude=array(d.get("attitude", nan3)),
        collision=bool(d.get("collision", False)),
        min_clearance=num(d.get("min_clearance")),
        out_of_bounds=bool(d.get("out_of_bounds", False)),
    )


# ---- writing ------------------------------------------------------------------------------------


def _open(path: Path, mode: str):
    if path.suffix == ".gz":
        return io.TextIOWrapper(gzip.open(path, mode + "b"), encoding="utf-8")
    return open(path, mode, encoding="utf-8")


class FlightLogWriter:
    """Write a flight log, one flushed line per reset and per step.

    Parameters
    ----------
    path : str or Path
        The file (``.gz``: gzip). An existing file is replaced.
    layout : SensorLayout
        The sonar geometry of every frame.
    dt : float
        Control period, s.
    meta : dict, optional
        Free-form description stored in the header.
    """

    def __init__(
        self, path: str | Path, layout: SensorLayout, dt: float, meta: Mapping[str, Any] | None = None
    ) -> None:
        self.path = Path(path)
        try:
            self._f = _open(self.path, "w")
        except OSError as e:
            raise ConfigError(f"record: cannot write a flight log at {str(path)!r} ({e})") from e
        self.layout = layout
        self.episode = -1
        self.step_index = 0
        self._closed = False
        self._write(
            {
                "format": FORMAT,
                "version": VERSION,
                "created": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
                "dt": float(dt),
                "layout": layout_to_dict(layout),
                "meta": to_jsonable(dict(meta or {})),
            }
        )

    def _write(self, record: Mapping[str, Any]) -> None:
        if self._closed:
            raise BackendError(f"flight log {str(self.path)!r} is closed")
        self._f.write(json.dumps(record, allow_nan=False, separators=(",", ":")) + "\n")
        self._f.flush()

    def reset(self, frame: SensorFrame, *, seed: int | None = None, truth: GroundTruth | None = None) -> None:
        """Start an episode with its first frame."""
        self.episode += 1
        self.step_index = 0
        self._write(
            {
                "type": "reset",
                "episode": self.episode,
                "seed": None if seed is None else int(seed),
                "frame": frame_to_dict(frame),
                "truth": truth_to_dict(truth),
            }
        )

    def step(
        self,
        frame: SensorFrame,
        *,
        pilot_action: Any,
        applied_action: Any,
        shield: Mapping[str, Any] | None = None,
        truth: GroundTruth | None = None,
        reward: float | None = None,
        terminated: bool = False,
        truncated: bool = False,
        link_lost: bool = False,
    ) -> None:
        """Record one control period (see the module docstring for the fields)."""
        if self.episode < 0:
            raise BackendError("flight log: step() before reset()")
        self.step_index += 1
        self._write(
            {
                "type": "step",
                "episode": self.episode,
                "step": self.step_index,
                "frame": frame_to_dict(frame),
                "pilot_action": to_jsonable(np.asarray(pilot_action, dtype=np.float64)),
                "applied_action": to_jsonable(np.asarray(applied_action, dtype=np.float64)),
                "shield": None if shield is None else to_jsonable(dict(shield)),
                "truth": truth_to_dict(truth),
                "reward": None if reward is None else _num(reward),
                "terminated": bool(terminated),
                "truncated": bool(truncated),
                "link_lost": bool(link_lost),
            }
        )

    def close(self) -> None:
        """Close the file; calling it twice is harmless."""
        if not self._closed:
            self._closed = True
            self._f.close()


# ---- reading ------------------------------------------------------------------------------------


@dataclass
class Episode:
    """One episode of a flight log.

    Attributes
    ----------
    seed : int or None
        The seed ``reset`` was given.
    frames : list of SensorFrame
        The reset frame, then one per step (``len(frames) == steps + 1``).
    truths : list of GroundTruth or None
        Aligned with ``frames``.
    pilot_actions, applied_actions : ndarray (steps, 4)
    shield : list of dict or None
        The decision of each step (``info["shield"]``), None without a shield.
    rewards : ndarray (steps,)
    terminated, truncated, link_lost : ndarray of bool (steps,)
    """

    seed: int | None
    frames: list[SensorFrame] = field(default_factory=list)
    truths: list[GroundTruth | None] = field(default_factory=list)
    pilot_actions: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))
    applied_actions: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))
    shield: list[dict[str, Any] | None] = field(default_factory=list)
    rewards: np.ndarray = field(default_factory=lambda: np.zeros(0))
    terminated: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    truncated: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    link_lost: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))

    @property
    def steps(self) -> int:
        """Number of control periods recorded."""
        return len(self.frames) - 1

    @property
    def levels(self) -> list[str]:
        """The shield's threat level at each step (empty without a shield)."""
        return [s["level"] for s in self.shield if s is not None]


@dataclass
class FlightLog:
    """A flight log read back: header fields and its episodes (see :func:`read_flight_log`)."""

    path: Path
    dt: float
    layout: SensorLayout
    meta: dict[str, Any]
    created: str
    episodes: list[Episode]


def read_flight_log(path: str | Path) -> FlightLog:
    """Read a flight log written by :class:`FlightLogWriter`.

    Raises
    ------
    BackendError
        If the file cannot be read or is not a flight log (the message gives the line); a
        truncated last line (a write cut short) is skipped.
    """
    path = Path(path)
    try:
        with _open(path, "r") as f:
            lines = f.read().split("\n")
    except (OSError, EOFError) as e:
        raise BackendError(f"flight log {str(path)!r}: cannot read it ({e})") from e
    if lines and lines[-1] == "":
        lines.pop()
    records = []
    for i, line in enumerate(lines, start=1):
        try:
            records.append(json.loads(line))
        except json.JSONDecodeError as e:
            if i == len(lines):  # the last write was cut short
                break
            raise BackendError(f"flight log {str(path)!r} line {i}: not JSON ({e})") from None
    if not records or records[0].get("format") != FORMAT:
        raise BackendError(f"flight log {str(path)!r}: line 1 is not a {FORMAT} header")
    header = records[0]
    if header.get("version") != VERSION:
        raise BackendError(f"flight log {str(path)!r}: version {header.get('version')!r}, expected {VERSION}")
    layout = layout_from_dict(header["layout"])
    episodes: list[Episode] = []
    rows: dict[str, list] = {}

    def finish(ep: Episode | None) -> None:
        if ep is None:
            return
        ep.pilot_actions = np.array(rows["pilot"], dtype=np.float64).reshape(-1, 4)
        ep.applied_actions = np.array(rows["applied"], dtype=np.float64).reshape(-1, 4)
        ep.rewards = np.array(rows["reward"], dtype=np.float64)
        ep.terminated = np.array(rows["terminated"], dtype=bool)
        ep.truncated = np.array(rows["truncated"], dtype=bool)
        ep.link_lost = np.array(rows["link_lost"], dtype=bool)

    current: Episode | None = None
    for i, rec in enumerate(records[1:], start=2):
        kind = rec.get("type")
        try:
            if kind == "reset":
                finish(current)
                current = Episode(seed=rec.get("seed"))
                episodes.append(current)
                rows = {k: [] for k in ("pilot", "applied", "reward", "terminated", "truncated", "link_lost")}
                current.frames.append(frame_from_dict(rec["frame"], layout))
                current.truths.append(truth_from_dict(rec.get("truth")))
            elif kind == "step":
                if current is None:
                    raise ValueError("a step before any reset")
                current.frames.append(frame_from_dict(rec["frame"], layout))
                current.truths.append(truth_from_dict(rec.get("truth")))
                rows["pilot"].append(array(rec["pilot_action"]))
                rows["applied"].append(array(rec["applied_action"]))
                current.shield.append(rec.get("shield"))
                rows["reward"].append(num(rec.get("reward")))
                rows["terminated"].append(bool(rec.get("terminated", False)))
                rows["truncated"].append(bool(rec.get("truncated", False)))
                rows["link_lost"].append(bool(rec.get("link_lost", False)))
            else:
                raise ValueError(f"unknown record type {kind!r}")
        except (KeyError, TypeError, ValueError) as e:
            raise BackendError(f"flight log {str(path)!r} line {i}: {e}") from None
    finish(current)
    return FlightLog(
        path=path,
        dt=float(header["dt"]),
        layout=layout,
        meta=dict(header.get("meta") or {}),
        created=str(header.get("created", "")),
        episodes=episodes,
    )


# ---- the recorder -------------------------------------------------------------------------------


def _truth_from_info(info: Mapping[str, Any], env: gym.Env) -> GroundTruth | None:
    truth = env.unwrapped.backend.ground_truth()
    if truth is not None:
        return truth
    pos = np.asarray(info.get("position", (math.nan,) * 3), dtype=np.float64)
    if not np.all(np.isfinite(pos)):
        return None  # hardware: nothing known
    return GroundTruth(
        position=pos,
        velocity=np.asarray(info.get("velocity", (math.nan,) * 3), dtype=np.float64),
        attitude=np.full(3, np.nan),
        collision=bool(info.get("collision", False)),
        min_clearance=float(info.get("min_clearance", math.nan)),
        out_of_bounds=bool(info.get("out_of_bounds", False)),
    )


class FlightRecorder(gym.Wrapper):
    """Record every step of ``env`` to a flight log (the outermost wrapper, outside the shield).

    It sees what the pilot sent (the action given to :meth:`step`), what the shield applied and
    decided (``info["shield"]``), the newest frame (``info["sensors"]``) and the ground truth the
    backend knows. ``gym.make(..., record=PATH)`` puts it around the (shielded) env.

    Parameters
    ----------
    env : gymnasium.Env
        The environment (a :class:`~safeteleop_gym.envs.quadrotor.QuadrotorEnv`, wrapped or not).
    path : str or Path
        Where to write (see the module docstring; ``.gz`` compresses).
    meta : dict, optional
        Stored in the header; the env's world, sensors, dt and shield are added when known.
    """

    def __init__(self, env: gym.Env, path: str | Path, meta: Mapping[str, Any] | None = None):
        super().__init__(env)
        from safeteleop_gym.envs.quadrotor import QuadrotorEnv

        base = env.unwrapped
        if not isinstance(base, QuadrotorEnv):
            raise ConfigError(f"record: expected a SafeTeleop env, got {type(base).__name__}")
        info: dict[str, Any] = {}
        if base.world.name:
            info["world"] = base.world.name
        shield = getattr(env, "shield", None)  # a ShieldWrapper's (the shields package is not imported)
        if shield is not None:
            info["shield"] = shield.name
        backend = base.backend
        info["backend"] = type(backend).__name__
        # What the shield derives its thresholds from, so a replay can be given the same.
        scales = base.action_scales
        info["command_limits"] = [scales.max_speed, scales.max_vertical_speed, scales.max_yaw_rate]
        if backend.params is not None:
            params = backend.params
            info["vehicle"] = {f.name: getattr(params, f.name) for f in dataclasses.fields(params) if f.init}
        info.update(meta or {})
        self.writer = FlightLogWriter(path, base.layout, base.dt, info)
        self._seed: int | None = None

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        self.writer.reset(info["sensors"], seed=seed, truth=_truth_from_info(info, self.env))
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        shield = info.get("shield")
        pilot = np.asarray(action, dtype=np.float64)
        applied = shield["applied_action"] if shield is not None else np.clip(pilot, -1.0, 1.0)
        self.writer.step(
            info["sensors"],
            pilot_action=pilot,
            applied_action=applied,
            shield=shield,
            truth=_truth_from_info(info, self.env),
            reward=float(reward),
            terminated=terminated,
            truncated=truncated,
            link_lost=bool(info.get("link_lost", False)),
        )
        return obs, reward, terminated, truncated, info

    def close(self) -> None:
        self.writer.close()
        super().close()


def decisions_equal(
    a: Mapping[str, Any] | None, b: Mapping[str, Any] | None, keys: Iterable[str] | None = None
) -> bool:
    """Whether two ``info["shield"]`` dicts (live, or read from a log) hold the same decision.

    Compares ``keys`` (default: every key of the contract's ``info["shield"]``) exactly, after the
    log's JSON encoding (so a float32 applied action equals its logged value, NaN equals NaN).
    """
    if a is None or b is None:
        return a is None and b is None
    keys = keys or CONTRACT_KEYS
    return all(to_jsonable(a.get(k)) == to_jsonable(b.get(k)) for k in keys)
