"""``safeteleop sitl --autopilot ardupilot``: a genuine ArduCopter SITL flying in a project world.

The command starts :class:`~safeteleop_gym.backends.ardupilot.launcher.ArduCopterSitl`, waits until
the autopilot can arm (EKF position and pre-arm checks; about 40 s of simulated boot, run faster
than real time), prints ``sitl: ArduCopter ready ...`` on stderr and then serves in real time until
interrupted (or ``--duration`` seconds). Fly it with the env's MAVLink backend, for example::

    safeteleop sitl --autopilot ardupilot --world paper-wall --mavlink udpout:127.0.0.1:14550 &
    # gym.make(..., backend="mavlink",
    #          backend_kwargs={"url": "udpin:127.0.0.1:14550", "takeoff_altitude": 1.5},
    #          shield="fastslam", shield_kwargs={"vehicle": GuidedBraking()})

On SIGINT or SIGTERM it prints one JSON line on stdout: the physics' ground truth (``steps`` physics
ticks, ``sim_time_s``, ``collisions`` contacts begun, ``min_clearance_m``, ``final_position``) and
the autopilot's dataflash logs copied to ``--log-dir`` (``logs``).
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading
import time


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The ArduPilot options of ``safeteleop sitl`` (used with ``--autopilot ardupilot``)."""
    group = parser.add_argument_group("ArduPilot SITL (--autopilot ardupilot)")
    group.add_argument("--arducopter", metavar="PATH", help="the arducopter SITL binary (default: searched)")
    group.add_argument(
        "--avoidance",
        action="store_true",
        help="ArduPilot's own obstacle avoidance on (PRX1_TYPE 4 from the sonars, AVOID_ENABLE 2)",
    )
    group.add_argument("--avoid-margin", type=float, default=0.5, help="AVOID_MARGIN, m (default 0.5)")
    group.add_argument("--log-dir", metavar="DIR", help="copy the autopilot's dataflash logs here on exit")
    group.add_argument(
        "--boot-speedup", type=float, default=8.0, help="simulation speed-up until ready (default 8)"
    )
    group.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="an extra ArduPilot parameter (repeatable)",
    )


def _parameters(items: list[str]) -> dict[str, float]:
    from safeteleop_gym.errors import ConfigError

    out = {}
    for item in items:
        name, sep, value = item.partition("=")
        try:
            out[name.strip()] = float(value)
        except ValueError:
            sep = ""
        if not sep or not name.strip():
            raise ConfigError(f"param: expected NAME=VALUE with a number, got {item!r}")
    return out


def run(args: argparse.Namespace) -> int:
    """Serve ArduCopter SITL in the world until interrupted; print the ground-truth summary."""
    from safeteleop_gym.backends.ardupilot.launcher import ArduCopterSitl

    sitl = ArduCopterSitl(
        args.world,  # a preset, a file or JSON text: load_world reads each
        args.sensors,
        mavlink=args.mavlink,
        binary=args.arducopter,
        avoidance=args.avoidance,
        avoid_margin=args.avoid_margin,
        parameters=_parameters(args.param),
        boot_speedup=args.boot_speedup,
        seed=args.seed,
        log_dir=args.log_dir,
    )
    stop = threading.Event()

    def _stop(signum, frame):  # noqa: ARG001 - signal handler signature
        stop.set()

    signal.signal(signal.SIGTERM, _stop)
    signal.signal(signal.SIGINT, _stop)
    try:
        sitl.start()
        print(
            f"sitl: ArduCopter instance {sitl.instance} booting in {args.world}", file=sys.stderr, flush=True
        )
        boot = sitl.wait_ready()
        print(
            f"sitl: ArduCopter ready after {boot:.1f} s of simulated boot; MAVLink on {args.mavlink} "
            "(Ctrl-C to stop)",
            file=sys.stderr,
            flush=True,
        )
        t_end = None if args.duration is None else time.monotonic() + args.duration
        while not stop.is_set() and (t_end is None or time.monotonic() < t_end):
            if sitl.process is not None and sitl.process.poll() is not None:
                print(f"sitl: arducopter exited: {sitl.console_tail()}", file=sys.stderr, flush=True)
                break
            stop.wait(0.2)
    finally:
        summary = sitl.stop()
        sitl.close()
    print(json.dumps(summary), flush=True)
    return 0
