"""Start a genuine ArduCopter SITL flying in a project world, and stop it with its log.

:class:`ArduCopterSitl` does what one ``safeteleop sitl --autopilot ardupilot`` does:

1. makes a temporary working directory (the binary writes ``eeprom.bin`` and ``logs/`` there)
   with the parameter file of :func:`~safeteleop_gym.backends.ardupilot.parameters.copter_parameters`;
2. claims an ArduPilot instance number ``I`` by binding the JSON bridge to UDP ``9002 + 10 I``
   (the port ``arducopter -I I`` sends its servo packets to), so several run side by side;
3. starts the bridge (:class:`~safeteleop_gym.backends.ardupilot.bridge.JsonBridge`) and then
   ``arducopter -w --model JSON -I I --defaults copter.parm,safeteleop.parm --serial0 udpclient:...``:
   its ground-station port talks to the given MAVLink address (the env's ``udpin`` port);
4. :meth:`ArduCopterSitl.wait_ready` watches a second MAVLink port (TCP ``5762 + 10 I``) until the
   EKF reports an absolute position and the pre-arm checks pass; the boot runs at ``boot_speedup``
   (lock-step: the autopilot's clock follows the physics) and the flight at 1x, as the env flies
   in wall-clock time;
5. :meth:`ArduCopterSitl.stop` ends the autopilot and copies its dataflash log(s) to ``log_dir``.

The binary is looked for in this order: the ``binary`` argument, ``$SAFETELEOP_ARDUCOPTER``,
``arducopter`` on ``PATH``, ``shared/ardupilot/arducopter`` beside the repository (or beside
the folder that holds it: a work tree).
ArduPilot's own copter defaults (``copter.parm``) are read from beside the binary when present.
"""

from __future__ import annotations

import ctypes
import logging
import os
import shutil
import signal
import socket
import subprocess
import tempfile
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from safeteleop_gym import validation
from safeteleop_gym.backends.ardupilot.braking import GuidedBraking
from safeteleop_gym.backends.ardupilot.bridge import JsonBridge
from safeteleop_gym.backends.ardupilot.parameters import copter_parameters, write_parameter_file
from safeteleop_gym.backends.ardupilot.physics import MotorPhysics
from safeteleop_gym.errors import BackendError, ConfigError

log = logging.getLogger(__name__)

ENV_BINARY = "SAFETELEOP_ARDUCOPTER"
JSON_BASE_PORT = 9002
MONITOR_BASE_PORT = 5762
MAX_INSTANCES = 40
# EKF_STATUS_REPORT flags: attitude, horizontal and vertical velocity, relative and absolute
# horizontal position, absolute vertical position; and the two that must be clear.
EKF_READY = 1 | 2 | 4 | 8 | 16 | 32
EKF_CONST_POS_MODE = 128
EKF_UNINITIALIZED = 1024
MAV_SYS_STATUS_PREARM_CHECK = 0x10000000


try:  # loaded here: between fork and exec, loading a library could deadlock a threaded parent
    _LIBC = ctypes.CDLL(None, use_errno=True)
except OSError:  # pragma: no cover - no C library to ask
    _LIBC = None


def die_with_parent() -> None:
    """Have this process killed when its parent dies (Linux), so no autopilot is left over.

    Called in the autopilot's process between fork and exec, and by a child that hosts one. SIGKILL:
    an autopilot waiting in lock-step for a physics that is gone never gets to handle a SIGTERM.
    """
    if _LIBC is not None and hasattr(_LIBC, "prctl"):
        _LIBC.prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG


def find_binary(binary: str | os.PathLike | None = None) -> Path:
    """The ArduCopter SITL executable (search order in the module docstring).

    Raises
    ------
    BackendError
        If none is found, naming the places looked at.
    """
    tried = []
    candidates: list[str | os.PathLike | None] = [
        binary,
        os.environ.get(ENV_BINARY),
        shutil.which("arducopter"),
    ]
    repo = Path(__file__).resolve().parents[3]
    candidates += [d / "shared" / "ardupilot" / "arducopter" for d in list(repo.parents)[:2]]
    for c in candidates:
        if not c:
            continue
        p = Path(c).expanduser()
        tried.append(str(p))
        if p.is_file() and os.access(p, os.X_OK):
            return p.resolve()
    raise BackendError(
        f"no ArduCopter SITL binary found (tried {', '.join(tried)}); pass binary= or set ${ENV_BINARY}"
    )


def serial_device(url: str) -> str:
    """The ``arducopter --serial0`` device for a pymavlink address the autopilot should talk to.

    ``udpout:HOST:PORT`` (send to a ground station listening with ``udpin:HOST:PORT``) becomes
    ``udpclient:HOST:PORT``; ``tcp:PORT`` (ArduPilot serving TCP) passes through.
    """
    kind, _, rest = url.partition(":")
    if kind == "udpout" and rest.count(":") == 1:
        return f"udpclient:{rest}"
    if kind == "tcp" and rest.isdigit():
        return url
    raise ConfigError(f"mavlink: expected 'udpout:HOST:PORT' or 'tcp:PORT' for ArduPilot, got {url!r}")


