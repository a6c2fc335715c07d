"""A top-down live view of a shield, for people: what it knows and what it decides.

:func:`render_live_view` draws, centred on the vehicle, north (+y) up, ``2 * half_extent`` m
across:

* the map slice at the vehicle's altitude: the best particle's map for ``fastslam``, the ground
  truth for ``oracle`` (light: free, grey: unknown, dark: occupied); shields without a map show
  a plain grey field;
* the sonar cones (horizontal ones), each out to its reading: orange for an echo, pale blue for
  no echo (free out to max range), a short red stub for an invalid reading;
* for ``px4``, its distance bins as dots;
* the checked volume (Fig. 4): the strip of width ``b`` along the pilot's commanded direction, up
  to the first non-free cell (or the visibility bound), tinted by the threat level, and a bar at
  that first cell;
* the vehicle: a disc of its hull radius and a heading tick;
* a banner with the shield, the threat level (green none, yellow slow, orange stop, red evasive),
  the distance and TTC, and ``AP`` while active perception turns the vehicle.

Pure numpy (no figure, no GUI): about 10 ms for 480 x 480 pixels, so teleop can redraw it every
control period. Returns an ``(size, size, 3)`` uint8 RGB array.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from safeteleop_gym.geometry import rotation
from safeteleop_gym.occupancy_grid import OccupancyGrid
from safeteleop_gym.sensor_frame import SensorFrame, SensorLayout, SonarStatus

FREE_RGB = (236, 236, 232)
UNKNOWN_RGB = (150, 150, 150)
OCCUPIED_RGB = (35, 35, 40)
NO_MAP_RGB = (170, 170, 170)
LEVEL_RGB = {"none": (60, 170, 75), "slow": (235, 195, 40), "stop": (240, 125, 30), "evasive": (215, 40, 40)}
ECHO_RGB = (255, 160, 50)
NO_ECHO_RGB = (110, 170, 255)
INVALID_RGB = (220, 40, 40)
VEHICLE_RGB = (40, 80, 210)
BANNER_PX = 26

BANNER_TEXT_PT = 10.0
"""Banner text size, points at 96 dpi (matplotlib's FreeType rasterizer, DejaVu Sans Bold)."""
NO_MOTION = 1e-3
"""A command below this (normalised units, every axis) is a hover: no direction, no TTC to show."""


def banner(name: str, decision: Any) -> tuple[str, str]:
    """The banner's text and colour level for a shield's last decision, as teleop shows it too.

    ``decision`` is a :class:`~shields.base.Decision` or its ``info["shield"]`` dict. The text says
    what the shield *did*: the level (``STOP``) with its distance and TTC only when it overrode the
    pilot; ``pass`` with the distance and TTC of the commanded motion when it let the command
    through; ``hover`` when the pilot commands no motion, which has no direction to measure a
    distance along and no time to collision, whatever level the block computed for it.
    """
    if decision is None:
        return name, "none"
    get = decision.get if isinstance(decision, Mapping) else lambda key: getattr(decision, key, None)
    pilot = np.asarray(get("pilot_action"), dtype=np.float64)
    moving = (
        pilot.shape == (4,)
        and bool(np.all(np.isfinite(pilot)))
        and bool(np.any(np.abs(pilot[:3]) > NO_MOTION))
    )
    dist, ttc = float(get("distance")), float(get("ttc"))
    numbers = (f"  obstacle {dist:.1f} m" if math.isfinite(dist) else "") + (
        f"  TTC {ttc:.1f} s" if math.isfinite(ttc) else ""
    )
    if get("overridden"):
        level = str(get("level"))
        text = f"{name}  {level.upper()}{numbers}"
    elif moving:
        text, level = f"{name}  pass{numbers}", "none"
    else:
        text, level = f"{name}  hover", "none"
    if get("active_perception"):
        text += "  turning to look (AP)"
    if get("fault"):
        text += f"  FAULT: {get('fault')}"
    return text, level


_FONT: list = []


def draw_text(
    image: np.ndarray, text: str, row: int, col: int, rgb=(255, 255, 255), points: float = BANNER_TEXT_PT
) -> int:
    """Write ``text`` into ``image`` at (row, col), anti-aliased; returns the end column.

    The glyphs come from matplotlib's FreeType rasterizer (``matplotlib.ft2font``, the one its Agg
    backend uses) with its bundled DejaVu Sans Bold: no figure, no GUI.
    """
    if not _FONT:
        from matplotlib import font_manager
        from matplotlib.ft2font import FT2Font

        _FONT.append(
            FT2Font(font_manager.findfont(font_manager.FontProperties(family="DejaVu Sans", weight="bold")))
        )
    font = _FONT[0]
    font.set_size(points, 96)
    font.set_text(text)
    font.draw_glyphs_to_bitmap(antialiased=True)
    glyphs = np.asarray(font.get_image())
    h, w = image.shape[:2]
    r1, c1 = min(h, row + glyphs.shape[0]), min(w, col + glyphs.shape[1])
    if r1 > row and c1 > col:
        alpha = glyphs[: r1 - row, : c1 - col, None].astype(np.uint16)
        region = image[row:r1, col:c1]
        region[:] = (region * (255 - alpha) + np.asarray(rgb, dtype=np.uint16) * alpha) // 255
    return col + glyphs.shape[1]


@dataclass
class LiveViewState:
    """Everything the live view draws, gathered from a shield.

    Attributes
    ----------
    name : str
        Shield name.
    layout : SensorLayout
    frame : SensorFrame or None
        The newest sensor frame.
    decision : Decision or None
        The last decision.
    grid : OccupancyGrid or None
        int8 classes to slice (None: no map).
    outside : int
        Class beyond the grid.
    position : ndarray (3,)
        Where the vehicle is in the grid's frame (NaN: unknown; the map is then not drawn).
    yaw : float
        Heading, rad.
    square_side, visibility, hull_radius : float
        ``b``, ``a`` and the hull radius, m.
    bins : (angles, distances) or None
        PX4 body-frame bins.
    """

    name: str
    layout: SensorLayout
    frame: SensorFrame | None = None
    decision: Any = None
    grid: OccupancyGrid | None = None
    outside: int = 0
    position: np.ndarray | None = None
    yaw: float = 0.0
    square_side: float = 0.7
    visibility: float = 6.9
    hull_radius: float = 0.3
    bins: tuple[np.ndarray, np.ndarray] | None = None

    @classmethod
    def from_shield(cls, shield: Any) -> LiveViewState:
        """Gather the state from a shield of this package (others show sonars and decision only)."""
        config = getattr(shield, "config", None)
        layout = getattr(shield, "layout", None)
        frame = getattr(shield, "last_frame", None)
        if layout is None and frame is not None:
            layout = frame.layout
        view_map = getattr(shield, "view_map", None)
        grid, outside = (None, 0)
        m = view_map() if callable(view_map) else None
        if m is not None:
            grid, outside = m
        view_pose = getattr(shield, "view_pose", None)
        if callable(view_pose):
            position, yaw = view_pose()
        else:
            position = np.full(3, np.nan)
            yaw = float(frame.attitude[2]) if frame is not None else 0.0
        view_bins = getattr(shield, "view_bins", None)
        return cls(
            name=str(getattr(shield, "name", type(shield).__name__)),
            layout=layout,
            frame=frame,
            decision=getattr(shield, "last_decision", None),
            grid=grid,
            outside=outside,
            position=np.asarray(position, dtype=np.float64),
            yaw=float(yaw) if math.isfinite(yaw) else 0.0,
            square_side=float(getattr(config, "square_side", 0.7)),
            visibility=float(getattr(config, "visibility", 6.9)),
            hull_radius=float(getattr(config, "hull_radius", 0.3)),
            bins=view_bins() if callable(view_bins) else None,
        )


_GEOMETRY_CACHE: dict[tuple[int, float], tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = {}


def _geometry(size: int, half_extent: float):
    """Pixel-centre coordinates ``s`` (m, one axis), and offsets ``dx``, ``dy`` and radius from the
    vehicle (m, whole image; float32, computed once per image size)."""
    key = (size, half_extent)
    if key not in _GEOMETRY_CACHE:
        if len(_GEOMETRY_CACHE) > 4:
            _GEOMETRY_CACHE.clear()
        s = ((np.arange(size) + 0.5) / size * 2.0 * half_extent - half_extent).astype(np.float32)
        dx = np.broadcast_to(s[None, :], (size, size))
        dy = np.broadcast_to(-s[:, None], (size, size))
        _GEOMETRY_CACHE[key] = (s, dx, dy, np.hypot(dx, dy))
    return _GEOMETRY_CACHE[key]


class _Canvas:
    """The image and its metric frame; every shape is drawn inside its own bounding box only."""

    def __init__(self, image: np.ndarray, half_extent: float) -> None:
        self.image = image
        self.size = image.shape[0]
        self.half = half_extent
        self.ppm = self.size / (2.0 * half_extent)
        _, self.dx, self.dy, self.radius = _geometry(self.size, half_extent)

    def window(self, xs, ys) -> tuple[slice, slice] | None:
        """Rows and columns of the pixels within the bounding box of points ``xs``, ``ys`` (m)."""
        c0 = max(0, int((min(xs) + self.half) * self.ppm))
        c1 = min(self.size, int((max(xs) + self.half) * self.ppm) + 2)
        r0 = max(0, int((self.half - max(ys)) * self.ppm))
        r1 = min(self.size, int((self.half - min(ys)) * self.ppm) + 2)
        return (slice(r0, r1), slice(c0, c1)) if r1 > r0 and c1 > c0 else None

    def blend(self, win: tuple[slice, slice], mask: np.ndarray, rgb, alpha: float) -> None:
        """Mix ``rgb`` into the window's pixels under ``mask`` with weight ``alpha``."""
        if not mask.any():
            return
        region = self.image[win]
        if alpha >= 1.0:
            region[mask] = rgb
            return
        a = int(round(alpha * 256))
        mixed = region[mask].astype(np.uint16) * (256 - a) + np.asarray(rgb, dtype=np.uint16) * a
        region[mask] = (mixed >> 8).astype(np.uint8)


def _map_slice(state: LiveViewState, size: int, half_extent: float) -> np.ndarray:
    """The map at the vehicle's altitude as (size, size, 3) uint8 (a plain field without a map)."""
    image = np.empty((size, size, 3), dtype=np.uint8)
    image[:] = NO_MAP_RGB
    pos = state.position if state.position is not None else np.full(3, np.nan)
    grid = state.grid
    if grid is None or not np.all(np.isfinite(pos)):
        return image
    s = _geometry(size, half_extent)[0].astype(np.float64)
    res = grid.resolution
    nx, ny, nz = grid.shape
    k = int(math.floor((pos[2] - grid.origin[2]) / res))
    if not 0 <= k < nz:
        image[:] = _PALETTE[int(np.sign(state.outside)) + 1]
        return image
    # Pixels map to cells monotonically (columns: +x, rows: -y), so the slice is drawn per cell
    # run: the few cells in view are looked up once and each repeated over its pixels.
    i = np.floor((pos[0] + s - grid.origin[0]) / res).astype(np.int64)
    j = np.floor((pos[1] - s - grid.origin[1]) / res).astype(np.int64)
    ci, col_runs = np.unique(i, return_counts=True)
    cj, row_runs = _runs(j)
    cls = np.full((cj.size, ci.size), state.outside, dtype=np.int8)
    ok_i, ok_j = (ci >= 0) & (ci < nx), (cj >= 0) & (cj < ny)
    cls[np.ix_(ok_j, ok_i)] = np.asarray(grid.data[ci[ok_i][None, :], cj[ok_j][:, None], k], dtype=np.int8)
    cells = _PALETTE[np.sign(cls).astype(np.int64) + 1]
    return np.repeat(np.repeat(cells, row_runs, axis=0), col_runs, axis=1)


def _runs(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The values of a monotonic sequence's runs, in order, and each run's length."""
    starts = np.flatnonzero(np.r_[True, values[1:] != values[:-1]])
    return values[starts], np.diff(np.r_[starts, values.size])


_PALETTE = np.array([FREE_RGB, UNKNOWN_RGB, OCCUPIED_RGB], dtype=np.uint8)
"""Colour by class sign: free (< 0), unknown (0), occupied (> 0)."""


def render_live_view(
    state: LiveViewState, size: int = 480, half_extent: float = 8.0, text: bool = True
) -> np.ndarray:
    """Draw ``state`` (see the module docstring) as an ``(size, size, 3)`` uint8 image.

    Parameters
    ----------
    state : LiveViewState
    size : int
        Image side, pixels (>= 64).
    half_extent : float
        Half the side of the square shown, m (> 0).
    text : bool
        Write the banner's text (:func:`banner`); teleop passes False and writes it with pygame.
    """
    if not (isinstance(size, (int, np.integer)) and size >= 64):
        raise ValueError(f"size: must be an integer >= 64 pixels, got {size!r}")
    if not (math.isfinite(half_extent) and half_extent > 0):
        raise ValueError(f"half_extent: must be a positive number of metres, got {half_extent!r}")
    size, half_extent = int(size), float(half_extent)
    canvas = _Canvas(_map_slice(state, size, half_extent), half_extent)
    dx, dy, radius = canvas.dx, canvas.dy, canvas.radius

    # Sonar cones (horizontal ones), in the world frame.
    frame = state.frame
    if frame is not None and state.layout is not None and np.all(np.isfinite(frame.attitude)):
        rot = rotation(*(float(x) for x in frame.attitude))
        for n in range(state.layout.n):
            d_w = rot @ state.layout.directions[n]
            if math.hypot(d_w[0], d_w[1]) < math.sqrt(0.5):
                continue
            az = math.atan2(d_w[1], d_w[0])
            half = 0.5 * float(state.layout.fov[n])
            status = int(frame.sonar_status[n])
            if status == SonarStatus.VALID:
                reach, rgb, alpha = float(frame.sonar_range[n]), ECHO_RGB, 0.45
            elif status == SonarStatus.NO_ECHO:
                reach, rgb, alpha = float(state.layout.max_range[n]), NO_ECHO_RGB, 0.35
            else:
                reach, rgb, alpha = 0.6, INVALID_RGB, 0.6
            if not math.isfinite(reach):
                continue
            angles = (az - half, az, az + half)
            win = canvas.window(
                [0.0, *(reach * math.cos(a) for a in angles)], [0.0, *(reach * math.sin(a) for a in angles)]
            )
            if win is None:
                continue
            r = radius[win]
            along = dx[win] * math.cos(az) + dy[win] * math.sin(az)
            canvas.blend(win, (along >= r * math.cos(half)) & (r <= reach), rgb, alpha)

    # PX4 bins.
    if state.bins is not None:
        angles, distances = state.bins
        for a, dist in zip(angles, distances, strict=True):
            if math.isfinite(dist):
                w = state.yaw + float(a)
                bx, by = dist * math.cos(w), dist * math.sin(w)
                win = canvas.window([bx - 0.12, bx + 0.12], [by - 0.12, by + 0.12])
                if win is not None:
                    canvas.blend(win, np.hypot(dx[win] - bx, dy[win] - by) <= 0.12, OCCUPIED_RGB, 0.9)

    # The checked volume along the pilot's command.
    decision = state.decision
    shown, level = banner(state.name, decision)
    level_rgb = LEVEL_RGB.get(level, LEVEL_RGB["none"])
    strip_rgb = LEVEL_RGB.get(getattr(decision, "level", "none"), LEVEL_RGB["none"])
    if decision is not None:
        pa = np.asarray(decision.pilot_action, dtype=np.float64)
        if pa.shape == (4,) and np.all(np.isfinite(pa[:2])) and math.hypot(pa[0], pa[1]) > NO_MOTION:
            ux, uy = pa[0] / math.hypot(pa[0], pa[1]), pa[1] / math.hypot(pa[0], pa[1])
            dist = float(decision.distance)
            length = min(dist, state.visibility) if math.isfinite(dist) else state.visibility
            w = 0.5 * state.square_side
            win = canvas.window(
                [w * -uy, -w * -uy, length * ux + w * -uy, length * ux - w * -uy],
                [w * ux, -w * ux, length * uy + w * ux, length * uy - w * ux],
            )
            if win is not None:
                along = dx[win] * ux + dy[win] * uy
                across = np.abs(-dx[win] * uy + dy[win] * ux)
                canvas.blend(win, (along >= 0) & (along <= length) & (across <= w), strip_rgb, 0.45)
            if math.isfinite(dist) and dist <= state.visibility:
                reach = w + 0.3
                win = canvas.window(
                    [dist * ux - reach, dist * ux + reach], [dist * uy - reach, dist * uy + reach]
                )
                if win is not None:
                    along = dx[win] * ux + dy[win] * uy
                    across = np.abs(-dx[win] * uy + dy[win] * ux)
                    canvas.blend(win, (np.abs(along - dist) <= 0.06) & (across <= reach), (200, 0, 0), 0.9)

    # The vehicle.
    hull = state.hull_radius
    win = canvas.window([-2 * hull, 2 * hull], [-2 * hull, 2 * hull])
    if win is not None:
        canvas.blend(win, radius[win] <= hull, VEHICLE_RGB, 1.0)
        hx, hy = math.cos(state.yaw), math.sin(state.yaw)
        along = dx[win] * hx + dy[win] * hy
        tick = (along >= 0) & (along <= 2.0 * hull) & (np.abs(-dx[win] * hy + dy[win] * hx) <= 0.05)
        canvas.blend(win, tick, (255, 255, 255), 1.0)

    out = canvas.image
    out[:BANNER_PX] = level_rgb
    if text:
        draw_text(out, shown, 5, 6, rgb=(0, 0, 0) if level in ("slow", "stop") else (255, 255, 255))
    return out
