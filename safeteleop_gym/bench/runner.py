"""Where episodes run: in this process, in local worker processes, or on Ray.

Every runner has one method, ``run(specs, fn)``, a generator that yields one row per spec as
episodes finish (in completion order, not submission order). The caller writes rows as they come,
so a run cut short keeps everything that finished. ``fn`` is the episode function
(:func:`safeteleop_gym.bench.episode.run_episode` unless a test injects another); it must be a
module-level function so it can be sent to another process.

Local processes (:class:`ProcessRunner`) use the ``forkserver`` start method (``spawn`` where there is
none): PyBullet clients and numba's threading layer do not survive ``fork``. Each worker is sent one
episode at a time and the next as soon as it answers, so no worker idles while work remains and
no static chunk can leave one core with the long episodes. A worker that dies (a segfault in native
code, the OOM killer) or overruns ``episode_timeout`` turns its episode into an error row and is
replaced.

Ray (:class:`RayRunner`) runs the same function as Ray tasks, on a fresh local instance
(``address=None``) or on a running cluster (``address="ray://host:10001"`` or ``"auto"``).
"""

from __future__ import annotations

import collections
import multiprocessing as mp
import os
import re
import signal
import sys
import time
import traceback
from collections.abc import Callable, Iterator, Sequence
from multiprocessing.connection import wait
from typing import Any, Protocol

from safeteleop_gym.bench.episode import error_row
from safeteleop_gym.bench.matrix import EpisodeSpec
from safeteleop_gym.bench.row_schema import check_row, plain
from safeteleop_gym.errors import BackendError, ConfigError, DependencyNotInstalled

EpisodeFn = Callable[[EpisodeSpec], dict]


class Runner(Protocol):
    """Runs episodes and yields their rows as they finish."""

    def run(self, specs: Sequence[EpisodeSpec], fn: EpisodeFn) -> Iterator[dict]:
        """Yield one row per spec, in completion order."""
        ...


def call_safely(fn: EpisodeFn, spec: EpisodeSpec) -> dict:
    """``fn(spec)`` as plain JSON values, with any exception, or a row that fails its checks
    (:func:`~safeteleop_gym.bench.row_schema.check_row`, or another episode's key), turned into
    an error row."""
    t0 = time.perf_counter()
    try:
        row = plain(fn(spec))
    except Exception as e:  # noqa: BLE001  (an episode function should not raise; if it does, a row)
        tb = "".join(traceback.format_exception(type(e), e, e.__traceback__, limit=-6))
        return error_row(spec, e, tb, time.perf_counter() - t0)
    try:
        check_row(row, need_checksum=False)
        if row["key"] != spec.key:
            raise ValueError(f"key: {row['key']!r} is another episode's (expected {spec.key!r})")
    except ValueError as e:
        return error_row(spec, f"RowError: the episode function returned a row that fails its checks: {e}")
    return row


class InlineRunner:
    """Runs every episode in this process, one after another (debugging, ``--workers 0``)."""

    def run(self, specs: Sequence[EpisodeSpec], fn: EpisodeFn) -> Iterator[dict]:
        for spec in specs:
            yield call_safely(fn, spec)


#: Thread pools each worker may start: one episode per core, so one thread per worker (as Ray
#: does for its one-CPU tasks; a torch pilot or numba would otherwise oversubscribe the cores).
_ONE_THREAD = {
    "OMP_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
    "NUMBA_NUM_THREADS": "1",
}


def _worker_main(conn, fn: EpisodeFn) -> None:
    # Ctrl-C reaches the whole process group; the parent decides, and terminates workers itself.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    for name, value in _ONE_THREAD.items():  # read by torch and numba when a pilot or env loads them
        os.environ.setdefault(name, value)
    while True:
        try:
            spec = conn.recv()
        except EOFError:
            return
        if spec is None:
            return
        conn.send(call_safely(fn, spec))


class _Worker:
    def __init__(self, ctx, fn: EpisodeFn) -> None:
        self.conn, child = ctx.Pipe()
        self.proc = ctx.Process(target=_worker_main, args=(child, fn), daemon=True)
        self.proc.start()
        child.close()
        self.spec: EpisodeSpec | None = None
        self.started = 0.0

    def give(self, spec: EpisodeSpec) -> None:
        self.spec, self.started = spec, time.monotonic()
        self.conn.send(spec)

    def stop(self, timeout: float = 5.0) -> None:
        try:
            self.conn.send(None)
        except (BrokenPipeError, OSError):
            pass
        self.proc.join(timeout)
        if self.proc.is_alive():
            self.kill()
        self.conn.close()

    def kill(self) -> None:
        self.proc.kill()
        self.proc.join()


