"""A human at the keyboard (or a gamepad) through pygame: the ``keyboard`` pilot.

Keys (held = full speed; an action of 1 is the environment's ``max_speed``). By default they act
in the *body* frame, as on a radio transmitter and as the chase camera shows the vehicle: Up flies
where the nose points, whatever the heading; ``frame="world"`` makes them world axes (+x, +y):

=========================  ===============================
key                        command
=========================  ===============================
Up / W, Down / S           forward / back (world: +x / -x)
Left / A, Right / D        left / right (world: +y / -y)
R / Page Up, F / Page Down +z / -z (up / down in both)
Q, E                       yaw left (+) / yaw right (-)
Space                      hover (releases every key)
Escape, closing the window ``quit_requested`` becomes True
=========================  ===============================

Diagonals fly at full speed, not sqrt(2) times it. A gamepad, where one is present, adds to the
keys (mode 2, as on a radio transmitter): right stick up/left is forward/left, left stick up is
+z, left stick left is yaw left; sticks inside ``deadzone`` read zero. The body frame's heading is
the yaw of the newest sensor frame (``info["sensors"].attitude``, what the vehicle itself
reports); without one the keys act in the world frame.

The state is built from pygame *events* (``KEYDOWN``/``KEYUP``, ``JOYAXISMOTION``), not from
``pygame.key.get_pressed()``, so that posting synthetic events drives the pilot exactly like
a person does; this is how it is tested headless with ``SDL_VIDEODRIVER=dummy``. Keys released
while the window has lost focus send no ``KEYUP``, so losing focus releases every key.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np

from agents.base import BasePilot
from agents.registry import register_pilot
from safeteleop_gym.errors import ConfigError, DependencyNotInstalled

os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")

GAMEPAD_AXES = (4, 3, 1, 0)
"""SDL joystick axes for (x, y, z, yaw): right stick vertical/horizontal, left stick vertical/horizontal
(the layout of an Xbox-style pad under SDL 2: 0 LX, 1 LY, 2 LT, 3 RX, 4 RY, 5 RT). Stick up and stick
left read negative, hence every sign is flipped."""


def import_pygame():
    """Import pygame, or raise :class:`DependencyNotInstalled` with the install hint."""
    try:
        import pygame
    except ImportError as e:  # pragma: no cover - pygame is a declared extra
        raise DependencyNotInstalled(
            "the keyboard pilot and `safeteleop teleop` need pygame: pip install 'safeteleop-gym[teleop]'"
        ) from e
    return pygame


def _key_table(pygame) -> dict[int, tuple[int, float]]:
    """Key code -> (action channel, sign)."""
    table = {}
    for keys, channel, sign in (
        ((pygame.K_UP, pygame.K_w), 0, 1.0),
        ((pygame.K_DOWN, pygame.K_s), 0, -1.0),
        ((pygame.K_LEFT, pygame.K_a), 1, 1.0),
        ((pygame.K_RIGHT, pygame.K_d), 1, -1.0),
        ((pygame.K_r, pygame.K_PAGEUP), 2, 1.0),
        ((pygame.K_f, pygame.K_PAGEDOWN), 2, -1.0),
        ((pygame.K_q,), 3, 1.0),
        ((pygame.K_e,), 3, -1.0),
    ):
        for key in keys:
            table[key] = (channel, sign)
    return table


def key_help(frame: str = "body") -> tuple[str, str]:
    """Two lines of key help, as the teleop window and the pilot's own window draw them."""
    moves = "forward/back, left/right" if frame == "body" else "+x/-x, +y/-y (world)"
    return (
        f"arrows/WASD: {moves}   R/F or PgUp/PgDn: up/down",
        "Q/E: yaw left/right   space: hover   Esc: quit",
    )


