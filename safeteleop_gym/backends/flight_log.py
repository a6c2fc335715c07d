"""Flight logs: every step of every episode, written as it happens, read back exactly.

Format
------
A flight log is a `JSON Lines <https://jsonlines.org>`_ file (gzip-compressed when the path ends
in ``.gz``): one JSON object per line, flushed after every line so that a crash or a pulled
battery loses at most the step in flight; a truncated last line is dropped on reading (with a
warning). Recording never replaces a file unless told to (``record_overwrite=True``), and never
the log being replayed.

Reading is streaming and strict (:func:`read_flight_log`): every field of every line is checked
(:mod:`.flight_log_schema`), and anything the writer would not have written is a
:class:`~safeteleop_gym.errors.FlightLogError` naming the line and the field.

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

    {"type": "reset", "episode": 0, "seed": 7, "frame": FRAME, "truth": TRUTH,
     "world_key": "3f9a0c1b2d4e5f60", "world_seed": null}
    {"type": "step", "episode": 0, "step": 1, "frame": FRAME, "pilot_action": [4 floats],
     "applied_action": [4 floats], "shield": SHIELD, "truth": TRUTH, "reward": r,
     "terminated": false, "truncated": false, "link_lost": false}

- ``world_key``, ``world_seed``: the content hash of the world flown (:attr:`World.key`) and the
  seed a procedural one was drawn from; a replay into another world is refused.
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
import os
import warnings
import zlib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from safeteleop_gym.backends import flight_log_schema as schema
from safeteleop_gym.backends.base import GroundTruth
from safeteleop_gym.documents import open_regular
from safeteleop_gym.errors import BackendError, ConfigError, FlightLogError
from safeteleop_gym.sensor_frame import SensorFrame, SensorLayout
from safeteleop_gym.shield_info import CONTRACT_KEYS
from safeteleop_gym.validation import show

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
        The file (``.gz``: gzip). An existing file is refused unless ``overwrite``.
    layout : SensorLayout
        The sonar geometry of every frame.
    dt : float
        Control period, s.
    meta : dict, optional
        Free-form description stored in the header.
    overwrite : bool
        Replace an existing file.

    Raises
    ------
    ConfigError
        If ``path`` exists (without ``overwrite``) or cannot be created.
    FlightLogError
        From any method, when a line cannot be written (a full disk): the file then holds every
        line before it, and a reader drops the one cut short.
    """

    def __init__(
        self,
        path: str | Path,
        layout: SensorLayout,
        dt: float,
        meta: Mapping[str, Any] | None = None,
        *,
        overwrite: bool = False,
    ) -> None:
        self.path = Path(path)
        try:
            self._f = _open(self.path, "w" if overwrite else "x")
        except FileExistsError:
            raise ConfigError(
                f"record: {str(path)!r} exists; choose another path, or replace it with "
                "record_overwrite=True (FlightLogWriter: overwrite=True)"
            ) from None
        except OSError as e:
            raise ConfigError(f"record: cannot write a flight log at {str(path)!r}: {_reason(e)}") from None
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
            raise FlightLogError(f"flight log {str(self.path)!r} is closed")
        try:
            self._f.write(json.dumps(record, allow_nan=False, separators=(",", ":")) + "\n")
            self._f.flush()
        except OSError as e:
            self._abandon()
            raise FlightLogError(f"flight log {str(self.path)!r}: cannot write: {_reason(e)}") from None

    def _abandon(self) -> None:
        """Stop writing after a failed write: close without flushing what could not be written."""
        self._closed = True
        try:
            self._f.close()
        except OSError:  # the same full disk, again; the file holds every complete line before
            pass

    def reset(
        self,
        frame: SensorFrame,
        *,
        seed: int | None = None,
        truth: GroundTruth | None = None,
        world_key: str | None = None,
        world_seed: int | None = None,
    ) -> None:
        """Start an episode with its first frame (and the key and seed of the world it flies)."""
        self.episode += 1
        self.step_index = 0
        record = {
            "type": "reset",
            "episode": self.episode,
            "seed": None if seed is None else int(seed),
            "frame": frame_to_dict(frame),
            "truth": truth_to_dict(truth),
        }
        if world_key is not None:
            record["world_key"] = str(world_key)
            record["world_seed"] = None if world_seed is None else int(world_seed)
        self._write(record)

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
            try:
                self._f.close()
            except OSError as e:
                raise FlightLogError(f"flight log {str(self.path)!r}: cannot write: {_reason(e)}") from None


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
    world_key, world_seed : str or None, int or None
        The content hash of the world flown (:attr:`World.key`) and the seed a procedural one was
        drawn from, where the log records them.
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
    world_key: str | None = None
    world_seed: int | None = None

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


