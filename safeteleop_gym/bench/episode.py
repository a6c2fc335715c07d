"""One benchmark episode: make the environment and the pilot, fly, and reduce the flight to a row.

:func:`run_episode` is what every worker runs. It never raises: an exception anywhere (a bad name,
a pilot that fails, a NaN in the dynamics) becomes an *error row* carrying the error text and a
short traceback, so one broken episode cannot end a sweep of thousands.

Row fields (one JSON object per episode in ``episodes.jsonl``):

====================== ======================================================================
``key``                ``pilot|shield|world|faults|seed`` (:mod:`safeteleop_gym.bench.matrix`)
``pilot`` ... ``seed`` the cell and seed; ``pilot_seed`` the pilot's derived seed
``split``              ``test`` or ``train``: the world seeds ``seed`` indexes
``family``             the world family of the world preset, or null
``world_key``          content hash of the concrete world flown (null: identified by name)
``world_seed``         the seed the procedural world was drawn from; null for a fixed world
``pilot_sha256``       SHA-256 of a learned pilot's model file; null for a scripted pilot
``pilot_kwargs``       the pilot's parameters, canonical JSON (``""``: none); ``shield_kwargs`` the shield's
``code_version``       the code that flew it (added by ``safeteleop bench``; see ``bench.identity``)
``max_time_s``, ``dt`` episode time limit and control period, s
``collision``          bool: the hull touched an obstacle at least once (``info["collision"]``)
``success``            bool: the goal was reached (``info["success"]``)
``outcome``            ``collision``, ``success``, ``out_of_bounds``, ``time_limit`` or ``terminated``
``steps``              control periods flown
``sim_time_s``         ``steps * dt``, s
``min_clearance_m``    smallest ground-truth hull-to-obstacle distance over the flight, m
``intervention_rate``  fraction of steps where the shield overrode the pilot
``mean_speed_mps``     mean ground-truth speed ``|v|`` over the steps, m/s
``collisions_per_min`` collision events (rising edges of ``info["collision"]``) per simulated minute
``time_to_goal_s``     simulated time of the first success step, s; null unless ``success``
``frac_none`` ...      fraction of steps at each threat level (``none``/``slow``/``stop``/``evasive``)
``mean_command_deviation`` mean over steps of ``|applied_action - pilot_action|`` (Euclidean norm
                       in the normalised action space [-1, 1]^4); 0 without a shield
``wall_time_s``        wall-clock time of the episode, s (differs between runs, as does the next)
``cpu_time_s``         CPU time of the process that flew it, during the episode, s (null for
                       an episode whose worker died)
``error``              null, or ``"Type: message"``; then ``traceback`` holds the last frames and
                       the metric fields are null
====================== ======================================================================
"""

from __future__ import annotations

import atexit
import json
import math
import time
import traceback
from collections import OrderedDict
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from safeteleop_gym.bench.matrix import DEFAULT_DT, EpisodeSpec
from safeteleop_gym.shield_info import THREAT_LEVELS

ENV_ID = "SafeTeleop/Quadrotor-v0"
METRIC_KEYS = (
    "collision",
    "success",
    "outcome",
    "steps",
    "sim_time_s",
    "min_clearance_m",
    "intervention_rate",
    "mean_speed_mps",
    "collisions_per_min",
    "time_to_goal_s",
    *(f"frac_{lv}" for lv in THREAT_LEVELS),
    "mean_command_deviation",
)
#: Salt that separates the pilot's random stream from the environment's (both derive from ``seed``).
_PILOT_STREAM = 0x50494C54  # "PILT"
_ENV_CACHE_SIZE = 3
_TRACEBACK_FRAMES = 6


def pilot_seed(seed: int) -> int:
    """The pilot's seed for an episode seed: an independent stream, not the env's own seed.

    ``SeedSequence((seed, salt))`` so that a pilot drawing from ``default_rng(pilot_seed)`` does not
    replay the environment's ``default_rng(seed)`` draws.
    """
    return int(np.random.SeedSequence((int(seed), _PILOT_STREAM)).generate_state(1, np.uint32)[0])


