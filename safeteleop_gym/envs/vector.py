"""``QuadrotorVectorEnv``: N quadrotor envs stepped by worker processes through shared memory.

The vector env that ``gymnasium.make_vec("SafeTeleop/Quadrotor-v0", num_envs=N)`` builds (the id's
``vector_entry_point``). Gymnasium's generic ``AsyncVectorEnv`` pickles every step's ``info`` (a
``SensorFrame`` and, with a shield, 18 more entries) through a pipe and merges it key by key in
the calling process, which then does as much work per step as a worker; this one does not:

* every sub-env's step (observation, reward, flags and the numeric leaves of ``info``) is written
  by its worker into one shared-memory record (:class:`~safeteleop_gym.envs.step_record.StepRecord`);
  the caller copies the records once per step and reads every field as an array;
* a step crosses no pipe: the caller releases a worker's ``go`` semaphore, the worker its
  ``done`` one (actions and rows are in shared memory); a semaphore that is free is taken without
  a system call, so a round trip takes ~1 us where the pipe's took ~30 us (a pickled message each
  way, each read by two system calls, and ~5 us per ``poll`` while waiting). The pipe carries only
  what has a payload: ``reset``, ``call``, ``close``, errors, and ``info="full"``'s other leaves;
* the calling process steps the first group of sub-envs itself while the workers step theirs,
  so ``workers`` processes use ``workers`` cores and none waits idle for the others' results;
  it builds the step's ``info`` (views into rows still to be copied) while it waits for them;
* a process that waits for the other side polls its semaphore for up to ``spin`` seconds before
  it blocks: a process that sleeps for every step gives its core away and wakes late and cold.
  The poll shortens itself, to none, while waits outlast it (more busy processes than cores:
  the poll would take a core the other side needs) and grows back once waits are short.

Episodes are those of ``num_envs`` single envs: sub-env ``i`` of ``reset(seed=s)`` is seeded
``s + i`` (Gymnasium's convention), and it autoresets in Gymnasium's default ``next_step`` mode
(the step after an episode ends resets that sub-env, with reward 0 and both flags False).
"""

from __future__ import annotations

import multiprocessing
import os
import pickle
import time
import traceback
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from safeteleop_gym.envs.step_record import StepRecord, merge_others
from safeteleop_gym.errors import ActionError, ConfigError
from safeteleop_gym.validation import in_range, show

INFO_MODES = ("numeric", "full")
SPIN = 0.002  # s a waiting process polls before it blocks (a step is ~1-2 ms; see docs/performance.md)
LIVENESS = 0.2  # s between checks, while blocked on a semaphore, that the other side still lives
_WORKER_DIED = "QuadrotorVectorEnv: a worker process died; close and rebuild the env"
# A worker's two control words (shared memory, written before the semaphore is released, read
# after it is taken: the semaphore orders them): [0] the command, [1] how the answer comes.
_COMMAND, _ANSWER = 0, 1
_STEP = 1  # command: step (the actions are in shared memory); answer: rows written, nothing else
_PIPE = 2  # command or answer: read it from the pipe