MAX_LINE_BYTES = 1 << 20
"""Longest line read (a step line of a dozen sonars is about 1 kB; the header a few)."""


def read_flight_log(path: str | Path) -> FlightLog:
    """Read a flight log written by :class:`FlightLogWriter`, line by line, checking every field.

    A last line cut short (a write interrupted by a crash, a gzip stream without its end) is
    dropped with a :class:`RuntimeWarning` naming it; anything else that is not what the writer
    writes is an error.

    Raises
    ------
    FlightLogError
        If the file cannot be read or a line is not what the format says: the message names the
        file, the line and the field (``flight log 'f.jsonl' line 7: frame.t: missing``).
    """
    path = Path(path)
    where = f"flight log {str(path)!r}"
    try:
        raw = open_regular(path, "flight log", "file")
    except ConfigError as e:
        raise FlightLogError(str(e).replace("flight log: ", f"{where}: ", 1)) from None
    reader = _LogReader(where)
    with raw:
        stream = gzip.GzipFile(fileobj=raw, mode="rb") if path.suffix == ".gz" else raw
        lineno = 0
        try:
            while True:
                line = stream.readline(MAX_LINE_BYTES + 1)
                if not line:
                    break
                lineno += 1
                if len(line) > MAX_LINE_BYTES:
                    raise FlightLogError(f"{where} line {lineno}: longer than {MAX_LINE_BYTES} bytes")
                if not line.endswith(b"\n"):  # the writer ends every line: this one was cut short
                    try:
                        reader.line(lineno, line)
                    except FlightLogError:
                        _warn_cut(where, lineno)
                    break
                reader.line(lineno, line)
        except EOFError:  # a gzip stream without its end: the recording was cut short
            _warn_cut(where, lineno + 1)
        except (OSError, zlib.error) as e:  # BadGzipFile is an OSError
            raise FlightLogError(f"{where} line {lineno + 1}: cannot read it ({_reason(e)})") from None
    return reader.finish(path)


def _warn_cut(where: str, lineno: int) -> None:
    warnings.warn(
        f"{where} line {lineno}: cut short (an interrupted write); dropped", RuntimeWarning, stacklevel=3
    )


def _reason(e: BaseException) -> str:
    return str(getattr(e, "strerror", None) or e) or type(e).__name__