def _finite_or_none(x: Any) -> float | None:
    try:
        x = float(x)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


class EpisodeStats:
    """Accumulates the ``info`` dicts of one episode and reduces them to the row's metrics.

    Parameters
    ----------
    dt : float
        Control period, s.
    """

    def __init__(self, dt: float) -> None:
        self.dt = float(dt)
        self.steps = 0
        self.collision_events = 0
        self._in_collision = False
        self.first_success_step: int | None = None
        self.min_clearance = math.inf
        self.overridden = 0
        self.level_counts = dict.fromkeys(THREAT_LEVELS, 0)
        self.deviation_sum = 0.0
        self.speed_sum = 0.0
        self.speed_n = 0
        self._last_position: np.ndarray | None = None
        self.outcome = "time_limit"

    def _clearance(self, info: Mapping) -> None:
        c = _finite_or_none(info.get("min_clearance"))
        if c is not None:
            self.min_clearance = min(self.min_clearance, c)

    def reset(self, info: Mapping) -> None:
        """Take the reset ``info`` (clearance and position at the start)."""
        self._clearance(info)
        pos = info.get("position")
        self._last_position = None if pos is None else np.asarray(pos, dtype=np.float64).copy()

    def step(self, info: Mapping, terminated: bool = False, truncated: bool = False) -> None:
        """Take one step's ``info``."""
        self.steps += 1
        self._clearance(info)
        collided = bool(info.get("collision", False))
        if collided and not self._in_collision:
            self.collision_events += 1
        self._in_collision = collided
        if bool(info.get("success", False)) and self.first_success_step is None:
            self.first_success_step = self.steps
        # Speed: the ground-truth velocity, else the displacement over the period.
        pos = info.get("position")
        pos = None if pos is None else np.asarray(pos, dtype=np.float64)
        vel = info.get("velocity")
        speed = float(np.linalg.norm(np.asarray(vel, dtype=np.float64))) if vel is not None else math.nan
        if not math.isfinite(speed) and pos is not None and self._last_position is not None:
            speed = float(np.linalg.norm(pos - self._last_position)) / self.dt
        if math.isfinite(speed):
            self.speed_sum += speed
            self.speed_n += 1
        self._last_position = None if pos is None else pos.copy()
        shield = info.get("shield")
        if shield is None:
            self.level_counts["none"] += 1
        else:
            level = str(shield.get("level", "none"))
            if level not in self.level_counts:
                raise ValueError(f"info['shield']['level']: unknown threat level {level!r}")
            self.level_counts[level] += 1
            self.overridden += bool(shield.get("overridden", False))
            pa, aa = shield.get("pilot_action"), shield.get("applied_action")
            if pa is not None and aa is not None:
                d = float(np.linalg.norm(np.asarray(aa, dtype=np.float64) - np.asarray(pa, dtype=np.float64)))
                if math.isfinite(d):  # a non-finite pilot command is a recorded fault, not a distance
                    self.deviation_sum += d
        if terminated or truncated:
            if self.collision_events:
                self.outcome = "collision"
            elif self.first_success_step is not None:
                self.outcome = "success"
            elif info.get("out_of_bounds"):
                self.outcome = "out_of_bounds"
            elif info.get("link_lost"):
                self.outcome = "link_lost"
            elif terminated:
                self.outcome = "terminated"
            else:
                self.outcome = "time_limit"

    def metrics(self) -> dict[str, Any]:
        """The row's metric fields (see the module docstring)."""
        n = max(self.steps, 1)
        sim_time = round(self.steps * self.dt, 9)  # no 1.7000000000000002 in the rows
        out: dict[str, Any] = {
            "collision": self.collision_events > 0,
            "success": self.first_success_step is not None,
            "outcome": self.outcome,
            "steps": self.steps,
            "sim_time_s": sim_time,
            "min_clearance_m": _finite_or_none(self.min_clearance),
            "intervention_rate": self.overridden / n,
            "mean_speed_mps": self.speed_sum / self.speed_n if self.speed_n else None,
            "collisions_per_min": self.collision_events / (sim_time / 60.0) if sim_time > 0 else 0.0,
            "time_to_goal_s": None if self.first_success_step is None else self.first_success_step * self.dt,
        }
        for lv in THREAT_LEVELS:
            out[f"frac_{lv}"] = self.level_counts[lv] / n
        out["mean_command_deviation"] = self.deviation_sum / n
        return out