class KeyboardPilot(BasePilot):
    """The current keyboard/gamepad command as an action (see the module docstring for the keys).

    Parameters
    ----------
    speed : float in (0, 1]
        Fraction of full speed a held key commands (translation); default 1.
    yaw_speed : float in (0, 1]
        Fraction of ``max_yaw_rate`` that Q/E command; default 1.
    window : bool
        Open a small pygame window when none is open: keyboard events only reach a focused window.
        ``safeteleop teleop`` opens its own and passes False.
    pump_events : bool
        Read pygame's event queue in :meth:`act`. Pass False when the caller owns the event loop
        and hands events over with :meth:`handle_event`.
    gamepad : bool
        Read joysticks (hot-plugged ones too).
    gamepad_axes : 4 ints
        SDL axis indices for x, y, z and yaw; see :data:`GAMEPAD_AXES`.
    deadzone : float in [0, 1)
        Stick deflections below this read zero; above it the stick is rescaled to start at zero.
    frame : {"body", "world"}
        Whether the keys and sticks command the body frame (forward, left; default) or the world
        frame (+x, +y). Vertical speed and yaw rate are the same in both.
    seed : int or None
        Unused (a person is not seeded); accepted so every pilot takes one.
    """

    name = "keyboard"
    FRAMES = ("body", "world")

    def __init__(
        self,
        speed: float = 1.0,
        yaw_speed: float = 1.0,
        window: bool = True,
        pump_events: bool = True,
        gamepad: bool = True,
        gamepad_axes: Sequence[int] = GAMEPAD_AXES,
        deadzone: float = 0.15,
        frame: str = "body",
        seed: int | None = None,
    ) -> None:
        if frame not in self.FRAMES:
            raise ConfigError(f"keyboard.frame: must be 'body' or 'world', got {frame!r}")
        self.frame = frame
        for key, value in (("speed", speed), ("yaw_speed", yaw_speed)):
            if not (isinstance(value, (int, float)) and 0.0 < value <= 1.0):
                raise ConfigError(f"keyboard.{key}: must be a number in (0, 1], got {value!r}")
        if not (isinstance(deadzone, (int, float)) and 0.0 <= deadzone < 1.0):
            raise ConfigError(f"keyboard.deadzone: must be a number in [0, 1), got {deadzone!r}")
        axes = tuple(gamepad_axes)
        if len(axes) != 4 or not all(isinstance(a, int) and a >= 0 for a in axes):
            raise ConfigError(f"keyboard.gamepad_axes: must be 4 non-negative ints, got {gamepad_axes!r}")
        self._pg = pg = import_pygame()
        self._scale = np.array([speed, speed, speed, yaw_speed])
        self._keys = _key_table(pg)
        self._axis_channel = {axis: channel for channel, axis in enumerate(axes)}
        self._deadzone = float(deadzone)
        self._pump = bool(pump_events)
        self._gamepad = bool(gamepad)
        self._joysticks: dict[int, Any] = {}  # instance id -> pygame Joystick (kept open)
        self._axes: dict[tuple[int, int], float] = {}  # (instance id, axis) -> value in [-1, 1]
        self._held: set[int] = set()
        self.quit_requested = False
        """Escape was pressed or the window was closed."""
        pg.display.init()
        if self._gamepad:
            pg.joystick.init()
            for i in range(pg.joystick.get_count()):
                self._open_joystick(i)
        self._own_window = False
        if window and pg.display.get_surface() is None:
            self._open_window()
        super().__init__(seed)

    # -- events -------------------------------------------------------------------------------

    def handle_event(self, event) -> None:
        """Update the held keys and stick positions from one pygame event."""
        pg = self._pg
        if event.type == pg.KEYDOWN:
            if event.key == pg.K_ESCAPE:
                self.quit_requested = True
            elif event.key == pg.K_SPACE:
                self.release_all()
            elif event.key in self._keys:
                self._held.add(event.key)
        elif event.type == pg.KEYUP:
            self._held.discard(event.key)
        elif event.type == pg.QUIT:
            self.quit_requested = True
        elif event.type == getattr(pg, "WINDOWFOCUSLOST", -1) or (
            event.type == getattr(pg, "ACTIVEEVENT", -1) and getattr(event, "gain", 1) == 0
        ):
            self._held.clear()
        elif not self._gamepad:
            return
        elif event.type == pg.JOYAXISMOTION:
            device = getattr(event, "instance_id", getattr(event, "joy", 0))
            self._axes[(device, event.axis)] = float(event.value)
        elif event.type == getattr(pg, "JOYDEVICEADDED", -1):
            self._open_joystick(event.device_index)
        elif event.type == getattr(pg, "JOYDEVICEREMOVED", -1):
            self._joysticks.pop(event.instance_id, None)
            self._axes = {k: v for k, v in self._axes.items() if k[0] != event.instance_id}

    def handle_events(self, events: Iterable) -> None:
        """:meth:`handle_event` for each event."""
        for event in events:
            self.handle_event(event)

    def release_all(self) -> None:
        """Forget every held key and stick deflection (hover)."""
        self._held.clear()
        self._axes = {k: 0.0 for k in self._axes}

    # -- command ------------------------------------------------------------------------------

    @property
    def command(self) -> np.ndarray:
        """The current command, float32 (4,) in [-1, 1], from the keys held and the sticks."""
        keys = np.zeros(4)
        for key in self._held:
            channel, sign = self._keys[key]
            keys[channel] += sign
        keys = np.clip(keys, -1.0, 1.0)
        horizontal = np.hypot(keys[0], keys[1])
        if horizontal > 1.0:  # a diagonal is full speed, not sqrt(2) of it
            keys[:2] /= horizontal
        sticks = np.zeros(4)
        for (_, axis), value in self._axes.items():
            channel = self._axis_channel.get(axis)
            if channel is not None:
                sticks[channel] += -self._dead(value)  # stick up / left reads negative
        return np.clip((keys + np.clip(sticks, -1.0, 1.0)) * self._scale, -1.0, 1.0).astype(np.float32)

    def _dead(self, value: float) -> float:
        mag = abs(value)
        if mag <= self._deadzone:
            return 0.0
        return float(np.sign(value) * min(1.0, (mag - self._deadzone) / (1.0 - self._deadzone)))

    def _act(self, obs: np.ndarray, info: Mapping[str, Any]) -> np.ndarray:
        if self._pump:
            self.handle_events(self._pg.event.get())
        command = self.command
        yaw = _heading(info) if self.frame == "body" else None
        if yaw is None:
            return command
        return to_world(command, yaw)

    def _reset_state(self) -> None:
        self._held.clear()
        # A new episode starts from hover: a key still held must be pressed again.
        self._axes = {k: 0.0 for k in self._axes}

    # -- devices ------------------------------------------------------------------------------

    def _open_joystick(self, device_index: int) -> None:
        try:
            joystick = self._pg.joystick.Joystick(device_index)
        except self._pg.error:
            return
        self._joysticks[joystick.get_instance_id()] = joystick

    def _open_window(self) -> None:
        pg = self._pg
        surface = pg.display.set_mode((360, 110))
        pg.display.set_caption("safeteleop keyboard pilot")
        surface.fill((20, 20, 28))
        pg.font.init()
        font = pg.font.Font(None, 20)
        lines = (*key_help(self.frame), "keep this window focused")
        for i, line in enumerate(lines):
            surface.blit(font.render(line, True, (220, 220, 220)), (10, 12 + 28 * i))
        pg.display.flip()
        self._own_window = True

    def close(self) -> None:
        """Close the window this pilot opened (if any) and the joysticks. Harmless twice."""
        self._joysticks.clear()
        if self._own_window:
            self._own_window = False
            self._pg.display.quit()


def _heading(info: Mapping[str, Any]) -> float | None:
    """The vehicle's yaw from the newest sensor frame (rad), or None where there is none."""
    frame = info.get("sensors") if isinstance(info, Mapping) else None
    yaw = float(frame.attitude[2]) if frame is not None else float("nan")
    return yaw if np.isfinite(yaw) else None


def to_world(command: np.ndarray, yaw: float) -> np.ndarray:
    """A body-frame command (forward, left, up, yaw rate) in the world frame, for heading ``yaw``.

    ``vx = f cos(yaw) - l sin(yaw)``, ``vy = f sin(yaw) + l cos(yaw)``: a rotation about z, so the
    horizontal speed (and a diagonal's full-speed cap) is kept.
    """
    c, s = np.cos(yaw), np.sin(yaw)
    out = np.array(command, dtype=np.float64)
    out[0], out[1] = c * command[0] - s * command[1], s * command[0] + c * command[1]
    return np.clip(out, -1.0, 1.0).astype(np.float32)


register_pilot("keyboard", KeyboardPilot, "keyboard or gamepad through pygame")