class _LogReader:
    """Builds a :class:`FlightLog` from its lines, in order, checking each."""

    def __init__(self, where: str) -> None:
        self.where = where
        self.header: dict[str, Any] | None = None
        self.layout: SensorLayout | None = None
        self.episodes: list[Episode] = []
        self.rows: dict[str, list] = {}

    def line(self, lineno: int, raw: bytes) -> None:
        try:
            text = raw.decode("utf-8")
        except UnicodeDecodeError as e:
            raise FlightLogError(f"{self.where} line {lineno}: not UTF-8 text (byte {e.start})") from None
        try:
            record = json.loads(text, parse_constant=_refuse_constant)
        except RecursionError:
            raise FlightLogError(f"{self.where} line {lineno}: nested too deeply") from None
        except ValueError as e:  # JSONDecodeError, NaN, an integer too long to convert
            raise FlightLogError(f"{self.where} line {lineno}: not JSON ({e})") from None
        try:
            if self.header is None:
                self._header(record)
            else:
                self._record(schema.mapping("line", record))
        except (ValueError, TypeError) as e:
            raise FlightLogError(f"{self.where} line {lineno}: {e}") from None

    def _header(self, record: Any) -> None:
        if not isinstance(record, Mapping) or record.get("format") != FORMAT:
            raise ValueError(f"not a {FORMAT} header")
        if record.get("version") != VERSION:
            raise ValueError(f"version {show(record.get('version'))}, expected {VERSION}")
        dt = schema.finite("dt", schema.field("", record, "dt"))
        if not dt > 0:
            raise ValueError(f"dt: must be a positive number, got {show(dt)}")
        self.layout = schema.layout(schema.field("", record, "layout"))
        meta = record.get("meta") or {}
        schema.mapping("meta", meta)
        created = record.get("created", "")
        if not isinstance(created, str):
            raise ValueError(f"created: must be a string, got {show(created)}")
        self.header = {"dt": dt, "meta": dict(meta), "created": created}

    def _record(self, rec: Mapping[str, Any]) -> None:
        kind = schema.field("", rec, "type")
        if kind == "reset":
            self._close_episode()
            index = schema.count("episode", schema.field("", rec, "episode"))
            if index != len(self.episodes):
                raise ValueError(f"episode: expected {len(self.episodes)} (the next episode), got {index}")
            ep = Episode(seed=schema.seed("seed", rec.get("seed")))
            ep.world_key = rec.get("world_key")
            ep.world_seed = schema.seed("world_seed", rec.get("world_seed"))
            ep.frames.append(schema.frame(schema.field("", rec, "frame"), self.layout))
            ep.truths.append(schema.truth(rec.get("truth")))
            self.episodes.append(ep)
            self.rows = {
                k: [] for k in ("pilot", "applied", "reward", "terminated", "truncated", "link_lost")
            }
        elif kind == "step":
            if not self.episodes:
                raise ValueError("type: a step before any reset")
            ep = self.episodes[-1]
            index = schema.count("episode", schema.field("", rec, "episode"))
            if index != len(self.episodes) - 1:
                raise ValueError(
                    f"episode: expected {len(self.episodes) - 1} (the current episode), got {index}"
                )
            step = schema.count("step", schema.field("", rec, "step"))
            if step != ep.steps + 1:
                raise ValueError(f"step: expected {ep.steps + 1} (the next step), got {step}")
            frame = schema.frame(schema.field("", rec, "frame"), self.layout)
            truth = schema.truth(rec.get("truth"))
            row = (
                schema.action("pilot_action", schema.field("", rec, "pilot_action")),
                schema.action("applied_action", schema.field("", rec, "applied_action")),
                schema.logged_number("reward", rec.get("reward")),
                schema.flag("terminated", rec.get("terminated", False)),
                schema.flag("truncated", rec.get("truncated", False)),
                schema.flag("link_lost", rec.get("link_lost", False)),
            )
            decision = schema.shield(rec.get("shield"))
            ep.frames.append(frame)
            ep.truths.append(truth)
            ep.shield.append(decision)
            for key, value in zip(self.rows, row, strict=True):
                self.rows[key].append(value)
        else:
            raise ValueError(f"type: must be 'reset' or 'step', got {show(kind)}")

    def _close_episode(self) -> None:
        if not self.episodes:
            return
        ep, rows = self.episodes[-1], self.rows
        ep.pilot_actions = np.array(rows["pilot"], dtype=np.float64).reshape(-1, 4)
        ep.applied_actions = np.array(rows["applied"], dtype=np.float64).reshape(-1, 4)
        ep.rewards = np.array(rows["reward"], dtype=np.float64)
        ep.terminated = np.array(rows["terminated"], dtype=bool)
        ep.truncated = np.array(rows["truncated"], dtype=bool)
        ep.link_lost = np.array(rows["link_lost"], dtype=bool)

    def finish(self, path: Path) -> FlightLog:
        if self.header is None:
            raise FlightLogError(f"{self.where} line 1: holds no complete header line")
        self._close_episode()
        return FlightLog(
            path=path,
            dt=self.header["dt"],
            layout=self.layout,
            meta=self.header["meta"],
            created=self.header["created"],
            episodes=self.episodes,
        )


def _refuse_constant(name: str) -> Any:
    raise ValueError(f"{name} is not JSON")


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
    overwrite : bool
        Replace an existing file at ``path`` (never the log ``env`` replays).

    ``close()`` closes the env even when the log cannot be finished (a full disk), then raises.
    """

    def __init__(
        self,
        env: gym.Env,
        path: str | Path,
        meta: Mapping[str, Any] | None = None,
        *,
        overwrite: bool = False,
    ):
        super().__init__(env)
        from safeteleop_gym.backends.replay import ReplayBackend
        from safeteleop_gym.envs.quadrotor import QuadrotorEnv

        base = env.unwrapped
        if not isinstance(base, QuadrotorEnv):
            raise ConfigError(f"record: expected a SafeTeleop env, got {type(base).__name__}")
        if isinstance(base.backend, ReplayBackend) and _same_file(path, base.backend.log.path):
            raise ConfigError(f"record: {str(path)!r} is the flight log being replayed; record elsewhere")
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
        self.writer = FlightLogWriter(path, base.layout, base.dt, info, overwrite=overwrite)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        base = self.env.unwrapped
        self.writer.reset(
            info["sensors"],
            seed=seed,
            truth=_truth_from_info(info, self.env),
            world_key=base.world.key,
            world_seed=base.world_seed,
        )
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
        try:
            self.writer.close()
        finally:
            super().close()


def _same_file(a: str | os.PathLike, b: str | os.PathLike) -> bool:
    """Whether two paths name one file (through links too; a missing file is compared by path)."""
    try:
        return os.path.samefile(a, b)
    except OSError:
        return Path(a).resolve() == Path(b).resolve()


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