class _SubEnvs:
    """The sub-envs one process steps: sub-envs ``start .. start + len(envs)`` of the vector env."""

    def __init__(self, envs: list[gym.Env], start: int, record: StepRecord, records, actions, full: bool):
        self.envs = envs
        self.start = start
        self.record = record
        self.records = records
        self.actions = actions
        self.full = full
        self.autoreset = [False] * len(envs)

    def _write(self, j: int, obs, reward, terminated, truncated, info) -> list | None:
        i = self.start + j
        self.record.write(self.records, i, obs, reward, terminated, truncated, info)
        self.autoreset[j] = bool(terminated or truncated)
        return self.record.others(info) if self.full else None

    def step(self) -> list:
        others = []
        for j, env in enumerate(self.envs):
            if self.autoreset[j]:
                obs, info = env.reset()
                others.append(self._write(j, obs, 0.0, False, False, info))
            else:
                obs, reward, terminated, truncated, info = env.step(self.actions[self.start + j])
                others.append(self._write(j, obs, reward, terminated, truncated, info))
        return others

    def reset(self, seeds: Sequence[int | None], options: dict | None, mask: Sequence[bool]) -> list:
        others = []
        for j, env in enumerate(self.envs):
            i = self.start + j
            if not mask[i]:
                others.append(None)
                continue
            obs, info = env.reset(seed=seeds[i], options=options)
            # A reset sub-env reports no reward and no end; only its mask bit is set.
            others.append(self._write(j, obs, 0.0, False, False, info))
        return others

    def call(self, name: str, args: tuple, kwargs: dict) -> list:
        results = []
        for env in self.envs:
            attr = env.get_wrapper_attr(name)
            results.append(attr(*args, **kwargs) if callable(attr) else attr)
        return results

    def close(self) -> None:
        for env in self.envs:
            env.close()


def _worker(
    conn,
    go,
    done,
    control,
    buffer,
    record: StepRecord,
    num_envs: int,
    start: int,
    count: int,
    env_kwargs: dict,
    full: bool,
    spin: float,
):
    """A worker process: build its sub-envs, then answer the caller's commands until ``close``.

    Each command starts with ``go`` released and ends with ``done`` released; a step (the common
    case) sends nothing through ``conn`` unless ``full`` asks for the non-numeric leaves.
    """
    from safeteleop_gym.envs.factory import make_env

    parent = os.getppid()

    def caller_alive() -> None:
        # A caller that died (killed, so it never sent "close") leaves this process to init.
        if os.getppid() != parent:
            raise EOFError

    def answer(status: str, payload: Any) -> None:
        # ``done`` first, then the message: one larger than the pipe's buffer (a rendered frame)
        # is sent while the caller reads it.
        control[_ANSWER] = _PIPE
        done.release()
        conn.send((status, payload))

    envs: list[gym.Env] = []
    try:
        for _ in range(count):
            envs.append(make_env(**env_kwargs))
        records = record.view(buffer, num_envs)
        actions = _actions_view(buffer, record, num_envs)
        group = _SubEnvs(envs, start, record, records, actions, full)
        waiter = _Waiter(go, spin, caller_alive)
        answer("ok", None)
    except BaseException as e:
        answer("error", _portable(e))
        for env in envs:
            env.close()
        return
    try:
        while True:
            waiter.acquire()
            command, *args = ("step",) if control[_COMMAND] == _STEP else conn.recv()
            if command == "close":
                break
            try:
                if command == "step":
                    result = group.step()
                    if not full:  # the rows say it all
                        control[_ANSWER] = _STEP
                        done.release()
                        continue
                elif command == "reset":
                    result = group.reset(*args)
                else:  # "call"
                    result = group.call(*args)
                answer("ok", result)
            except Exception as e:
                answer("error", _portable(e))
    except (EOFError, KeyboardInterrupt, BrokenPipeError):
        pass
    finally:
        group.close()
        conn.close()