# --- environment and pilot construction, cached per worker process -----------------------------

_envs: OrderedDict[tuple, Any] = OrderedDict()
_pilots: dict[str, Any] = {}


def env_kwargs(spec: EpisodeSpec) -> dict[str, Any]:
    """The ``gym.make`` keyword arguments of an episode (task ``goal``, the spec's time limit).

    The env truncates itself at ``time_limit`` simulated seconds; :func:`fly` also stops after
    ``max_steps`` steps, whichever env it is given.
    """
    kw: dict[str, Any] = {
        "world": spec.world,
        "task": "goal",
        "shield": None if spec.shield == "none" else spec.shield,
        "time_limit": spec.max_time_s,
        **({"shield_kwargs": json.loads(spec.shield_kwargs)} if spec.shield_kwargs else {}),
        "split": spec.split,
    }
    if spec.faults != "none":
        kw["faults"] = spec.faults
    if spec.dt != DEFAULT_DT:
        kw["dt"] = spec.dt
    return kw


def make_env(spec: EpisodeSpec):
    """A fresh environment for ``spec``."""
    import gymnasium as gym

    import safeteleop_gym  # noqa: F401  (registers the environment id)

    return gym.make(ENV_ID, **env_kwargs(spec))


def make_pilot(name: str, kwargs: str = ""):
    """A fresh pilot by name, with its parameters as JSON text (:attr:`EpisodeSpec.pilot_kwargs`)."""
    import agents

    return agents.make_pilot(name, **(json.loads(kwargs) if kwargs else {}))


def _env_for(spec: EpisodeSpec, reuse: bool):
    if not reuse:
        return make_env(spec)
    key = (spec.world, spec.shield, spec.shield_kwargs, spec.faults, spec.max_steps, spec.dt, spec.split)
    if key in _envs:
        _envs.move_to_end(key)
        return _envs[key]
    while len(_envs) >= _ENV_CACHE_SIZE:
        _close(_envs.popitem(last=False)[1])
    env = _envs[key] = make_env(spec)
    return env


def _pilot_for(spec: EpisodeSpec, reuse: bool):
    if not reuse:
        return make_pilot(spec.pilot, spec.pilot_kwargs)
    key = spec.pilot + spec.pilot_kwargs
    if key not in _pilots:
        _pilots[key] = make_pilot(spec.pilot, spec.pilot_kwargs)
    return _pilots[key]


def _close(env) -> None:
    try:
        env.close()
    except Exception:  # noqa: BLE001  (closing a broken env must not mask the episode's error)
        pass


def _drop_cached(env) -> None:
    for k, v in list(_envs.items()):
        if v is env:
            del _envs[k]
    _close(env)


@atexit.register
def close_cached() -> None:
    """Close every cached environment and forget cached pilots."""
    while _envs:
        _close(_envs.popitem()[1])
    _pilots.clear()


# --- the episode ---------------------------------------------------------------------------------


