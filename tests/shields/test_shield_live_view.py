"""The top-down live view: map slice, vehicle, cones, checked volume, threat banner."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import frame_on

from safeteleop_gym.occupancy_grid import OccupancyGrid
from safeteleop_gym.sensor_frame import SonarStatus
from safeteleop_gym.sensors.presets import load_sensors
from shields.base import Decision
from shields.fastslam import FREE, OCCUPIED
from shields.live_view import (
    BANNER_PX,
    ECHO_RGB,
    LEVEL_RGB,
    OCCUPIED_RGB,
    VEHICLE_RGB,
    LiveViewState,
    banner,
    draw_text,
    render_live_view,
)

LAYOUT = load_sensors("paper-sim")[0]
SIZE, HALF = 200, 10.0  # 0.1 m per pixel


def pixel(dx: float, dy: float) -> tuple[int, int]:
    """Row, column of the point (dx, dy) m from the vehicle."""
    return int((HALF - dy) / (2 * HALF) * SIZE), int((dx + HALF) / (2 * HALF) * SIZE)


def state(
    level="none",
    front=(SonarStatus.INVALID, math.nan),
    action=(0.0, 0.0, 0.0, 0.0),
    distance=math.inf,
    overridden=None,
):
    status = [front[0]] + [SonarStatus.INVALID] * 5
    ranges = [front[1]] + [math.nan] * 5
    frame = frame_on(LAYOUT, ranges, status)
    data = np.full((30, 30, 4), FREE, dtype=np.int8)
    data[20:22, 13:17, :] = OCCUPIED  # a block 5-7 m ahead (+x), y in [-2, 2)
    grid = OccupancyGrid(data, (-15.0, -15.0, 0.0), 1.0)
    overridden = level != "none" if overridden is None else overridden
    decision = Decision(
        level=level, overridden=overridden, pilot_action=np.array(action, float), distance=distance, cell="O"
    )
    return LiveViewState(
        name="fastslam",
        layout=LAYOUT,
        frame=frame,
        decision=decision,
        grid=grid,
        outside=0,
        position=np.array([0.0, 0.0, 1.5]),
        yaw=0.0,
    )


def test_image_shape_vehicle_and_map():
    img = render_live_view(state(), size=SIZE, half_extent=HALF)
    assert img.shape == (SIZE, SIZE, 3) and img.dtype == np.uint8
    assert tuple(img[pixel(-0.2, 0.1)]) == VEHICLE_RGB  # the hull disc (the heading tick points to +x)
    assert tuple(img[pixel(0.55, 0.0)]) == (255, 255, 255)
    assert tuple(img[pixel(6.0, -1.5)]) == OCCUPIED_RGB  # the block, in world orientation (x right)
    assert tuple(img[pixel(-6.0, -1.5)]) != OCCUPIED_RGB


@pytest.mark.parametrize("level", ["none", "slow", "stop", "evasive"])
def test_banner_shows_the_threat_level(level):
    img = render_live_view(state(level=level), size=SIZE, half_extent=HALF)
    assert tuple(img[1, SIZE - 2]) == LEVEL_RGB[level]
    assert BANNER_PX < SIZE


def test_echo_cone_and_checked_volume_are_drawn():
    plain = render_live_view(state(), size=SIZE, half_extent=HALF).astype(int)
    echo = render_live_view(state(front=(SonarStatus.VALID, 4.0)), size=SIZE, half_extent=HALF).astype(int)
    r, c = pixel(2.0, 0.2)
    toward = np.asarray(ECHO_RGB) - plain[r, c]
    assert (echo[r, c] - plain[r, c]) @ toward > 0  # tinted toward the echo colour
    assert np.array_equal(echo[pixel(4.6, 0.0)], plain[pixel(4.6, 0.0)])  # beyond the echo: untouched
    moving = render_live_view(
        state(level="slow", action=(0.0, 1.0, 0.0, 0.0), distance=3.0), size=SIZE, half_extent=HALF
    ).astype(int)
    r, c = pixel(0.0, 2.0)  # on the strip along +y, before the first non-free cell
    assert not np.array_equal(moving[r, c], plain[r, c])
    assert np.array_equal(moving[pixel(0.0, 5.0)], plain[pixel(0.0, 5.0)])  # beyond it: untouched


def test_banner_says_what_the_shield_did():
    """No 'STOP ... TTC 51.2 s' while hovering: numbers only for a motion, a level only for an override."""
    hover = Decision(level="stop", overridden=False, pilot_action=np.zeros(4), distance=0.4, ttc=51.2)
    assert banner("fastslam", hover) == ("fastslam  hover", "none")
    passing = Decision(level="none", pilot_action=np.array([0.2, 0, 0, 0]), distance=3.0, ttc=3.0)
    assert banner("fastslam", passing) == ("fastslam  pass  obstacle 3.0 m  TTC 3.0 s", "none")
    stop = Decision(
        level="stop", overridden=True, pilot_action=np.array([1.0, 0, 0, 0]), distance=1.2, ttc=0.3
    )
    text, level = banner("fastslam", stop.as_info())  # info["shield"] reads the same
    assert (text, level) == ("fastslam  STOP  obstacle 1.2 m  TTC 0.3 s", "stop")
    faulty = Decision(level="stop", overridden=True, pilot_action=np.full(4, np.nan), fault="non-finite")
    assert banner("px4", faulty)[0] == "px4  STOP  FAULT: non-finite"


def test_draw_text_and_validation():
    img = np.zeros((20, 100, 3), dtype=np.uint8)
    end = draw_text(img, "SLOW 1.5", 2, 2, rgb=(255, 0, 0))
    assert 30 < end < 100 and img[..., 0].any() and not img[..., 1].any()  # anti-aliased glyphs, in red
    assert len(np.unique(img[..., 0])) > 2
    with pytest.raises(ValueError, match="size"):
        render_live_view(state(), size=10)
    with pytest.raises(ValueError, match="half_extent"):
        render_live_view(state(), half_extent=0.0)