class _Waiter:
    """Takes one semaphore: polls it for up to ``budget`` seconds, then blocks; adapts the budget.

    Polling a semaphore is a memory read (no system call), so a poll reacts within a microsecond
    where a process that sleeps gives its core away and wakes late and cold. It pays only when
    the other side answers within the poll. When it does not, on a machine with more busy
    processes than cores, the other side is waiting for a core, perhaps the one spent polling
    (a fixed 2 ms poll then cut two processes to 0.16x one env). So a wait that outlasts
    ``spin`` (polled, then blocked) halves the budget, to 0 below ``FLOOR``; a wait that ends
    within ``spin`` doubles it (from ``FLOOR``), up to ``spin``. While blocked, ``alive()`` is
    called every ``LIVENESS`` seconds and raises if the other side is gone (a process that died
    never releases).
    """

    FLOOR = 20e-6

    def __init__(self, semaphore, spin: float, alive) -> None:
        self.semaphore = semaphore
        self.spin = spin
        self.budget = spin
        self.alive = alive

    def acquire(self) -> None:
        semaphore = self.semaphore
        if semaphore.acquire(False):
            return
        start = time.perf_counter()
        if self.budget > 0.0:
            deadline = start + self.budget
            while time.perf_counter() < deadline:
                if semaphore.acquire(False):
                    self.budget = min(self.spin, 2.0 * self.budget)
                    return
        while not semaphore.acquire(True, LIVENESS):
            self.alive()
        if time.perf_counter() - start < self.spin:  # a poll long enough would have caught it
            self.budget = min(self.spin, max(self.FLOOR, 2.0 * self.budget))
        else:
            self.budget = self.budget / 2.0 if self.budget >= 2.0 * self.FLOOR else 0.0


def _portable(e: BaseException) -> BaseException:
    """``e`` if it pickles, else a RuntimeError carrying its text and traceback."""
    try:
        pickle.dumps(e)
        return e
    except Exception:
        return RuntimeError(f"{type(e).__name__}: {e}\n{traceback.format_exc()}")


def _actions_view(buffer, record: StepRecord, num_envs: int) -> np.ndarray:
    """The (num_envs, 4) float64 actions, after the records in ``buffer``."""
    offset = num_envs * record.itemsize
    return np.frombuffer(buffer, dtype=np.float64, count=4 * num_envs, offset=offset).reshape(num_envs, 4)


def _split(num_envs: int, groups: int) -> list[tuple[int, int]]:
    """(start, count) of ``groups`` contiguous groups of sub-envs, sizes as even as possible.

    The larger groups come last: the first is the calling process's, which also does the serial
    work of every step (the actions, the copy of the rows, the info).
    """
    base, extra = divmod(num_envs, groups)
    out, start = [], 0
    for g in range(groups):
        count = base + (1 if g >= groups - extra else 0)
        out.append((start, count))
        start += count
    return out


class _Link:
    """The caller's end of one worker: its pipe, its two semaphores and control words, its process."""

    def __init__(self, conn, go, done, control, count: int, spin: float) -> None:
        self.conn = conn
        self.go = go
        self.done = done
        self.waiter = _Waiter(done, spin, self._alive)
        self.control = control
        self.count = count
        self.process = None
        self._empty = [None] * count  # a step's answer when the rows say it all (info="numeric")

    def send(self, payload: bytes | None) -> None:
        """Start a step (``payload`` None: nothing crosses the pipe) or a pickled command.

        ``go`` is released before the command is written: the worker reads while it is written,
        so a command longer than the pipe's buffer cannot block both sides.
        """
        if payload is None:
            self.control[_COMMAND] = _STEP
            self.go.release()
        else:
            self.control[_COMMAND] = _PIPE
            self.go.release()
            self.conn.send_bytes(payload)

    def receive(self) -> tuple[str, Any]:
        """The worker's ``(status, payload)`` once it releases ``done``; EOFError if it died."""
        self.waiter.acquire()
        if self.control[_ANSWER] == _STEP:
            return "ok", list(self._empty)
        return self.conn.recv()

    def _alive(self) -> None:
        if self.process is None or not self.process.is_alive():
            raise EOFError