def _spec_fields(spec: EpisodeSpec) -> dict[str, Any]:
    from safeteleop_gym.worlds.families import family_of

    return {
        "key": spec.key,
        "pilot": spec.pilot,
        "shield": spec.shield,
        "world": spec.world,
        "faults": spec.faults,
        "seed": spec.seed,
        "pilot_seed": pilot_seed(spec.seed),
        "split": spec.split,
        "family": family_of(spec.world),
        "world_key": spec.world_key,
        "world_seed": None,
        "pilot_sha256": spec.pilot_sha256,
        "pilot_kwargs": spec.pilot_kwargs,
        "shield_kwargs": spec.shield_kwargs,
        "max_time_s": spec.max_time_s,
        "dt": spec.dt,
    }


def error_row(spec: EpisodeSpec, error: BaseException | str, tb: str = "", wall_time_s: float = 0.0) -> dict:
    """The row of an episode that failed: the spec, null metrics, the error and a traceback summary."""
    row = _spec_fields(spec)
    row.update(dict.fromkeys(METRIC_KEYS))
    text = error if isinstance(error, str) else f"{type(error).__name__}: {error}"
    row.update(wall_time_s=wall_time_s, error=text, traceback=tb)
    return row


def _traceback_summary(exc: BaseException) -> str:
    frames = traceback.extract_tb(exc.__traceback__)[-_TRACEBACK_FRAMES:]
    lines = [f"{f.filename}:{f.lineno} in {f.name}: {f.line or ''}".rstrip() for f in frames]
    return "\n".join([*lines, f"{type(exc).__name__}: {exc}"])


def fly(env, pilot, spec: EpisodeSpec, trace: dict | None = None) -> dict[str, Any]:
    """Fly one episode of ``spec`` with ``env`` and ``pilot``; return the metric fields.

    The env is reset with ``spec.seed`` and the pilot with :func:`pilot_seed`. The loop stops at
    termination, truncation or ``spec.max_steps`` steps, whichever comes first. With ``trace`` (a
    dict), the ground-truth positions and threat levels of every step are appended to it.
    """
    obs, info = env.reset(seed=spec.seed)
    world = getattr(env.unwrapped, "world", None)
    if spec.world_key is not None and world is not None and world.key != spec.world_key:
        raise RuntimeError(
            f"world: the env flies world {world.key}, the benchmark planned {spec.world_key} "
            f"({spec.world}, {spec.split} seed {spec.seed})"
        )
    pilot.reset(seed=pilot_seed(spec.seed))
    dt = float(env.unwrapped.dt)
    stats = EpisodeStats(dt)
    stats.reset(info)
    if trace is not None:
        trace.setdefault("positions", []).append(np.asarray(info.get("position", np.full(3, np.nan)), float))
        trace.setdefault("levels", []).append("none")
        # Where the shield's map frame sits in the world: a SLAM map starts at the pose it is given.
        holder = _map_holder(env)
        pose = getattr(holder, "pose", None)
        if callable(pose):
            trace["map_offset"] = trace["positions"][0] - np.asarray(pose(), dtype=np.float64)
    while True:
        action = pilot.act(obs, info)
        obs, _reward, terminated, truncated, info = env.step(action)
        stop = terminated or truncated or stats.steps + 1 >= spec.max_steps
        stats.step(info, terminated, truncated or stop)
        if trace is not None:
            trace["positions"].append(np.asarray(info.get("position", np.full(3, np.nan)), float))
            trace["levels"].append(str((info.get("shield") or {}).get("level", "none")))
        if stop:
            return {**stats.metrics(), "world_seed": getattr(env.unwrapped, "world_seed", None)}


