"""``safeteleop teleop``: fly the vehicle by keyboard or gamepad with the shield on.

The environment runs with task ``free`` (no goal) and, by default, the paper's ``fastslam``
shield. A pygame window shows, side by side, the simulator's camera view (PyBullet) and the
shield's live map view, with a status line (shield level, time to collision, speed). The keys are
those of :mod:`agents.pilots.keyboard`; Escape or closing the window ends the session. An episode that
ends (a collision, leaving the volume, the time limit) starts again from the start pose.

Headless (``SDL_VIDEODRIVER=dummy``) the same loop runs without a screen, which is how it is tested::

    SDL_VIDEODRIVER=dummy safeteleop teleop --max-steps 20 --no-realtime
"""

from __future__ import annotations

import argparse
import json
import os
import time
from typing import Any

import numpy as np

from agents.pilots.keyboard import KeyboardPilot, import_pygame
from safeteleop_gym.errors import ConfigError

PANEL_HEIGHT = 400
"""Height of each view in the window, pixels."""
STATUS_HEIGHT = 44
MAX_SKIPPED_DRAWS = 5
"""When the loop runs behind real time, redraw at least every this many control periods."""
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
    """The shield's live map view: ``ShieldWrapper.live_view()`` (any render mode), else ``render()``."""
    if shield is None:
        return None
    live = getattr(shield, "live_view", None)
    return _as_image(live() if callable(live) else shield.render())


def _as_image(frame: Any) -> np.ndarray | None:
    """An (H, W, 3) uint8 image from a render result, or None if it is not one."""
    if not isinstance(frame, np.ndarray) or frame.ndim != 3 or frame.shape[2] not in (3, 4) or not frame.size:
        return None
    img = frame[..., :3]
    if img.dtype != np.uint8:
        img = np.clip(img * (255.0 if img.max() <= 1.0 else 1.0), 0, 255).astype(np.uint8)
    return img