class ArduCopterSitl:
    """ArduCopter SITL with the project's world as its physics (see the module docstring).

    Parameters
    ----------
    world, sensors, seed
        The world, the sensor suite (its sonars become rangefinders) and the sonar noise seed
        (:class:`~safeteleop_gym.backends.ardupilot.physics.MotorPhysics`).
    mavlink : str
        Where the autopilot's ground-station port talks: ``udpout:HOST:PORT`` or ``tcp:PORT``.
    binary : path, optional
        The ``arducopter`` executable (default: :func:`find_binary`).
    avoidance : bool
        ArduPilot's own obstacle avoidance on (``PRX1_TYPE 4``, ``AVOID_ENABLE 2``).
    avoid_margin, avoid_behave
        ``AVOID_MARGIN`` (m) and ``AVOID_BEHAVE`` (0 slide, 1 stop) with ``avoidance``.
    braking : GuidedBraking, optional
        GUIDED's acceleration and jerk limits and the stopping model (:attr:`braking`, for shields).
    parameters : mapping, optional
        Further ``{NAME: value}`` parameters, applied last.
    boot_speedup : float
        ``--speedup`` until :meth:`wait_ready` returns (then 1).
    physics_hz : int
        ``SIM_RATE_HZ``: physics ticks per simulated second.
    log_dir : path, optional
        Where :meth:`stop` copies the dataflash logs (``*.BIN``).
    """

    def __init__(
        self,
        world: Any = "paper-wall",
        sensors: Any = "paper-sim",
        *,
        mavlink: str = "udpout:127.0.0.1:14550",
        binary: str | os.PathLike | None = None,
        avoidance: bool = False,
        avoid_margin: float = 0.5,
        avoid_behave: int = 0,
        braking: GuidedBraking | None = None,
        parameters: Mapping[str, float] | None = None,
        boot_speedup: float = 4.0,
        physics_hz: int = 800,
        seed: int | None = 0,
        log_dir: str | os.PathLike | None = None,
    ) -> None:
        boot_speedup = validation.in_range("boot_speedup", boot_speedup, 1.0, 100.0)
        self.binary = find_binary(binary)
        self.serial0 = serial_device(mavlink)
        self.mavlink = mavlink
        self.physics = MotorPhysics(world, sensors, seed=seed)
        self.braking = (
            braking
            if braking is not None
            else GuidedBraking(
                hull_radius=self.physics.params.hull_radius, max_yaw_rate=self.physics.params.max_yaw_rate
            )
        )
        """The stopping model of the autopilot-flown vehicle: give it to a shield as ``vehicle``."""
        self.parameters = copter_parameters(
            self.physics.params,
            self.physics.layout,
            avoidance=avoidance,
            avoid_margin=avoid_margin,
            avoid_behave=avoid_behave,
            braking=self.braking,
            physics_hz=physics_hz,
        )
        self.parameters["MAV2_EXTRA3"] = 2  # EKF_STATUS_REPORT on the monitor port (SERIAL1)
        self.parameters["MAV2_EXT_STAT"] = 2  # SYS_STATUS (pre-arm health)
        self.parameters.update(parameters or {})
        self.boot_speedup = float(boot_speedup)
        self.log_dir = None if log_dir is None else Path(log_dir)
        self.instance: int | None = None
        self.bridge: JsonBridge | None = None
        self.workdir: Path | None = None
        self.process: subprocess.Popen | None = None
        self.logs: list[Path] = []
        """Dataflash logs copied to ``log_dir`` by :meth:`stop`."""
        self.status_texts: list[str] = []
        """STATUSTEXT messages seen on the monitor port while waiting for readiness."""
        self._monitor: Any = None
        self._tmp: tempfile.TemporaryDirectory | None = None

    # --- start -----------------------------------------------------------------------------------

    def _claim_instance(self) -> JsonBridge:
        for i in range(MAX_INSTANCES):
            try:
                bridge = JsonBridge(self.physics, port=JSON_BASE_PORT + 10 * i)
            except OSError:
                continue
            self.instance = i
            return bridge
        raise BackendError(
            f"no free ArduPilot instance: UDP ports {JSON_BASE_PORT}+10*0..{MAX_INSTANCES - 1} taken"
        )

    def start(self) -> ArduCopterSitl:
        """Write the parameters, start the bridge and the autopilot (returns at once)."""
        if self.process is not None:
            raise BackendError("the SITL is already started")
        self._tmp = tempfile.TemporaryDirectory(prefix="safeteleop-arducopter-")
        self.workdir = Path(self._tmp.name)
        ours = write_parameter_file(self.workdir / "safeteleop.parm", self.parameters)
        defaults = [str(ours)]
        copter = self.binary.parent / "copter.parm"
        if copter.is_file():
            defaults.insert(0, str(copter))
        self.bridge = self._claim_instance().start()
        cmd = [
            str(self.binary), "-w", "--model", "JSON", "--speedup", f"{self.boot_speedup:g}",
            "--slave", "0", "-I", str(self.instance), "--defaults", ",".join(defaults),
            "--sim-address", "127.0.0.1", "--serial0", self.serial0,
        ]  # fmt: skip
        self._console = open(self.workdir / "arducopter.log", "wb")  # noqa: SIM115 - closed in stop()
        self.process = subprocess.Popen(
            cmd,
            cwd=self.workdir,
            stdout=self._console,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            preexec_fn=die_with_parent,
        )
        log.info("arducopter -I %d started in %s", self.instance, self.workdir)
        return self

    @property
    def monitor_url(self) -> str:
        """The pymavlink address of the autopilot's second MAVLink port (TCP ``5762 + 10 I``)."""
        if self.instance is None:
            raise BackendError("the SITL is not started")
        return f"tcp:127.0.0.1:{MONITOR_BASE_PORT + 10 * self.instance}"

    def _check_alive(self) -> None:
        if self.process is None or self.process.poll() is not None:
            tail = self.console_tail()
            raise BackendError(f"arducopter exited (code {self.process and self.process.returncode}): {tail}")

    def console_tail(self, lines: int = 8) -> str:
        """The last lines the autopilot printed."""
        if self.workdir is None:
            return ""
        path = self.workdir / "arducopter.log"
        try:
            text = path.read_text(errors="replace").strip().splitlines()
        except OSError:
            return ""
        return " | ".join(text[-lines:])

    def wait_ready(self, timeout: float = 120.0) -> float:
        """Block until the EKF has an absolute position and the pre-arm checks pass; then run at 1x.

        Returns the autopilot's (simulated) boot time in seconds.

        Raises
        ------
        BackendError
            If the autopilot dies or is not ready within ``timeout`` wall-clock seconds.
        """
        from safeteleop_gym.backends.mavlink import import_mavutil

        mavutil = import_mavutil()
        deadline = time.monotonic() + timeout
        port = MONITOR_BASE_PORT + 10 * (self.instance or 0)
        while True:  # the port opens a moment after the process starts
            self._check_alive()
            try:
                socket.create_connection(("127.0.0.1", port), timeout=0.5).close()
                break
            except OSError:
                if time.monotonic() > deadline:
                    raise BackendError(f"cannot reach the autopilot on {self.monitor_url}") from None
                time.sleep(0.2)
        if self._monitor is None:
            self._monitor = mavutil.mavlink_connection(
                self.monitor_url, source_system=254, source_component=191
            )
        ekf_ok = prearm_ok = False
        while not (ekf_ok and prearm_ok):
            self._check_alive()
            if time.monotonic() > deadline:
                raise BackendError(
                    f"ArduCopter not ready within {timeout:g} s (EKF ok: {ekf_ok}, pre-arm ok: {prearm_ok}); "
                    f"last messages: {self.status_texts[-3:]}"
                )
            msg = self._monitor.recv_match(
                type=["EKF_STATUS_REPORT", "SYS_STATUS", "STATUSTEXT"], blocking=True, timeout=0.5
            )
            if msg is None:
                continue
            kind = msg.get_type()
            if kind == "EKF_STATUS_REPORT":
                f = int(msg.flags)
                ekf_ok = f & EKF_READY == EKF_READY and not f & (EKF_CONST_POS_MODE | EKF_UNINITIALIZED)
            elif kind == "SYS_STATUS":
                prearm_ok = bool(msg.onboard_control_sensors_health & MAV_SYS_STATUS_PREARM_CHECK)
            else:
                self.status_texts.append(str(msg.text))
        if self.boot_speedup != 1.0:
            self.set_parameter("SIM_SPEEDUP", 1.0)
        return self.physics.t

    def set_parameter(self, name: str, value: float) -> None:
        """Set one autopilot parameter through the monitor port (no acknowledgement awaited)."""
        if self._monitor is None:
            raise BackendError("set_parameter: call wait_ready() first")
        self._monitor.mav.param_set_send(
            1,
            1,
            name.encode("ascii"),
            float(value),
            9,  # MAV_PARAM_TYPE_REAL32
        )

    # --- stop ------------------------------------------------------------------------------------

    def stop(self) -> dict[str, Any]:
        """End the autopilot and the bridge, keep the logs; returns the physics' ground-truth summary.

        The summary is :meth:`MotorPhysics.summary` plus ``"logs"`` (copied dataflash logs) and
        ``"instance"``. Idempotent.
        """
        if self.process is not None and self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait(timeout=5.0)
        if self._monitor is not None:
            try:
                self._monitor.close()
            except Exception:  # a dead socket is not an error here
                pass
            self._monitor = None
        if self.bridge is not None:
            self.bridge.stop()
        if self.workdir is not None and self.log_dir is not None and not self.logs:
            self.log_dir.mkdir(parents=True, exist_ok=True)
            console = self.workdir / "arducopter.log"
            if console.is_file():  # what the autopilot printed: boot, parameters, warnings
                shutil.copy2(console, self.log_dir / console.name)
            for src in sorted((self.workdir / "logs").glob("*.BIN")):
                dst = self.log_dir / src.name
                shutil.copy2(src, dst)
                self.logs.append(dst)
        if getattr(self, "_console", None) is not None:
            self._console.close()
            self._console = None
        summary = self.physics.summary()
        summary["instance"] = self.instance
        summary["logs"] = [str(p) for p in self.logs]
        return summary

    def close(self) -> None:
        """:meth:`stop`, then release the physics and the temporary directory."""
        self.stop()
        self.physics.close()
        if self._tmp is not None:
            self._tmp.cleanup()
            self._tmp = None

    def __enter__(self) -> ArduCopterSitl:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()
