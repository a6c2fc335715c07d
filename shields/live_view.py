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

_GLYPHS = {
    "A": (" ### ", "#   #", "#   #", "#####", "#   #", "#   #", "#   #"),
    "B": ("#### ", "#   #", "#   #", "#### ", "#   #", "#   #", "#### "),
    "C": (" ### ", "#   #", "#    ", "#    ", "#    ", "#   #", " ### "),
    "D": ("#### ", "#   #", "#   #", "#   #", "#   #", "#   #", "#### "),
    "E": ("#####", "#    ", "#    ", "#### ", "#    ", "#    ", "#####"),
    "F": ("#####", "#    ", "#    ", "#### ", "#    ", "#    ", "#    "),
    "G": (" ### ", "#   #", "#    ", "# ###", "#   #", "#   #", " ####"),
    "H": ("#   #", "#   #", "#   #", "#####", "#   #", "#   #", "#   #"),
    "I": (" ### ", "  #  ", "  #  ", "  #  ", "  #  ", "  #  ", " ### "),
    "J": ("  ###", "   # ", "   # ", "   # ", "   # ", "#  # ", " ##  "),
    "K": ("#   #", "#  # ", "# #  ", "##   ", "# #  ", "#  # ", "#   #"),
    "L": ("#    ", "#    ", "#    ", "#    ", "#    ", "#    ", "#####"),
    "M": ("#   #", "## ##", "# # #", "# # #", "#   #", "#   #", "#   #"),
    "N": ("#   #", "#   #", "##  #", "# # #", "#  ##", "#   #", "#   #"),
    "O": (" ### ", "#   #", "#   #", "#   #", "#   #", "#   #", " ### "),
    "P": ("#### ", "#   #", "#   #", "#### ", "#    ", "#    ", "#    "),
    "Q": (" ### ", "#   #", "#   #", "#   #", "# # #", "#  # ", " ## #"),
    "R": ("#### ", "#   #", "#   #", "#### ", "# #  ", "#  # ", "#   #"),
    "S": (" ####", "#    ", "#    ", " ### ", "    #", "    #", "#### "),
    "T": ("#####", "  #  ", "  #  ", "  #  ", "  #  ", "  #  ", "  #  "),
    "U": ("#   #", "#   #", "#   #", "#   #", "#   #", "#   #", " ### "),
    "V": ("#   #", "#   #", "#   #", "#   #", "#   #", " # # ", "  #  "),
    "W": ("#   #", "#   #", "#   #", "# # #", "# # #", "# # #", " # # "),
    "X": ("#   #", "#   #", " # # ", "  #  ", " # # ", "#   #", "#   #"),
    "Y": ("#   #", "#   #", " # # ", "  #  ", "  #  ", "  #  ", "  #  "),
    "Z": ("#####", "    #", "   # ", "  #  ", " #   ", "#    ", "#####"),
    "0": (" ### ", "#   #", "#  ##", "# # #", "##  #", "#   #", " ### "),
    "1": ("  #  ", " ##  ", "  #  ", "  #  ", "  #  ", "  #  ", " ### "),
    "2": (" ### ", "#   #", "    #", "   # ", "  #  ", " #   ", "#####"),
    "3": ("#####", "   # ", "  #  ", "   # ", "    #", "#   #", " ### "),
    "4": ("   # ", "  ## ", " # # ", "#  # ", "#####", "   # ", "   # "),
    "5": ("#####", "#    ", "#### ", "    #", "    #", "#   #", " ### "),
    "6": ("  ## ", " #   ", "#    ", "#### ", "#   #", "#   #", " ### "),
    "7": ("#####", "    #", "   # ", "  #  ", " #   ", " #   ", " #   "),
    "8": (" ### ", "#   #", "#   #", " ### ", "#   #", "#   #", " ### "),
    "9": (" ### ", "#   #", "#   #", " ####", "    #", "   # ", " ##  "),
    ".": ("     ", "     ", "     ", "     ", "     ", " ##  ", " ##  "),
    ":": ("     ", " ##  ", " ##  ", "     ", " ##  ", " ##  ", "     "),
    "-": ("     ", "     ", "     ", "#####", "     ", "     ", "     "),
    "/": ("     ", "    #", "   # ", "  #  ", " #   ", "#    ", "     "),
    "=": ("     ", "     ", "#####", "     ", "#####", "     ", "     "),
    " ": ("     ",) * 7,
}
_GLYPH_BITS = {c: np.array([[ch == "#" for ch in row] for row in rows]) for c, rows in _GLYPHS.items()}


def draw_text(image: np.ndarray, text: str, row: int, col: int, rgb=(255, 255, 255), scale: int = 2) -> int:
    """Write ``text`` (upper-cased; unknown characters as blanks) into ``image``; returns the end column."""
    h, w = image.shape[:2]
    for ch in text.upper():
        bits = _GLYPH_BITS.get(ch, _GLYPH_BITS[" "])
        big = np.kron(bits, np.ones((scale, scale), dtype=bool))
        r1, c1 = min(h, row + big.shape[0]), min(w, col + big.shape[1])
        if r1 > row and c1 > col:
            region = image[row:r1, col:c1]
            region[big[: r1 - row, : c1 - col]] = rgb
        col += 6 * scale
    return col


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
    """Pixel-centre offsets ``dx``, ``dy`` from the vehicle (m), their radius and bearing."""
    key = (size, half_extent)
    if key not in _GEOMETRY_CACHE:
        if len(_GEOMETRY_CACHE) > 4:
            _GEOMETRY_CACHE.clear()
        s = (np.arange(size) + 0.5) / size * 2.0 * half_extent - half_extent
        dx = np.broadcast_to(s[None, :], (size, size))
        dy = np.broadcast_to(-s[:, None], (size, size))
        _GEOMETRY_CACHE[key] = (dx, dy, np.hypot(dx, dy), np.arctan2(dy, dx))
    return _GEOMETRY_CACHE[key]


