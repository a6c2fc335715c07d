"""The keyboard pilot, headless: SDL's dummy video driver and synthetic pygame events."""

from __future__ import annotations

import os

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")

import numpy as np
import pytest

pygame = pytest.importorskip("pygame")

from agents import make_pilot  # noqa: E402
from agents.pilots.keyboard import KeyboardPilot  # noqa: E402

OBS = np.zeros(26, np.float32)


@pytest.fixture
def pilot():
    p = make_pilot("keyboard")
    pygame.event.clear()
    yield p
    p.close()  # closes the window it opened (and with it pygame's video system)


def press(*keys):
    for key in keys:
        pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=key, mod=0))


def release(*keys):
    for key in keys:
        pygame.event.post(pygame.event.Event(pygame.KEYUP, key=key, mod=0))


def stick(axis, value, instance_id=0):
    pygame.event.post(
        pygame.event.Event(
            pygame.JOYAXISMOTION, instance_id=instance_id, joy=instance_id, axis=axis, value=value
        )
    )


def test_opens_a_window_under_the_dummy_driver(pilot):
    assert pygame.display.get_surface() is not None
    np.testing.assert_array_equal(pilot.act(OBS, {}), np.zeros(4))


@pytest.mark.parametrize(
    "key, expected",
    [
        ("K_w", [1, 0, 0, 0]),
        ("K_UP", [1, 0, 0, 0]),
        ("K_s", [-1, 0, 0, 0]),
        ("K_DOWN", [-1, 0, 0, 0]),
        ("K_a", [0, 1, 0, 0]),
        ("K_LEFT", [0, 1, 0, 0]),
        ("K_d", [0, -1, 0, 0]),
        ("K_RIGHT", [0, -1, 0, 0]),
        ("K_r", [0, 0, 1, 0]),
        ("K_PAGEUP", [0, 0, 1, 0]),
        ("K_f", [0, 0, -1, 0]),
        ("K_PAGEDOWN", [0, 0, -1, 0]),
        ("K_q", [0, 0, 0, 1]),
        ("K_e", [0, 0, 0, -1]),
    ],
)
def test_each_key_commands_its_axis(pilot, key, expected):
    press(getattr(pygame, key))
    a = pilot.act(OBS, {})
    assert a.dtype == np.float32
    np.testing.assert_array_equal(a, expected)
    release(getattr(pygame, key))
    np.testing.assert_array_equal(pilot.act(OBS, {}), np.zeros(4))


def test_held_keys_combine_and_diagonals_keep_full_speed(pilot):
    press(pygame.K_w, pygame.K_a, pygame.K_r)
    np.testing.assert_allclose(pilot.act(OBS, {}), [np.sqrt(0.5), np.sqrt(0.5), 1, 0], rtol=1e-6)
    np.testing.assert_allclose(pilot.act(OBS, {}), [np.sqrt(0.5), np.sqrt(0.5), 1, 0], rtol=1e-6)  # held
    release(pygame.K_a)
    np.testing.assert_array_equal(pilot.act(OBS, {}), [1, 0, 1, 0])
    press(pygame.K_s)  # opposite keys cancel
    np.testing.assert_array_equal(pilot.act(OBS, {}), [0, 0, 1, 0])
    press(pygame.K_UP)  # two keys for the same direction do not exceed full speed
    np.testing.assert_array_equal(pilot.act(OBS, {}), [1, 0, 1, 0])


def test_speed_scales_the_command():
    p = KeyboardPilot(speed=0.4, yaw_speed=0.5)
    pygame.event.clear()
    press(pygame.K_d, pygame.K_q)
    np.testing.assert_allclose(p.act(OBS, {}), [0, -0.4, 0, 0.5], rtol=1e-6)
    p.close()


def test_space_hovers_escape_and_quit_request_stop(pilot):
    press(pygame.K_w)
    assert pilot.act(OBS, {})[0] == 1
    press(pygame.K_SPACE)
    np.testing.assert_array_equal(pilot.act(OBS, {}), np.zeros(4))
    assert not pilot.quit_requested
    press(pygame.K_ESCAPE)
    pilot.act(OBS, {})
    assert pilot.quit_requested
    pilot.quit_requested = False
    pygame.event.post(pygame.event.Event(pygame.QUIT))
    pilot.act(OBS, {})
    assert pilot.quit_requested


def test_losing_focus_releases_the_keys(pilot):
    press(pygame.K_w)
    assert pilot.act(OBS, {})[0] == 1
    pygame.event.post(pygame.event.Event(pygame.WINDOWFOCUSLOST))
    np.testing.assert_array_equal(pilot.act(OBS, {}), np.zeros(4))


def test_reset_starts_from_hover(pilot):
    press(pygame.K_w)
    assert pilot.act(OBS, {})[0] == 1
    pilot.reset(seed=3)
    np.testing.assert_array_equal(pilot.act(OBS, {}), np.zeros(4))


def test_gamepad_sticks_mode_2_with_deadzone(pilot):
    stick(4, -1.0)  # right stick up: +x
    stick(3, 0.575)  # right stick right, half way past the 0.15 deadzone: -y/2
    stick(1, -0.1)  # left stick barely up: inside the deadzone
    stick(0, -0.6)  # left stick left: yaw left
    a = pilot.act(OBS, {})
    np.testing.assert_allclose(a, [1, -0.5, 0, (0.6 - 0.15) / 0.85], rtol=1e-5)
    stick(4, 0.0)
    press(pygame.K_w)  # the keys add to the sticks, clipped
    assert pilot.act(OBS, {})[0] == 1
    press(pygame.K_SPACE)
    np.testing.assert_array_equal(pilot.act(OBS, {}), np.zeros(4))


def test_caller_owned_event_loop():
    p = KeyboardPilot(pump_events=False)
    pygame.event.clear()
    press(pygame.K_w)
    np.testing.assert_array_equal(p.act(OBS, {}), np.zeros(4))  # the queue is not this pilot's
    p.handle_events(pygame.event.get())
    np.testing.assert_array_equal(p.act(OBS, {}), [1, 0, 0, 0])
    np.testing.assert_array_equal(p.command, [1, 0, 0, 0])
    p.close()
    p.close()  # twice is harmless
    assert pygame.display.get_surface() is None


def test_body_frame_turns_the_keys_with_the_heading():
    from conftest import frame_on

    from agents.pilots.keyboard import to_world
    from safeteleop_gym.sensors.presets import load_sensors

    layout = load_sensors("paper-sim")[0]
    facing_left = {"sensors": frame_on(layout, attitude=(0.0, 0.0, np.pi / 2))}
    body = KeyboardPilot(pump_events=False, window=False)
    world = KeyboardPilot(pump_events=False, window=False, frame="world")
    for p in (body, world):
        p.handle_event(pygame.event.Event(pygame.KEYDOWN, key=pygame.K_w, mod=0))
    np.testing.assert_allclose(body.act(OBS, facing_left), [0, 1, 0, 0], atol=1e-6)  # forward = +y
    np.testing.assert_allclose(world.act(OBS, facing_left), [1, 0, 0, 0])
    np.testing.assert_allclose(body.act(OBS, {}), [1, 0, 0, 0])  # no heading known: world axes
    diagonal = to_world(np.array([0.7071, 0.7071, 0.5, -1.0], np.float32), 0.3)
    assert np.hypot(*diagonal[:2]) == pytest.approx(1.0, abs=1e-4) and tuple(diagonal[2:]) == (0.5, -1.0)
    with pytest.raises(Exception, match="frame"):
        KeyboardPilot(window=False, frame="camera")