def run_episode(
    spec: EpisodeSpec | Mapping,
    *,
    reuse: bool = True,
    env_factory: Callable[[EpisodeSpec], Any] | None = None,
    pilot_factory: Callable[[str], Any] | None = None,
) -> dict[str, Any]:
    """Fly one episode and return its row (see the module docstring); never raises.

    Parameters
    ----------
    spec : EpisodeSpec or dict of its fields
    reuse : bool
        Reuse this process's environment for the same (world, shield, faults, time limit) and
        pilot object for the same name between episodes (resetting both with the episode's seed;
        an episode depends on its spec only). An environment whose episode raised is discarded.
    env_factory, pilot_factory : callables, optional
        Build the environment from the spec and the pilot from its name instead of
        :func:`make_env` and :func:`make_pilot` (studies with custom envs; tests). Not cached.
    """
    t0, cpu0 = time.perf_counter(), time.process_time()
    if not isinstance(spec, EpisodeSpec):
        spec = EpisodeSpec(**spec)
    env = None
    if env_factory is not None or pilot_factory is not None:
        reuse = False
    try:
        env = env_factory(spec) if env_factory is not None else _env_for(spec, reuse)
        pilot = pilot_factory(spec.pilot) if pilot_factory is not None else _pilot_for(spec, reuse)
        metrics = fly(env, pilot, spec)
    except Exception as e:  # noqa: BLE001  (every failure becomes a row; the sweep goes on)
        if env is not None:
            _drop_cached(env)
        _pilots.pop(spec.pilot + spec.pilot_kwargs, None)
        row = error_row(spec, e, _traceback_summary(e), time.perf_counter() - t0)
        row["cpu_time_s"] = time.process_time() - cpu0
        return row
    if not reuse:
        _close(env)
    row = _spec_fields(spec)
    row.update(metrics)
    row.update(wall_time_s=time.perf_counter() - t0, cpu_time_s=time.process_time() - cpu0, error=None)
    return row


def trace_episode(spec: EpisodeSpec) -> tuple[dict[str, Any], dict[str, Any]]:
    """Fly one episode in a fresh environment and keep what a trajectory plot needs.

    Returns
    -------
    row : dict
        The episode's metrics (as :func:`run_episode`, without timing).
    trace : dict
        ``positions`` (T, 3) ground truth, m; ``levels`` (T,) threat level per step; ``world``
        the realised :class:`~safeteleop_gym.worlds.world.World` if the env exposes it; ``map``
        the shield's :class:`~safeteleop_gym.OccupancyGrid` at the end of the flight, if any.
    """
    env = make_env(spec)
    try:
        trace: dict[str, Any] = {}
        row = fly(env, make_pilot(spec.pilot, spec.pilot_kwargs), spec, trace)
        trace["positions"] = np.array(trace["positions"], dtype=np.float64).reshape(-1, 3)
        trace["world"] = env.unwrapped.world
        grid = shield_map(env)
        offset = trace.get("map_offset")
        if grid is not None and offset is not None and np.all(np.isfinite(offset)):
            grid = type(grid)(grid.data, grid.origin + offset, grid.resolution)  # map frame -> world
        trace["map"] = grid
        return row, trace
    finally:
        _close(env)


def _find_attr(env, names: tuple[str, ...]):
    """The first attribute of ``names`` found on a wrapper in the chain, or None."""
    e = env
    while e is not None:
        for n in names:
            v = e.__dict__.get(n) if hasattr(e, "__dict__") else None
            if v is not None:
                return v
        e = getattr(e, "env", None)
    return None


def _map_holder(env):
    """The object that keeps the shield's map (the shield or its SLAM filter), or None."""
    shield = _find_attr(env, ("shield", "_shield"))
    for holder in (shield, getattr(shield, "slam", None), getattr(shield, "fastslam", None)):
        if callable(getattr(holder, "map_classes", None)):
            return holder
    return None


def shield_map(env):
    """The shield's map (in its own frame) as an :class:`~safeteleop_gym.OccupancyGrid`, if any."""
    from safeteleop_gym.occupancy_grid import OccupancyGrid

    holder = _map_holder(env)
    if holder is None:
        return None
    try:
        grid = holder.map_classes()
    except Exception:  # noqa: BLE001  (a plot without a map is still a plot)
        return None
    return grid if isinstance(grid, OccupancyGrid) else None
