"""``safeteleop teleop``: fly the vehicle by keyboard or gamepad with the shield on.

The environment runs with task ``free`` (no goal) and, by default, the paper's ``fastslam``
shield. A pygame window shows, side by side, the simulator's camera view (PyBullet) and the
shield's live map view (:func:`shields.live_view.render_live_view`, its banner saying what the
shield did: :func:`shields.live_view.banner`), a status line (time, speed, the same banner) and
the key help. The keys are those of :mod:`agents.pilots.keyboard`, in the body frame by default
(``--frame world`` for world axes); Escape or closing the window ends the session. An episode that
ends (a collision, leaving the volume, the time limit) starts again from the start pose.

Each control period is timed (:class:`LoopTimes`: the env step, the live view, the camera, the
drawing); ``safeteleop perf teleop`` flies this loop and reports them with the real-time factor.

Headless (``SDL_VIDEODRIVER=dummy``) the same loop runs without a screen, which is how it is tested::

    SDL_VIDEODRIVER=dummy safeteleop teleop --max-steps 20 --no-realtime
"""

from __future__ import annotations

import argparse
import json
import os
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from agents.pilots.keyboard import KeyboardPilot, import_pygame, key_help
from safeteleop_gym.errors import ConfigError

PANEL_HEIGHT = 400
"""Height of each view in the window, pixels."""
LIVE_VIEW_PX = 320
"""Side of the live map view as drawn (pygame scales it to the panel): a third of the pixels of
the panel's size for a tenth of the panel's detail lost, within the 10 ms budget per frame."""
STATUS_HEIGHT = 72
MAX_SKIPPED_DRAWS = 5
"""When the loop runs behind real time, redraw at least every this many control periods."""
MAX_LAG_S = 0.25
"""A loop later than this behind real time gives up catching up (a stall, not a slow frame)."""
CAMERA_SIZE = (240, 180)
"""The simulator camera's image, pixels (TinyRenderer's cost grows with the pixels; pygame scales
it to the panel)."""
LEVEL_COLOURS = {
    "none": (90, 200, 90),
    "slow": (230, 200, 60),
    "stop": (240, 140, 40),
    "evasive": (230, 60, 60),
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``safeteleop teleop``."""
    parser.add_argument("--world", default="room", help="preset name or world file (default: room)")
    parser.add_argument(
        "--shield",
        default="fastslam",
        help="shield filtering the commands: fastslam (default), reactive, oracle, px4, none",
    )
    parser.add_argument("--backend", default="sim", help="vehicle backend: sim (default), mavlink, crazyflie")
    parser.add_argument(
        "--backend-kwargs",
        type=json.loads,
        default=None,
        metavar="JSON",
        help='backend options as JSON, e.g. \'{"url": "udpin:127.0.0.1:14550"}\'',
    )
    parser.add_argument("--sensors", default=None, help="sensor preset (default: the environment's)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the first episode (default: 0)")
    parser.add_argument(
        "--speed", type=float, default=1.0, help="fraction of full speed a held key commands (default: 1)"
    )
    parser.add_argument(
        "--frame",
        choices=KeyboardPilot.FRAMES,
        default="body",
        help="keys command the body frame (forward/left, default) or the world frame (+x/+y)",
    )
    parser.add_argument(
        "--max-steps",
        type=int,
        default=None,
        help="stop after this many control periods (default: until Escape)",
    )
    parser.add_argument(
        "--realtime",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="pace the loop to the control period (default: on)",
    )
    parser.add_argument(
        "--pybullet-gui",
        action="store_true",
        help="open PyBullet's own 3D window instead of the camera panel",
    )
    parser.add_argument("--no-camera", action="store_true", help="do not render the simulator's camera")
    parser.add_argument(
        "--camera-every",
        type=int,
        default=2,
        metavar="N",
        help="render the camera every N control periods (default: 2; a frame takes ~40 ms)",
    )


def _shield_wrapper(env) -> Any | None:
    """The ShieldWrapper in ``env``'s wrapper chain, or None."""
    while env is not None:
        if type(env).__name__ == "ShieldWrapper":
            return env
        env = getattr(env, "env", None)
    return None


def _shield_view(shield: Any | None) -> np.ndarray | None:
    """The shield's live map view without its banner text (the window writes it with pygame)."""
    if shield is None:
        return None
    from shields.live_view import LiveViewState, render_live_view

    return render_live_view(LiveViewState.from_shield(shield.shield), size=LIVE_VIEW_PX, text=False)


def _as_image(frame: Any) -> np.ndarray | None:
    """An (H, W, 3) uint8 image from a render result, or None if it is not one."""
    if not isinstance(frame, np.ndarray) or frame.ndim != 3 or frame.shape[2] not in (3, 4) or not frame.size:
        return None
    img = frame[..., :3]
    if img.dtype != np.uint8:
        img = np.clip(img * (255.0 if img.max() <= 1.0 else 1.0), 0, 255).astype(np.uint8)
    return img


class _Views:
    """The pygame window: camera and map panels over a status line and the key help."""

    def __init__(self, pygame, frame: str = "body") -> None:
        self.pg = pygame
        pygame.display.init()
        pygame.font.init()
        self.surface = pygame.display.set_mode((2 * PANEL_HEIGHT * 4 // 3, PANEL_HEIGHT + STATUS_HEIGHT))
        pygame.display.set_caption("safeteleop teleop")
        self.font = pygame.font.Font(None, 22)
        self.help = [self.font.render(line, True, (160, 160, 175)) for line in key_help(frame)]

    def _panel(self, img: np.ndarray | None, label: str) -> Any:
        pg = self.pg
        width = PANEL_HEIGHT * 4 // 3
        if img is None:
            panel = pg.Surface((width, PANEL_HEIGHT))
            panel.fill((30, 30, 36))
            panel.blit(self.font.render(f"{label}: not available", True, (160, 160, 160)), (12, 12))
            return panel
        h, w = img.shape[:2]
        surf = pg.surfarray.make_surface(np.ascontiguousarray(img.transpose(1, 0, 2)))
        return pg.transform.scale(surf, (max(1, w * PANEL_HEIGHT // h), PANEL_HEIGHT))

    def draw(
        self, camera: np.ndarray | None, shield_map: np.ndarray | None, status: str, banner: str, level: str
    ) -> None:
        pg = self.pg
        left, right = self._panel(camera, "camera"), self._panel(shield_map, "shield map")
        if shield_map is not None:  # the live view's banner strip, with its text
            dark = level in ("slow", "stop")
            right.blit(self.font.render(banner, True, (0, 0, 0) if dark else (255, 255, 255)), (8, 8))
        width = left.get_width() + right.get_width()
        if self.surface.get_width() != width:
            self.surface = pg.display.set_mode((width, PANEL_HEIGHT + STATUS_HEIGHT))
        self.surface.fill((15, 15, 20))
        self.surface.blit(left, (0, 0))
        self.surface.blit(right, (left.get_width(), 0))
        colour = LEVEL_COLOURS.get(level, (200, 200, 200))
        pg.draw.rect(self.surface, colour, (0, PANEL_HEIGHT, 10, STATUS_HEIGHT))
        self.surface.blit(self.font.render(status, True, (230, 230, 230)), (18, PANEL_HEIGHT + 8))
        for i, line in enumerate(self.help):
            self.surface.blit(line, (18, PANEL_HEIGHT + 30 + 19 * i))
        pg.display.flip()


def _status(t: float, info: dict, speed: float, shield_name: str) -> tuple[str, str, str]:
    """The status line, the banner (:func:`shields.live_view.banner`) and the colour level."""
    from shields.live_view import banner

    text, level = banner(shield_name, info.get("shield"))
    status = f"t {t:6.1f} s   speed {speed:4.1f} m/s   {text}"
    if info.get("collision"):
        status += "   COLLISION"
    return status, text, level


def _speed(info: dict, obs: np.ndarray) -> float:
    v = info.get("velocity")
    if v is None and info.get("sensors") is not None:
        v = info["sensors"].velocity
    v = np.asarray(v if v is not None else np.zeros(3), dtype=np.float64)
    return float(np.linalg.norm(v)) if v.shape == (3,) and np.all(np.isfinite(v)) else float("nan")


def make_env(args: argparse.Namespace, render_mode: str | None):
    """The teleop environment: task ``free`` with the chosen world, shield, sensors and backend."""
    import gymnasium as gym

    import safeteleop_gym  # noqa: F401  (registers the environment)

    kw: dict[str, Any] = {"world": args.world, "task": "free", "backend": args.backend}
    if args.backend == "sim" and render_mode == "rgb_array":
        kw["backend_kwargs"] = {"render_size": CAMERA_SIZE}
    if args.shield and args.shield.lower() != "none":
        kw["shield"] = args.shield
    if args.backend_kwargs is not None:
        kw["backend_kwargs"] = {**kw.get("backend_kwargs", {}), **args.backend_kwargs}
    if args.sensors is not None:
        kw["sensors"] = args.sensors
    if render_mode is not None:
        kw["render_mode"] = render_mode
    return gym.make("SafeTeleop/Quadrotor-v0", **kw)


class LoopTimes:
    """Wall-clock and CPU time of the parts of each control period, s (one list entry per use)."""

    PARTS = ("step", "live_view", "camera", "draw", "period")

    def __init__(self) -> None:
        self.wall: dict[str, list[float]] = {p: [] for p in self.PARTS}
        self.cpu: dict[str, list[float]] = {p: [] for p in self.PARTS}
        self.sim_time = 0.0
        self.wall_time = 0.0
        self.cpu_time = 0.0

    def add(self, part: str, wall: float, cpu: float) -> None:
        self.wall[part].append(wall)
        self.cpu[part].append(cpu)

    def realtime_factor(self) -> float:
        """Simulated over wall-clock time (1.0: real time)."""
        return self.sim_time / self.wall_time if self.wall_time > 0 else float("nan")


class _Timer:
    def __init__(self, times: LoopTimes, part: str) -> None:
        self.times, self.part = times, part

    def __enter__(self):
        self.t, self.c = time.perf_counter(), time.process_time()
        return self

    def __exit__(self, *exc) -> None:
        self.times.add(self.part, time.perf_counter() - self.t, time.process_time() - self.c)


def scripted_keys(pygame, keys_at: Callable[[int], Sequence[str]]) -> Callable[[], list]:
    """``events()`` for :func:`fly` that holds the keys ``keys_at(step)`` names (``"K_w"``, ...) at
    each control period: the presses and releases a person's hand would make, as pygame events."""
    held: set[int] = set()
    step = [0]

    def events() -> list:
        want = {getattr(pygame, k) for k in keys_at(step[0])}
        step[0] += 1
        out = [pygame.event.Event(pygame.KEYUP, key=k, mod=0) for k in held - want]
        out += [pygame.event.Event(pygame.KEYDOWN, key=k, mod=0) for k in want - held]
        held.clear()
        held.update(want)
        return out

    return events


def fly(env, pilot, views: _Views, args: argparse.Namespace, events=None) -> tuple[dict, LoopTimes]:
    """The teleop loop: until the pilot asks to quit or ``args.max_steps``; returns counts and times.

    ``events()`` gives each period's pygame events (default ``pygame.event.get``).
    """
    shield = _shield_wrapper(env)
    shield_name = str(getattr(getattr(shield, "shield", None), "name", args.shield))
    dt = float(env.unwrapped.dt)
    camera_mode = env.unwrapped.render_mode
    events = events or views.pg.event.get
    times = LoopTimes()
    counts = {"steps": 0, "episodes": 1, "collisions": 0, "overrides": 0, "start": None, "end": None}
    last_draw = 0
    camera = None
    obs, info = env.reset(seed=args.seed)
    pilot.reset()
    counts["start"] = info.get("position")
    t0, c0 = time.perf_counter(), time.process_time()
    next_tick = t0
    while not pilot.quit_requested and (args.max_steps is None or counts["steps"] < args.max_steps):
        period = _Timer(times, "period").__enter__()
        pilot.handle_events(events())
        action = pilot.act(obs, info)
        with _Timer(times, "step"):
            obs, _, terminated, truncated, info = env.step(action)
        steps = counts["steps"] = counts["steps"] + 1
        times.sim_time += dt
        counts["collisions"] += bool(info.get("collision"))
        counts["overrides"] += bool((info.get("shield") or {}).get("overridden"))

        # When the loop runs late, draw only every few periods so the vehicle keeps its control
        # rate (the commands matter more than the pictures).
        late = args.realtime and time.perf_counter() > next_tick + dt
        if not late or steps - last_draw >= MAX_SKIPPED_DRAWS:
            if camera_mode == "rgb_array" and (steps - 1) % args.camera_every == 0:
                with _Timer(times, "camera"):
                    camera = _as_image(env.unwrapped.render())
            with _Timer(times, "live_view"):
                view = _shield_view(shield)
            status, text, level = _status(
                float(info.get("t", times.sim_time)), info, _speed(info, obs), shield_name
            )
            with _Timer(times, "draw"):
                views.draw(camera, view, status, text, level)
            last_draw = steps

        if terminated or truncated:
            reason = (
                "collision"
                if info.get("collision")
                else "out of bounds"
                if info.get("out_of_bounds")
                else "time limit"
                if truncated
                else "ended"
            )
            print(f"teleop: episode {counts['episodes']} ended ({reason}) at step {steps}; restarting")
            obs, info = env.reset()
            pilot.reset()
            counts["episodes"] += 1
        period.__exit__()
        if args.realtime:
            next_tick += dt
            delay = next_tick - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
            elif delay < -MAX_LAG_S:
                next_tick = time.perf_counter()  # a stall: do not rush to catch up
    times.wall_time = time.perf_counter() - t0
    times.cpu_time = time.process_time() - c0
    counts["end"] = info.get("position")
    return counts, times


def run(args: argparse.Namespace) -> int:
    """Fly until Escape, a closed window, or ``--max-steps``; print a summary; return 0."""
    if args.max_steps is not None and args.max_steps < 1:
        raise ConfigError(f"--max-steps: must be a positive integer, got {args.max_steps}")
    if args.camera_every < 1:
        raise ConfigError(f"--camera-every: must be a positive integer, got {args.camera_every}")
    pygame = import_pygame()
    views = _Views(pygame, args.frame)
    pilot = KeyboardPilot(speed=args.speed, window=False, pump_events=False, frame=args.frame)
    camera_mode = None if args.no_camera or args.backend != "sim" else "rgb_array"
    if args.pybullet_gui:
        camera_mode = "human"
    env = make_env(args, camera_mode)
    try:
        counts, times = fly(env, pilot, views, args)
    finally:
        env.close()
        pilot.close()
        pygame.display.quit()

    steps, start, end = counts["steps"], counts["start"], counts["end"]
    moved = ""
    if start is not None and end is not None and counts["episodes"] == 1:
        delta = np.asarray(end, dtype=np.float64) - np.asarray(start, dtype=np.float64)
        if np.all(np.isfinite(delta)):
            moved = f", displacement ({delta[0]:+.2f}, {delta[1]:+.2f}, {delta[2]:+.2f}) m"
    rate = counts["overrides"] / steps if steps else 0.0
    print(
        f"teleop: {steps} steps, {times.sim_time:.2f} s, {counts['episodes']} episode(s), "
        f"{counts['collisions']} collision step(s), shield {args.shield} overrode {100 * rate:.0f} % of "
        f"commands{moved}; real-time factor {times.realtime_factor():.2f}"
    )
    return 0


if __name__ == "__main__":  # pragma: no cover
    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
    p = argparse.ArgumentParser(prog="safeteleop teleop", description=__doc__.splitlines()[0])
    add_arguments(p)
    raise SystemExit(run(p.parse_args()))