class QuadrotorVectorEnv(VectorEnv):
    """``num_envs`` ``SafeTeleop/Quadrotor-v0`` envs stepped in ``workers`` processes, shared memory between.

    Build it with ``gymnasium.make_vec("SafeTeleop/Quadrotor-v0", num_envs=N, **env_kwargs)``
    (the id's ``vector_entry_point``), or directly.

    Parameters
    ----------
    num_envs : int
        Sub-envs.
    workers : int, optional
        Processes that step them, the calling process included (it steps the first group).
        Default: one per core, at most ``num_envs``. ``1`` steps every sub-env in the calling
        process, one after the other (no processes started).
    info : {"numeric", "full"}
        ``"numeric"`` (default): ``info`` holds every numeric entry of the sub-envs' infos
        (``collision``, ``cost``, ``position``, the shield's ``overridden``, ``ttc``, ...), read
        from shared memory. ``"full"``: also the others (``info["sensors"]``, the shield's
        ``level`` and ``cell``), pickled through the pipe each step as Gymnasium's vector envs do.
        Either way a key is merged as Gymnasium merges it: ``info[key]`` over the sub-envs and the
        mask ``info["_key"]``.
    context : str, optional
        The ``multiprocessing`` start method of the workers (default: the platform's).
    spin : float
        The longest a process waiting for the other side (the caller for a worker's step, a
        worker for the next command) polls before it blocks (default ``SPIN``, 2 ms). Polling
        keeps both cores busy and warm between steps. Each waiting process halves its poll after
        a wait that outlasted ``spin`` and doubles it after one that did not, so on a machine
        whose cores other jobs hold the poll falls to none by itself; ``0`` never polls.
    **env_kwargs
        The arguments of ``gymnasium.make("SafeTeleop/Quadrotor-v0", ...)`` for every sub-env
        (``world``, ``sensors``, ``shield`` by name, ``shield_kwargs``, ...); not ``record``.
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": ["rgb_array"]}

    def __init__(
        self,
        num_envs: int = 1,
        workers: int | None = None,
        info: str = "numeric",
        context: str | None = None,
        spin: float = SPIN,
        **env_kwargs: Any,
    ) -> None:
        from safeteleop_gym.envs.factory import make_env

        self.closed = True  # until every process is up: close() then has nothing to do
        if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
            raise ConfigError(f"num_envs: must be a positive integer, got {show(num_envs)}")
        if workers is None:
            workers = min(num_envs, os.cpu_count() or 1)
        if isinstance(workers, bool) or not isinstance(workers, int) or not 1 <= workers <= num_envs:
            raise ConfigError(f"workers: must be an integer in 1..num_envs={num_envs}, got {show(workers)}")
        if info not in INFO_MODES:
            raise ConfigError(f"info: must be one of {', '.join(INFO_MODES)}, got {show(info)}")
        spin = in_range("spin", spin, 0.0, 1.0)
        if env_kwargs.get("record") is not None:
            raise ConfigError(
                "record: one flight log cannot hold several envs; record single envs, or use "
                "vectorization_mode='sync' with a wrapper per env"
            )
        shield = env_kwargs.get("shield")
        if shield is not None and not isinstance(shield, str):
            raise ConfigError(
                f"shield: a vector env needs a registered shield name (each sub-env builds its own), "
                f"got {show(shield)}"
            )
        if env_kwargs.get("render_mode") not in (None, "rgb_array"):
            raise ConfigError(
                f"render_mode: a vector env renders 'rgb_array' only, got {show(env_kwargs['render_mode'])}"
            )
        self.num_envs = num_envs
        self.workers = workers
        self.info_mode = info
        self.spin = spin
        self.render_mode = env_kwargs.get("render_mode")
        self._env_kwargs = dict(env_kwargs)
        groups = _split(num_envs, workers)

        local_envs = [make_env(**env_kwargs) for _ in range(groups[0][1])]
        self.processes: list = []
        self._links: list[_Link] = []
        try:
            first = local_envs[0]
            self.single_observation_space = first.observation_space
            self.single_action_space = first.action_space
            self.observation_space = batch_space(self.single_observation_space, num_envs)
            self.action_space = batch_space(self.single_action_space, num_envs)
            _, sample = first.reset()
            self.record = StepRecord(self.single_observation_space, sample)
            size = num_envs * self.record.itemsize + 4 * num_envs * 8
            ctx = multiprocessing.get_context(context)
            self._buffer = ctx.RawArray("b", size)
            self._records = self.record.view(self._buffer, num_envs)
            self._raw = self._records.view(np.uint8)  # the same rows as bytes, for the copy of each step
            self._actions = _actions_view(self._buffer, self.record, num_envs)
            self._local = _SubEnvs(local_envs, 0, self.record, self._records, self._actions, info == "full")
            for start, count in groups[1:]:
                parent, child = ctx.Pipe()
                link = _Link(parent, ctx.Semaphore(0), ctx.Semaphore(0), ctx.RawArray("i", 2), count, spin)
                process = ctx.Process(
                    target=_worker,
                    args=(
                        child,
                        link.go,
                        link.done,
                        link.control,
                        self._buffer,
                        self.record,
                        num_envs,
                        start,
                        count,
                        env_kwargs,
                        info == "full",
                        self.spin,
                    ),
                    name=f"QuadrotorVectorEnv-{start}",
                    daemon=True,
                )
                process.start()
                child.close()
                link.process = process
                self.processes.append(process)
                self._links.append(link)
            self.closed = False
            self._receive_all()
        except BaseException:
            self.closed = False
            self.close()
            for env in local_envs:
                env.close()
            raise

    # --- gymnasium.vector.VectorEnv API ----------------------------------------------------------

    def reset(self, *, seed: int | Sequence[int | None] | None = None, options: dict[str, Any] | None = None):
        """Reset every sub-env (or ``options["reset_mask"]``'s); seed ``s`` gives sub-env ``i`` ``s + i``."""
        if seed is None:
            seeds: list[int | None] = [None] * self.num_envs
        elif isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            seeds = [int(seed) + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(
                    f"seed: a list of seeds must have num_envs={self.num_envs} entries, got {len(seeds)}"
                )
        options = dict(options) if options else {}
        mask = options.pop("reset_mask", None)
        if mask is None:
            mask = np.ones(self.num_envs, dtype=np.bool_)
        elif not isinstance(mask, np.ndarray) or mask.dtype != np.bool_ or mask.shape != (self.num_envs,):
            raise ValueError(
                f"options['reset_mask']: must be a bool array of shape ({self.num_envs},), got {show(mask)}"
            )
        elif not mask.any():
            raise ValueError("options['reset_mask']: must select at least one sub-env")
        mask_list = mask.tolist()
        others = self._run(
            ("reset", seeds, options or None, mask_list),
            lambda: self._local.reset(seeds, options or None, mask_list),
        )
        snapshot = self._snapshot()
        whole = bool(mask.all())
        info = self.record.gather(snapshot if whole else snapshot[mask])
        if not whole:
            info = self._widen(info, mask)
        if self.info_mode == "full":
            merge_others(info, others, self.num_envs)
        return np.ascontiguousarray(snapshot["obs"]), info

    def step(self, actions):
        """Step every sub-env with its row of ``actions`` (num_envs, 4); ended sub-envs reset instead."""
        a = np.asarray(actions)
        if a.shape != (self.num_envs, 4):
            raise ActionError(f"actions: expected shape ({self.num_envs}, 4), got {a.shape}")
        try:
            self._actions[:] = a
        except (TypeError, ValueError):
            raise ActionError(f"actions: expected numbers, got dtype {a.dtype}") from None
        if not np.isfinite(self._actions).all():
            bad = sorted(set(np.argwhere(~np.isfinite(self._actions))[:, 0].tolist()))
            raise ActionError(f"actions: must be finite, got {a.tolist()} (sub-envs {bad})")
        self._send(None)
        try:
            others = self._local.step()
            # While the workers finish: the step's private rows, and its info as views into them
            # for the usual case (every sub-env reported every leaf; checked once the rows are in).
            rows = np.empty(self._raw.shape, dtype=np.uint8)
            snapshot = rows.view(self.record.dtype)
            info = self.record.views(snapshot)
        finally:
            remote = self._receive_all()
        rows[:] = self._raw  # one memory copy; the workers overwrite theirs
        if not snapshot["present"].all():
            info = self.record.gather(snapshot)
        if self.info_mode == "full":
            for part in remote:
                others += part
            merge_others(info, others, self.num_envs)
        terminated = np.ascontiguousarray(snapshot["terminated"])
        truncated = np.ascontiguousarray(snapshot["truncated"])
        return (
            np.ascontiguousarray(snapshot["obs"]),
            np.ascontiguousarray(snapshot["reward"]),
            terminated,
            truncated,
            info,
        )

    def render(self) -> tuple | None:
        """Each sub-env's ``rgb_array`` frame (None without ``render_mode="rgb_array"``)."""
        if self.render_mode is None:
            return None
        return tuple(self.call("render"))

    def call(self, name: str, *args: Any, **kwargs: Any) -> tuple:
        """Call method ``name`` (or read attribute ``name``) of every sub-env; the results in order."""
        results = self._run(("call", name, args, kwargs), lambda: self._local.call(name, args, kwargs))
        return tuple(results)

    def close_extras(self, **kwargs: Any) -> None:
        for link in self._links:
            try:
                link.send(pickle.dumps(("close",)))
            except (OSError, BrokenPipeError):
                pass
        for process in self.processes:
            process.join(timeout=5)
            if process.is_alive():
                process.terminate()
                process.join(timeout=1)
        for link in self._links:
            link.conn.close()
        self._links = []
        self.processes = []
        local = getattr(self, "_local", None)
        if local is not None:
            local.close()

    # --- internals -------------------------------------------------------------------------------

    def _run(self, message: tuple, local) -> list:
        """Send ``message`` to every worker, run ``local`` meanwhile, gather the results in sub-env order."""
        self._send(pickle.dumps(message))
        try:
            results = list(local())
        finally:
            remote = self._receive_all()
        for part in remote:
            results += part
        return results

    def _send(self, payload: bytes | None) -> None:
        """Start every worker on a step (``payload`` None) or on the pickled command ``payload``."""
        if self.closed:
            raise RuntimeError("QuadrotorVectorEnv: the env is closed")
        try:
            for link in self._links:
                link.send(payload)
        except (BrokenPipeError, ConnectionResetError):
            raise RuntimeError(_WORKER_DIED) from None

    def _receive_all(self) -> list:
        """Every worker's answer; the first error is raised once all have answered."""
        answers, error = [], None
        for link in self._links:
            try:
                status, payload = link.receive()
            except EOFError:
                status, payload = "error", RuntimeError(_WORKER_DIED)
            if status == "error" and error is None:
                error = payload
            answers.append(payload if status == "ok" else None)
        if error is not None:
            raise error
        return answers

    def _snapshot(self) -> np.ndarray:
        """A private copy of every sub-env's record (one memory copy; the workers overwrite theirs)."""
        return self._raw.copy().view(self.record.dtype)

    def _widen(self, info: dict, mask: np.ndarray) -> dict:
        """``info`` of the masked sub-envs spread back over all of them (zeros and mask False elsewhere)."""
        out: dict = {}
        for key, value in info.items():
            if isinstance(value, dict):
                out[key] = self._widen(value, mask)
                continue
            full = np.zeros((self.num_envs, *value.shape[1:]), dtype=value.dtype)
            full[mask] = value
            out[key] = full
        return out

    @property
    def local_envs(self) -> list[gym.Env]:
        """The sub-envs the calling process steps itself (the first group)."""
        return list(self._local.envs)

    def __del__(self) -> None:
        if not getattr(self, "closed", True):
            self.close()

    def __repr__(self) -> str:
        return (
            f"QuadrotorVectorEnv(num_envs={self.num_envs}, workers={self.workers}, info={self.info_mode!r})"
        )


__all__ = ["INFO_MODES", "SPIN", "QuadrotorVectorEnv"]