class ProcessRunner:
    """Episodes in ``workers`` local processes.

    Parameters
    ----------
    workers : int
        Number of worker processes (at least 1; no more are started than there are episodes).
    start_method : str, optional
        ``"forkserver"`` (default on Linux) or ``"spawn"``. ``"fork"`` is refused: the parent may
        hold PyBullet or numba state that a forked child must not inherit.
    episode_timeout : float, optional
        Wall-clock seconds after which an episode is abandoned (its worker killed and replaced)
        and recorded as an error row. None: no limit.
    """

    def __init__(self, workers: int, start_method: str | None = None, episode_timeout: float | None = None):
        if int(workers) != workers or workers < 1:
            raise ConfigError(f"workers: expected a positive integer, got {workers!r}")
        if start_method is None:
            start_method = "forkserver" if "forkserver" in mp.get_all_start_methods() else "spawn"
        if start_method not in ("forkserver", "spawn"):
            raise ConfigError(f"start_method: expected 'forkserver' or 'spawn', got {start_method!r}")
        if episode_timeout is not None and not episode_timeout > 0:
            raise ConfigError(f"episode_timeout: expected positive seconds, got {episode_timeout!r}")
        self.workers = int(workers)
        self.start_method = start_method
        self.episode_timeout = episode_timeout

    def run(self, specs: Sequence[EpisodeSpec], fn: EpisodeFn) -> Iterator[dict]:
        pending = collections.deque(specs)
        if not pending:
            return
        ctx = mp.get_context(self.start_method)
        pool = [_Worker(ctx, fn) for _ in range(min(self.workers, len(pending)))]
        try:
            for w in pool:
                w.give(pending.popleft())
            while any(w.spec is not None for w in pool):
                busy = [w for w in pool if w.spec is not None]
                timeout = None
                if self.episode_timeout is not None:
                    now = time.monotonic()
                    timeout = max(0.0, min(w.started + self.episode_timeout - now for w in busy))
                ready = set(wait([w.conn for w in busy] + [w.proc.sentinel for w in busy], timeout))
                for i, w in enumerate(pool):
                    if w.spec is None:
                        continue
                    row = None
                    if w.conn in ready or w.proc.sentinel in ready:
                        try:
                            row = w.conn.recv() if w.conn.poll() else None
                        except (EOFError, OSError):  # the pipe closed: the worker is exiting
                            row = None
                            w.proc.join(5.0)
                        if row is None and not w.proc.is_alive():
                            row = error_row(
                                w.spec,
                                f"WorkerDied: worker process exited with code "
                                f"{w.proc.exitcode} during the episode",
                            )
                            pool[i] = w = self._replace(ctx, fn, w)
                    elif self._overran(w):
                        row = error_row(
                            w.spec,
                            f"EpisodeTimeout: episode exceeded {self.episode_timeout:g} s of wall-clock time",
                            wall_time_s=time.monotonic() - w.started,
                        )
                        pool[i] = w = self._replace(ctx, fn, w)
                    if row is None:
                        continue
                    w.spec = None
                    if pending:
                        w.give(pending.popleft())
                    yield row
        finally:
            for w in pool:
                if w.spec is not None:  # abandoned mid-episode (interrupted): do not wait for it
                    w.kill()
                    w.conn.close()
                else:
                    w.stop()

    def _overran(self, w: _Worker) -> bool:
        return self.episode_timeout is not None and time.monotonic() - w.started > self.episode_timeout

    @staticmethod
    def _replace(ctx, fn: EpisodeFn, w: _Worker) -> _Worker:
        if w.proc.is_alive():
            w.kill()
        w.conn.close()
        return _Worker(ctx, fn)


def _strip_ansi(text: str) -> str:
    return re.sub(r"\x1b\[[0-9;]*m", "", text)


def _last_line(text: str) -> str:
    lines = [ln.strip() for ln in _strip_ansi(text).splitlines() if ln.strip()]
    return lines[-1] if lines else "unknown error"


CONNECT_TIMEOUT_S = 10.0
"""How long a cluster's address may take to accept a connection before ``--ray ADDRESS`` gives up
(Ray's own client waits minutes for a head that is not there)."""


