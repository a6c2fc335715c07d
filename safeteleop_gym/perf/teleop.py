"""``safeteleop perf teleop``: can a person fly in real time? The teleop loop, timed part by part.

Flies ``safeteleop teleop``'s own loop (:func:`agents.teleop.fly`: the env step with the shield,
the shield's live map view, the simulator's camera every ``--camera-every`` periods, the pygame
window) for ``--seconds`` of simulated flight, paced to the control period as a person flies it,
with a scripted hand on the keys (forward, a turn, a climb, hover; pressed as pygame events) so
the shield has work to do. Headless (``SDL_VIDEODRIVER=dummy``) the window is drawn all the same.

Reported per part: mean and 95th percentile wall-clock time, and mean CPU time (the figure that
does not depend on how busy the machine is); the real-time factor (simulated over wall-clock
time: 1.0 keeps up at 20 Hz) and the CPU-time load (CPU time of the loop per simulated second:
below 1.0 the loop fits one core in real time). Targets: the live view at most 10 ms a frame by
CPU time, and a real-time factor of at least 0.95. Exit status 0 when both are met.
"""

from __future__ import annotations

import argparse
import json
import os

import numpy as np

TARGET_LIVE_VIEW_MS = 10.0
TARGET_RTF = 0.95
#: The scripted hand: (simulated second it starts, keys held), a flight around the room.
SCRIPT = (
    (0.0, ("K_w",)),
    (2.0, ("K_w", "K_q")),
    (4.0, ("K_w", "K_r")),
    (5.0, ()),
    (6.0, ("K_a",)),
    (8.0, ()),
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--world", default="room", help="world (default room)")
    parser.add_argument("--shield", default="fastslam", help="shield (default fastslam)")
    parser.add_argument("--seconds", type=float, default=10.0, help="simulated seconds flown (default 10)")
    parser.add_argument(
        "--camera-every", type=int, default=2, metavar="N", help="camera every N periods (default 2)"
    )
    parser.add_argument("--no-camera", action="store_true", help="no simulator camera (the map view only)")
    parser.add_argument("--no-realtime", action="store_true", help="do not pace to the control period")
    parser.add_argument("--seed", type=int, default=0, help="seed (default 0)")
    parser.add_argument("--json", default=None, help="also write the figures to this JSON file")


def _keys_at(dt: float):
    """The keys :data:`SCRIPT` holds at each control period."""

    def keys(step: int) -> tuple[str, ...]:
        held: tuple[str, ...] = ()
        for start, names in SCRIPT:
            if step * dt >= start:
                held = names
        return held

    return keys


def _figures(values: list[float]) -> dict:
    ms = np.asarray(values, dtype=np.float64) * 1e3
    if not ms.size:
        return {"n": 0, "mean_ms": None, "p95_ms": None}
    return {"n": int(ms.size), "mean_ms": float(ms.mean()), "p95_ms": float(np.percentile(ms, 95))}


def measure(args: argparse.Namespace) -> dict:
    """Fly the teleop loop as ``args`` say; the timings of each part and the real-time figures."""
    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    from agents import teleop
    from agents.pilots.keyboard import KeyboardPilot, import_pygame

    pygame = import_pygame()
    views = teleop._Views(pygame)
    pilot = KeyboardPilot(window=False, pump_events=False)
    loop_args = argparse.Namespace(
        world=args.world,
        shield=args.shield,
        backend="sim",
        backend_kwargs=None,
        sensors=None,
        seed=args.seed,
        max_steps=None,
        realtime=not args.no_realtime,
        camera_every=args.camera_every,
    )
    env = teleop.make_env(loop_args, None if args.no_camera else "rgb_array")
    try:
        dt = float(env.unwrapped.dt)
        loop_args.max_steps = max(1, round(args.seconds / dt))
        _, times = teleop.fly(env, pilot, views, loop_args, events=teleop.scripted_keys(pygame, _keys_at(dt)))
    finally:
        env.close()
        pilot.close()
        pygame.display.quit()
    parts = {}
    for part in times.PARTS:
        parts[part] = {**_figures(times.wall[part]), "cpu_mean_ms": _figures(times.cpu[part])["mean_ms"]}
    return {
        "world": args.world,
        "shield": args.shield,
        "dt": dt,
        "sim_time_s": times.sim_time,
        "wall_time_s": times.wall_time,
        "cpu_time_s": times.cpu_time,
        "realtime_factor": times.realtime_factor(),
        "cpu_load": times.cpu_time / times.sim_time if times.sim_time else float("nan"),
        "camera_every": None if args.no_camera else args.camera_every,
        "paced": not args.no_realtime,
        "parts": parts,
        "load_average": os.getloadavg(),
    }


def run(args: argparse.Namespace) -> int:
    if not (args.seconds > 0) or args.camera_every < 1:
        print("perf teleop: --seconds must be positive and --camera-every at least 1")
        return 2
    r = measure(args)
    print(
        f"teleop {r['world']} shield={r['shield']}: {r['sim_time_s']:.1f} s flown in "
        f"{r['wall_time_s']:.1f} s wall ({'paced' if r['paced'] else 'unpaced'}), "
        f"real-time factor {r['realtime_factor']:.2f} "
        f"(target >= {TARGET_RTF}); CPU {r['cpu_time_s']:.1f} s = {r['cpu_load']:.2f} s per simulated s; "
        f"load average {r['load_average'][0]:.1f}"
    )
    for part, f in r["parts"].items():
        if f["n"]:
            target = f" (target <= {TARGET_LIVE_VIEW_MS:g} ms by CPU)" if part == "live_view" else ""
            print(
                f"  {part:<10} {f['n']:5d} x  mean {f['mean_ms']:6.2f} ms  p95 {f['p95_ms']:6.2f} ms wall, "
                f"mean {f['cpu_mean_ms']:6.2f} ms CPU{target}"
            )
    if args.json:
        with open(args.json, "w") as f:
            json.dump(r, f, indent=2)
    live = r["parts"]["live_view"]["cpu_mean_ms"]
    ok = live is not None and live <= TARGET_LIVE_VIEW_MS and r["realtime_factor"] >= TARGET_RTF
    return 0 if ok else 1