class _Views:
    """The pygame window: camera and map panels over a status line."""

    def __init__(self, pygame) -> None:
        self.pg = pygame
        pygame.display.init()
        pygame.font.init()
        self.surface = pygame.display.set_mode((2 * PANEL_HEIGHT * 4 // 3, PANEL_HEIGHT + STATUS_HEIGHT))
        pygame.display.set_caption("teleop: arrows/WASD x,y  R/F z  Q/E yaw  space hover  Esc quit")
        self.font = pygame.font.Font(None, 22)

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
        return pg.transform.smoothscale(surf, (max(1, w * PANEL_HEIGHT // h), PANEL_HEIGHT))

    def draw(self, camera: np.ndarray | None, shield_map: np.ndarray | None, status: str, level: str) -> None:
        pg = self.pg
        left, right = self._panel(camera, "camera"), self._panel(shield_map, "shield map")
        width = left.get_width() + right.get_width()
        if self.surface.get_width() != width:
            self.surface = pg.display.set_mode((width, PANEL_HEIGHT + STATUS_HEIGHT))
        self.surface.fill((15, 15, 20))
        self.surface.blit(left, (0, 0))
        self.surface.blit(right, (left.get_width(), 0))
        colour = LEVEL_COLOURS.get(level, (200, 200, 200))
        pg.draw.rect(self.surface, colour, (0, PANEL_HEIGHT, 10, STATUS_HEIGHT))
        self.surface.blit(self.font.render(status, True, (230, 230, 230)), (18, PANEL_HEIGHT + 14))
        pg.display.flip()


def _status(t: float, info: dict, speed: float) -> tuple[str, str]:
    shield = info.get("shield") or {}
    level = str(shield.get("level", "none"))
    ttc = shield.get("ttc", float("inf"))
    ttc_text = "inf" if not np.isfinite(ttc) else f"{ttc:4.1f} s"
    text = f"t {t:6.1f} s   speed {speed:4.1f} m/s   shield {level:<7}  ttc {ttc_text}"
    if shield.get("overridden"):
        text += "   OVERRIDE"
    if info.get("collision"):
        text += "   COLLISION"
    return text, level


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
    if args.shield and args.shield.lower() != "none":
        kw["shield"] = args.shield
    if args.backend_kwargs is not None:
        kw["backend_kwargs"] = args.backend_kwargs
    if args.sensors is not None:
        kw["sensors"] = args.sensors
    if render_mode is not None:
        kw["render_mode"] = render_mode
    return gym.make("SafeTeleop/Quadrotor-v0", **kw)


def run(args: argparse.Namespace) -> int:
    """Fly until Escape, a closed window, or ``--max-steps``; print a summary; return 0."""
    if args.max_steps is not None and args.max_steps < 1:
        raise ConfigError(f"--max-steps: must be a positive integer, got {args.max_steps}")
    if args.camera_every < 1:
        raise ConfigError(f"--camera-every: must be a positive integer, got {args.camera_every}")
    pygame = import_pygame()
    views = _Views(pygame)
    pilot = KeyboardPilot(speed=args.speed, window=False, pump_events=False)
    camera_mode = None if args.no_camera or args.backend != "sim" else "rgb_array"
    if args.pybullet_gui:
        camera_mode = "human"
    env = make_env(args, camera_mode)
    shield = _shield_wrapper(env)
    dt = float(env.unwrapped.dt)

    steps = episodes = collisions = overrides = last_draw = 0
    sim_time = 0.0
    camera = None
    try:
        obs, info = env.reset(seed=args.seed)
        pilot.reset()
        episodes = 1
        start = info.get("position")
        next_tick = time.perf_counter()
        while not pilot.quit_requested and (args.max_steps is None or steps < args.max_steps):
            pilot.handle_events(pygame.event.get())
            action = pilot.act(obs, info)
            obs, _, terminated, truncated, info = env.step(action)
            steps += 1
            sim_time += dt
            collisions += bool(info.get("collision"))
            overrides += bool((info.get("shield") or {}).get("overridden"))

            # Drawing costs tens of ms; when the loop runs late, draw only every few periods so the
            # vehicle keeps its control rate (the commands matter more than the pictures).
            late = args.realtime and time.perf_counter() > next_tick + dt
            if not late or steps - last_draw >= MAX_SKIPPED_DRAWS:
                if camera_mode == "rgb_array" and (steps - 1) % args.camera_every == 0:
                    camera = _as_image(env.unwrapped.render())
                text, level = _status(float(info.get("t", sim_time)), info, _speed(info, obs))
                views.draw(camera, _shield_view(shield), text, level)
                last_draw = steps

            if terminated or truncated:
                reason = (
                    "collision"
                    if info.get("collision")
                    else (
                        "out of bounds"
                        if info.get("out_of_bounds")
                        else "time limit"
                        if truncated
                        else "ended"
                    )
                )
                print(f"teleop: episode {episodes} ended ({reason}) at step {steps}; restarting")
                obs, info = env.reset()
                pilot.reset()
                episodes += 1
            if args.realtime:
                next_tick += dt
                delay = next_tick - time.perf_counter()
                if delay > 0:
                    time.sleep(delay)
                else:
                    next_tick = time.perf_counter()  # fell behind: do not try to catch up
        end = info.get("position")
    finally:
        env.close()
        pilot.close()
        pygame.display.quit()

    moved = ""
    if start is not None and end is not None and episodes == 1:
        delta = np.asarray(end, dtype=np.float64) - np.asarray(start, dtype=np.float64)
        if np.all(np.isfinite(delta)):
            moved = f", displacement ({delta[0]:+.2f}, {delta[1]:+.2f}, {delta[2]:+.2f}) m"
    rate = overrides / steps if steps else 0.0
    print(
        f"teleop: {steps} steps, {sim_time:.2f} s, {episodes} episode(s), {collisions} collision step(s), "
        f"shield {args.shield} overrode {100 * rate:.0f} % of commands{moved}"
    )
    return 0


if __name__ == "__main__":  # pragma: no cover
    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
    p = argparse.ArgumentParser(prog="safeteleop teleop", description=__doc__.splitlines()[0])
    add_arguments(p)
    raise SystemExit(run(p.parse_args()))