def _check_reachable(address: str, timeout: float = CONNECT_TIMEOUT_S) -> None:
    """Raise BackendError unless something accepts a TCP connection at ``host:port`` of ``address``.

    ``"auto"`` (the cluster this machine's ``ray start`` recorded) is left to Ray.
    """
    import socket

    if address == "auto":
        return
    host, _, port = address.split("://", 1)[-1].rstrip("/").rpartition(":")
    if not host or not port.isdigit():
        raise BackendError(
            f"ray: {address!r} is not a cluster address; expected HOST:PORT, ray://HOST:PORT or auto"
        )
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=timeout).close()
    except OSError as e:
        reason = (
            f"no answer within {timeout:g} s"
            if isinstance(e, TimeoutError)
            else (e.strerror or str(e)).lower()
        )
        raise BackendError(
            f"ray: cannot connect to the cluster at {address!r} ({reason}); "
            "is `ray start --head` running there, and is the port right?"
        ) from None


def _ray_task(fn: EpisodeFn, spec: EpisodeSpec) -> dict:
    return call_safely(fn, spec)


class RayRunner:
    """Episodes as Ray tasks (one CPU each).

    Parameters
    ----------
    address : str, optional
        None starts a local Ray instance with ``workers`` CPUs and shuts it down afterwards; a
        cluster address (``"auto"``, ``"ray://head:10001"``, ``"10.0.0.1:6379"``) connects to it.
        On a cluster, the project's packages are shipped with the job (``runtime_env py_modules``)
        so workers run the driver's code; their dependencies must be installed on the nodes.
    workers : int, optional
        CPUs of a local instance (default: all of this machine's).
    max_in_flight : int, optional
        Tasks submitted ahead of results (default: twice the cluster's CPUs), which bounds the
        driver's memory on large sweeps.
    """

    def __init__(
        self, address: str | None = None, workers: int | None = None, max_in_flight: int | None = None
    ) -> None:
        self.address = address
        self.workers = workers
        self.max_in_flight = max_in_flight

    def _init(self, ray) -> bool:
        if ray.is_initialized():
            return False
        opts: dict[str, Any] = {"include_dashboard": False, "logging_level": "ERROR", "log_to_driver": False}
        if self.address is None:
            # Workers of a local instance see the driver's modules (an episode function defined
            # beside the driver's script, say), as local worker processes do.
            path = os.pathsep.join(p for p in sys.path if p and os.path.isdir(p))
            # address="local": always a new instance, never a cluster that happens to run here.
            ray.init(
                address="local",
                num_cpus=self.workers or os.cpu_count(),
                runtime_env={"env_vars": {"PYTHONPATH": path}},
                **opts,
            )
        else:
            import agents
            import safeteleop_gym
            import shields

            code = {"py_modules": [safeteleop_gym, shields, agents]}
            _check_reachable(self.address)
            try:
                ray.init(address=self.address, runtime_env=code, **opts)
            except Exception as e:  # noqa: BLE001  (ConnectionError, RuntimeError, auth: one clear message)
                raise BackendError(
                    f"ray: cannot connect to the cluster at {self.address!r}: {_last_line(str(e))}"
                ) from e
        return True

    def run(self, specs: Sequence[EpisodeSpec], fn: EpisodeFn) -> Iterator[dict]:
        try:
            import ray
        except ImportError as e:
            raise DependencyNotInstalled("--ray needs Ray: pip install 'safeteleop-gym[ray]'") from e
        pending = collections.deque(specs)
        if not pending:
            return
        started = self._init(ray)
        in_flight: dict[Any, EpisodeSpec] = {}
        try:
            task = ray.remote(num_cpus=1, max_retries=0)(_ray_task)
            limit = self.max_in_flight or max(2, 2 * int(ray.cluster_resources().get("CPU", 1)))
            fn_ref = ray.put(fn)
            while pending or in_flight:
                while pending and len(in_flight) < limit:
                    spec = pending.popleft()
                    in_flight[task.remote(fn_ref, spec)] = spec
                done, _ = ray.wait(list(in_flight), num_returns=1)
                for ref in done:
                    spec = in_flight.pop(ref)
                    try:
                        row = ray.get(ref)
                    except Exception as e:  # noqa: BLE001  (a lost worker or node: an error row)
                        row = error_row(spec, f"RayError: {_last_line(str(e))}", _strip_ansi(str(e)))
                    yield row
        finally:
            for ref in in_flight:
                ray.cancel(ref, force=True)
            if started:
                ray.shutdown()


def make_runner(
    workers: int,
    ray_address: str | None = None,
    *,
    use_ray: bool = False,
    episode_timeout: float | None = None,
) -> Runner:
    """The runner for the command line's ``--workers`` and ``--ray [ADDRESS]``.

    ``use_ray`` with ``ray_address=None`` is a local Ray instance of ``workers`` CPUs;
    ``workers == 0`` runs in this process.
    """
    if use_ray:
        return RayRunner(ray_address, workers=workers or None)
    if workers == 0:
        return InlineRunner()
    return ProcessRunner(workers, episode_timeout=episode_timeout)