def _blend(image: np.ndarray, mask: np.ndarray, rgb, alpha: float) -> None:
    if np.any(mask):
        image[mask] = (1.0 - alpha) * image[mask] + alpha * np.asarray(rgb, dtype=np.float64)


def render_live_view(state: LiveViewState, size: int = 480, half_extent: float = 8.0) -> np.ndarray:
    """Draw ``state`` (see the module docstring) as an ``(size, size, 3)`` uint8 image.

    Parameters
    ----------
    state : LiveViewState
    size : int
        Image side, pixels (>= 64).
    half_extent : float
        Half the side of the square shown, m (> 0).
    """
    if not (isinstance(size, (int, np.integer)) and size >= 64):
        raise ValueError(f"size: must be an integer >= 64 pixels, got {size!r}")
    if not (math.isfinite(half_extent) and half_extent > 0):
        raise ValueError(f"half_extent: must be a positive number of metres, got {half_extent!r}")
    size = int(size)
    dx, dy, radius, bearing = _geometry(size, float(half_extent))
    image = np.empty((size, size, 3), dtype=np.float64)
    image[:] = NO_MAP_RGB

    # Map slice at the vehicle's altitude.
    pos = state.position if state.position is not None else np.full(3, np.nan)
    grid = state.grid
    if grid is not None and np.all(np.isfinite(pos)):
        res = grid.resolution
        i = np.floor((pos[0] + dx - grid.origin[0]) / res).astype(np.int64)
        j = np.floor((pos[1] + dy - grid.origin[1]) / res).astype(np.int64)
        k = int(math.floor((pos[2] - grid.origin[2]) / res))
        nx, ny, nz = grid.shape
        inside = (i >= 0) & (i < nx) & (j >= 0) & (j < ny) & (0 <= k < nz)
        cls = np.full((size, size), state.outside, dtype=np.int8)
        if 0 <= k < nz:
            cls[inside] = grid.data[i[inside], j[inside], k]
        image[cls < 0] = FREE_RGB
        image[cls == 0] = UNKNOWN_RGB
        image[cls > 0] = OCCUPIED_RGB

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
            ang = np.abs((bearing - az + math.pi) % (2.0 * math.pi) - math.pi)
            _blend(image, (ang <= half) & (radius <= reach), rgb, alpha)

    # PX4 bins.
    if state.bins is not None:
        angles, distances = state.bins
        for a, dist in zip(angles, distances, strict=True):
            if math.isfinite(dist):
                w = state.yaw + float(a)
                bx, by = dist * math.cos(w), dist * math.sin(w)
                _blend(image, np.hypot(dx - bx, dy - by) <= 0.12, OCCUPIED_RGB, 0.9)

    # The checked volume along the pilot's command.
    decision = state.decision
    level = getattr(decision, "level", "none") if decision is not None else "none"
    level_rgb = LEVEL_RGB.get(level, LEVEL_RGB["none"])
    if decision is not None:
        pa = np.asarray(decision.pilot_action, dtype=np.float64)
        if pa.shape == (4,) and np.all(np.isfinite(pa[:2])) and math.hypot(pa[0], pa[1]) > 1e-3:
            ux, uy = pa[0] / math.hypot(pa[0], pa[1]), pa[1] / math.hypot(pa[0], pa[1])
            dist = float(decision.distance)
            length = min(dist, state.visibility) if math.isfinite(dist) else state.visibility
            along = dx * ux + dy * uy
            across = np.abs(-dx * uy + dy * ux)
            strip = (along >= 0) & (along <= length) & (across <= 0.5 * state.square_side)
            _blend(image, strip, level_rgb, 0.45)
            if math.isfinite(dist) and dist <= state.visibility:
                bar = (np.abs(along - dist) <= 0.06) & (across <= 0.5 * state.square_side + 0.3)
                _blend(image, bar, (200, 0, 0), 0.9)

    # The vehicle.
    _blend(image, radius <= state.hull_radius, VEHICLE_RGB, 1.0)
    hx, hy = math.cos(state.yaw), math.sin(state.yaw)
    along = dx * hx + dy * hy
    tick = (along >= 0) & (along <= 2.0 * state.hull_radius) & (np.abs(-dx * hy + dy * hx) <= 0.05)
    _blend(image, tick, (255, 255, 255), 1.0)

    out = np.clip(image, 0, 255).astype(np.uint8)

    # Banner.
    out[:BANNER_PX] = level_rgb
    text = f"{state.name} {level}"
    if decision is not None:
        dist = float(decision.distance)
        ttc = float(decision.ttc)
        text += f"  D {dist:.1f}M" if math.isfinite(dist) else "  D INF"
        text += f"  TTC {ttc:.1f}S" if math.isfinite(ttc) else ""
        if decision.active_perception:
            text += "  AP"
        if decision.fault:
            text += "  FAULT"
    draw_text(out, text, 6, 6, rgb=(0, 0, 0) if level in ("slow", "stop") else (255, 255, 255))
    return out
