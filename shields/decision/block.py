"""The decision block (paper Fig. 2): active perception, volume check and classifier in one step.

Inputs: a map of cell classes (Free/Unknown/Occupied, eq. 6), the vehicle's position, velocity
(the filter's predict step) and yaw, and the pilot's action. One step:

1. **Command check.** Along the pilot's desired velocity ``v_p`` the volume check (Fig. 4) finds
   the first occupied and the first unknown cell; the obstacle distance ``d_p`` is the nearer of
   the occupied cell and an unknown cell within TH. The command's speed is capped at
   ``v_allow(d_p)``, the largest speed from which the vehicle still stops with its clearance
   (see :mod:`.threat_levels`); the capped command is at the Slow level, a zero cap at Stop.
2. **Active perception** (Fig. 3). If the first non-free cell along ``v_p`` is Unknown and no
   sonar faces ``v_p``, the yaw rate turns the nearest sonar toward it.
3. **Current check.** Along the current velocity ``v_c`` the volume check gives ``d_c`` and the
   classifier (Fig. 5) a level from ``TTC = d_c / |v_c|``.
4. **Multiplexer** (Fig. 2, the classifier's choice of input). The more severe level decides:

   * Evasive (current velocity only: a still vehicle has nothing to evade): a brief reverse
     ``-evasive_speed * v_c / |v_c|``, itself capped by ``v_allow`` of the volume behind;
   * Stop: hover, if the pilot's command has a component along ``v_c`` (a command away from the
     threat brakes at least as hard as hover, and is let through within its own cap);
   * Slow: the pilot's direction at speed ``min(|v_p|, v_allow(d_p), k(TTC) |v_c| / cos)``, where
     ``cos`` is the cosine between ``v_p`` and ``v_c``, so the command's component along the
     current motion is the paper's ``k(TTC) v_current``;
   * No action: the pilot's command.

Every velocity sent along a direction is at most ``v_allow`` of the obstacle distance along that
direction, so the shield never commands a speed toward a known obstacle from which it could not
stop; the speed is non-decreasing in every obstacle distance, so a closer obstacle is never treated
more leniently. ``tests/shields/decision/test_decision_properties.py`` checks both.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from safeteleop_gym.action_scales import ActionScales, PilotCommand, float32_rounded
from safeteleop_gym.occupancy_grid import UNKNOWN, OccupancyGrid
from safeteleop_gym.sensor_frame import SensorLayout
from safeteleop_gym.shield_info import THREAT_LEVELS
from shields.base import Decision
from shields.decision import _kernels
from shields.decision.active_perception import INACTIVE, Perception, SonarRing, active_perception
from shields.decision.config import DecisionConfig
from shields.decision.threat_levels import StoppingModel, ThreatClassifier, ThreatLevel
from shields.decision.volume_check import VolumeHit

MIN_SPEED = 1e-3

SLIDE_ANGLES_DEG = (15.0, 30.0, 45.0, 60.0, 75.0)
"""Deflections to try, either side, when :attr:`DecisionBlock.slide_angles` is turned on: steps of
half a sonar's 30 deg cone up to 75 deg (90 would keep nothing of the command)."""
"""Speeds below this (m/s) count as no motion: no direction to check."""

_NO_HIT = VolumeHit(math.inf, math.inf)
_CELLS = ("F", "O", "U")  # decide_square's cell codes
_MIN_HORIZONTAL = math.sqrt(0.5)  # active perception's bound (shields.decision.active_perception)


class Arbitration(NamedTuple):
    """The multiplexer's outcome (physical units); a named tuple: built several times per step."""

    level: ThreatLevel
    level_current: ThreatLevel
    level_command: ThreatLevel
    k: float
    ttc_current: float
    ttc_command: float
    speed_limit: float
    velocity: tuple[float, float, float]
    pilot_speed_kept: bool


def _xyz(v) -> list[float]:
    """3 numbers as Python floats (a float64 (3,) array without a conversion)."""
    if type(v) is np.ndarray and v.dtype == np.float64 and v.shape == (3,):
        return v.tolist()
    return np.asarray(v, dtype=np.float64).reshape(3).tolist()


def kernel_action(pilot_action) -> tuple[np.ndarray, list[float]] | None:
    """The pilot's action as the kernels take it: ``(float64 (4,) array, its four Python floats)``;
    None for one they leave to the Python (not numeric, another shape, a non-finite value)."""
    try:
        given = np.array(pilot_action, dtype=np.float64)
    except (TypeError, ValueError):
        return None
    if given.shape != (4,):
        return None
    values = given.tolist()
    if not all(map(math.isfinite, values)):
        return None
    return given, values


def _norm(v: tuple[float, float, float]) -> float:
    return math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])


def fit_to_limits(v: tuple[float, float, float], max_speed: float, max_vertical_speed: float):
    """``v`` scaled down uniformly (direction kept) so that it lies within the vehicle's limits."""
    h = math.hypot(v[0], v[1])
    scale = 1.0
    if h > max_speed:
        scale = max_speed / h
    if abs(v[2]) * scale > max_vertical_speed:
        scale = max_vertical_speed / abs(v[2])
    return (v[0] * scale, v[1] * scale, v[2] * scale)


def arbitrate(
    classifier: ThreatClassifier,
    evasive_speed: float,
    pilot_velocity: tuple[float, float, float],
    current_velocity: tuple[float, float, float],
    command_distance: float,
    current_distance: float,
    distance_along: Callable[[tuple[float, float, float]], float],
    evasive_distance: float | None = None,
    rest_speed: float = MIN_SPEED,
) -> Arbitration:
    """Steps 1, 3 and 4 of the module docstring, given the obstacle distances.

    Parameters
    ----------
    classifier : ThreatClassifier
    evasive_speed : float
        m/s.
    pilot_velocity, current_velocity : (float, float, float)
        m/s, world frame.
    command_distance, current_distance : float
        Obstacle distance along each velocity, m (``inf``: none).
    distance_along : callable
        ``(unit direction) -> float``: obstacle distance along another direction, asked only when
        the applied velocity is not along the pilot's (Evasive, or a Slow/Stop projection).
    evasive_distance : float, optional
        The distance along the current velocity that may call for Evasive, m (``current_distance``
        when None); a larger one demotes an Evasive to Stop.
    rest_speed : float
        m/s: a current speed up to this is rest, with no level of its own.
    """
    sp = _norm(pilot_velocity)
    sc = _norm(current_velocity)
    if sc > rest_speed:
        level_c, k, ttc_c = classifier.classify(current_distance, sc)
        if (
            level_c == ThreatLevel.EVASIVE
            and evasive_distance is not None
            and evasive_distance >= classifier.evasive_distance(sc)
        ):
            level_c, k = ThreatLevel.STOP, 0.0
    else:
        level_c, k, ttc_c = ThreatLevel.NONE, 1.0, math.inf
    if sp > MIN_SPEED:
        allow = classifier.allowed_speed(command_distance)
        ttc_p = command_distance / sp
        if sp <= allow:
            level_p = ThreatLevel.NONE
        else:
            level_p = ThreatLevel.SLOW if allow > 0.0 else ThreatLevel.STOP
    else:
        allow, ttc_p, level_p = math.inf, math.inf, ThreatLevel.NONE
    level = max(level_c, level_p)

    def governed(v: tuple[float, float, float]) -> tuple[float, float, float]:
        # The speed cap along v's own direction: never faster than the vehicle can stop from.
        n = _norm(v)
        if n <= MIN_SPEED:
            return (0.0, 0.0, 0.0)
        u = (v[0] / n, v[1] / n, v[2] / n)
        s = min(n, classifier.allowed_speed(distance_along(u)))
        return (u[0] * s, u[1] * s, u[2] * s)

    if level_c == ThreatLevel.EVASIVE:
        v = governed(tuple(-x / sc * evasive_speed for x in current_velocity))
        return Arbitration(level, level_c, level_p, k, ttc_c, ttc_p, allow, v, False)
    if sp <= MIN_SPEED:
        return Arbitration(level, level_c, level_p, k, ttc_c, ttc_p, allow, (0.0, 0.0, 0.0), True)
    if level_c != ThreatLevel.NONE:
        # Slow / Stop on the current motion: the command may keep at most k |v_c| (Slow) or
        # nothing (Stop) of its component along v_c; the rest of the command stands.
        uc = (current_velocity[0] / sc, current_velocity[1] / sc, current_velocity[2] / sc)
        along = pilot_velocity[0] * uc[0] + pilot_velocity[1] * uc[1] + pilot_velocity[2] * uc[2]
        keep = 0.0 if level_c == ThreatLevel.STOP else k * sc
        if along > keep:
            cut = along - keep
            v = (
                pilot_velocity[0] - cut * uc[0],
                pilot_velocity[1] - cut * uc[1],
                pilot_velocity[2] - cut * uc[2],
            )
            return Arbitration(level, level_c, level_p, k, ttc_c, ttc_p, allow, governed(v), False)
    if sp <= allow:
        return Arbitration(level, level_c, level_p, k, ttc_c, ttc_p, allow, pilot_velocity, True)
    s = max(0.0, allow) / sp
    v = (pilot_velocity[0] * s, pilot_velocity[1] * s, pilot_velocity[2] * s)
    return Arbitration(level, level_c, level_p, k, ttc_c, ttc_p, allow, v, False)


def finish(
    name: str,
    scales: ActionScales,
    pilot: PilotCommand,
    arb: Arbitration,
    *,
    perception: Perception,
    distance: float,
    cell: str,
    position,
    velocity,
) -> Decision:
    """Build the :class:`Decision` from the multiplexer's outcome (step 4 into actions).

    ``distance`` and ``cell`` describe the first non-free cell along the motion shown in
    ``info["shield"]``; ``position`` and ``velocity`` are the shield's estimate.
    """
    given, clipped, _, fault = pilot
    if arb.pilot_speed_kept:
        applied = list(clipped)
    else:
        vx, vy, vz = fit_to_limits(arb.velocity, scales.max_speed, scales.max_vertical_speed)
        applied = scales.action(vx, vy, vz, 0.0)
        applied[3] = clipped[3]
    if perception.active:
        r = perception.yaw_rate / scales.max_yaw_rate
        applied[3] = float32_rounded([1.0 if r > 1.0 else -1.0 if r < -1.0 else r])[0]
    level = arb.level
    if fault is not None:  # a hover replaced the pilot's command: at least Stop
        level = max(level, ThreatLevel.STOP)
    return Decision.of(
        level=THREAT_LEVELS[level],
        overridden=fault is not None or applied != clipped,
        ttc=min(arb.ttc_current, arb.ttc_command),
        distance=distance,
        cell=cell,
        pilot_action=given,
        applied_action=np.array(applied, dtype=np.float32),
        active_perception=perception.active,
        fault=fault,
        shield=name,
        level_current=THREAT_LEVELS[arb.level_current],
        level_command=THREAT_LEVELS[arb.level_command],
        ttc_current=arb.ttc_current,
        ttc_command=arb.ttc_command,
        speed_limit=arb.speed_limit,
        position=position if isinstance(position, np.ndarray) else np.array(position, dtype=np.float64),
        velocity=np.array(velocity, dtype=np.float64),
        yaw_error=perception.yaw_error,
    )


def hover_decision(
    name: str, scales: ActionScales, given: np.ndarray, fault: str, position=None, velocity=None
):
    """A hover with ``fault`` recorded: the fallback when the inputs cannot be trusted."""
    nan3 = (math.nan, math.nan, math.nan)
    return Decision(
        level="stop",
        overridden=True,
        pilot_action=given,
        applied_action=np.zeros(4, dtype=np.float32),
        fault=fault,
        shield=name,
        level_command="stop",
        speed_limit=0.0,
        position=np.array(nan3 if position is None else position, dtype=np.float64),
        velocity=np.array(nan3 if velocity is None else velocity, dtype=np.float64),
    )


class DecisionBlock:
    """The decision block of Fig. 2 over a map of cell classes.

    Parameters
    ----------
    layout : SensorLayout
        The vehicle's sonars (for active perception).
    config : DecisionConfig, optional
        Parameters; the defaults when omitted.
    name : str
        Name written into each :class:`Decision`.
    """

    def __init__(self, layout: SensorLayout, config: DecisionConfig | None = None, name: str = "") -> None:
        if not isinstance(layout, SensorLayout):
            raise TypeError(f"layout: expected SensorLayout, got {type(layout).__name__}")
        self.config = DecisionConfig() if config is None else config
        if not isinstance(self.config, DecisionConfig):
            raise TypeError(f"config: expected DecisionConfig, got {type(self.config).__name__}")
        self.name = name
        self.layout = layout
        self.ring = SonarRing.from_layout(layout)
        c = self.config
        self.scales = c.action_scales
        self._half_side = 0.5 * c.square_side
        self._visibility = c.visibility
        self._step = c.check_step
        self._hull = c.volume == "hull"
        self.evasive_needs_occupied = False
        """Evasive only for an occupied cell within the evasive distance (unknown cells: Stop at most)."""
        self.hold_height = False
        """Slow, Stop and Evasive on the current motion command no vertical speed."""
        self.hold_height_at_rest = False
        """At rest, a horizontal command slowed or stopped flies none of the pilot's vertical: the
        centre is brought to the nearest horizontal cell face (see :meth:`_vertical`)."""
        self.recentre_time: float | None = 1.0
        """s: the time constant of that approach to the face (None: hold the height)."""
        self.recentre_deadband = 0.02
        """m: closer to the face than this, no vertical command."""
        self.rest_speed = MIN_SPEED
        """m/s: a current speed up to this is rest (no level from the current check)."""
        self.look_at_blocking_cell = False
        """Active perception faces the unknown cell that blocks the command, not the command's direction."""
        self.slide_angles: tuple[float, ...] = ()
        """Deflections (rad, tried on either side) of a command an occupied cell caps (:meth:`slide`)."""
        self.last_command_hit: VolumeHit = _NO_HIT
        self.last_current_hit: VolumeHit = _NO_HIT
        self.use_kernel = True
        """Run a step without options in one kernel (:func:`._kernels.decide_square`; the same
        decision as the Python, which runs otherwise and is its twin in the tests)."""
        self._square = self._square_args()

    def _square_args(self):
        """The fixed arguments of :func:`._kernels.decide_square`, or None if this configuration
        is not one it covers (the square volume, the package's classifier and braking model)."""
        c = self.config
        classifier = c.classifier
        scales = self.scales
        if (
            self._hull
            or type(classifier) is not ThreatClassifier
            or scales.max_yaw_rate != c.max_yaw_rate
            or not _kernels.hypot_is_python()
        ):
            return None
        stopping = classifier.stopping
        if type(stopping) is not StoppingModel:
            return None
        fp = np.zeros(_kernels.DP_SIZE)
        fp[_kernels.DP_HALF_SIDE] = self._half_side
        fp[_kernels.DP_VISIBILITY] = self._visibility
        fp[_kernels.DP_TH] = c.unknown_threshold
        fp[_kernels.DP_COVER] = c.cover_fraction
        fp[_kernels.DP_TAU] = c.perception_time_constant
        fp[_kernels.DP_MAX_YAW_RATE] = c.max_yaw_rate
        fp[_kernels.DP_EVASIVE_SPEED] = c.evasive_speed
        fp[_kernels.DP_HULL] = classifier.hull_radius
        fp[_kernels.DP_MARGIN] = classifier.margin
        fp[_kernels.DP_SLOW_HORIZON] = classifier.slow_horizon
        fp[_kernels.DP_DV] = stopping._dv
        fp[_kernels.DP_TOP_SPEED] = stopping.top_speed
        fp[_kernels.DP_MIN_SPEED] = MIN_SPEED
        fp[_kernels.DP_MIN_HORIZONTAL] = _MIN_HORIZONTAL
        fp[_kernels.DP_MAX_SPEED] = scales.max_speed
        fp[_kernels.DP_MAX_VERTICAL_SPEED] = scales.max_vertical_speed
        speeds = np.array(stopping._speeds, dtype=np.float64)
        distances = np.array(stopping._distances, dtype=np.float64)
        azimuth = np.array(self.ring.azimuth, dtype=np.float64)
        half_fov = np.array(self.ring.half_fov, dtype=np.float64)
        return fp, speeds, distances, azimuth, half_fov

    def sweep(
        self,
        grid: OccupancyGrid,
        outside: int,
        position: np.ndarray,
        direction: np.ndarray,
        radius: float | None = None,
        length: float | None = None,
    ) -> VolumeHit:
        """The volume check along unit ``direction`` from ``position`` (inputs already validated);
        with ``radius`` and ``length`` (m, ``volume="hull"`` only) a ball of that radius instead of
        ``b / 2``, swept that far instead of the visibility bound."""
        res = grid.resolution
        if self._hull:
            r = self._half_side if radius is None else radius
            length = self._visibility if length is None else length
            d_occ, d_unk = _kernels.sweep_hull(
                grid.data, grid.origin, res, outside, position, direction, r, length
            )
            return VolumeHit(d_occ, d_unk)
        step = self._step or 0.25 * res
        d_occ, d_unk = _kernels.sweep(
            grid.data, grid.origin, res, outside, position, direction, self._half_side, self._visibility, step
        )
        return VolumeHit(d_occ, d_unk)

    def blocking_cell_direction(self, grid: OccupancyGrid, outside: int, p: np.ndarray, u, distance: float):
        """Horizontal unit direction from ``p`` to the unknown cell the hull meets first along ``u``
        (at ``distance`` m, as the volume check reports it); ``u`` itself if none is found.

        The cones face the command, but the cell that stops it may lie beside the cone: near the
        vehicle the swept hull reaches cells up to its radius off the path, 25-30 deg off the
        boresight at a metre (a 30 deg cone sees 15). Turning toward that cell maps it.
        """
        res = grid.resolution
        radius = self._half_side
        s = max(distance - radius, 0.0)
        q = p + s * np.asarray(u, dtype=np.float64)
        origin = np.asarray(grid.origin, dtype=np.float64)
        lo = np.floor((q - radius - origin) / res).astype(np.int64)
        hi = np.floor((q + radius - origin) / res).astype(np.int64) + 1
        idx = np.stack(
            np.meshgrid(*[np.arange(a, b) for a, b in zip(lo, hi, strict=True)], indexing="ij"), -1
        )
        idx = idx.reshape(-1, 3)
        inside = np.all((idx >= 0) & (idx < np.array(grid.data.shape)), axis=1)
        cls = np.full(len(idx), outside, dtype=np.int64)
        cls[inside] = grid.data[idx[inside, 0], idx[inside, 1], idx[inside, 2]]
        idx = idx[cls == UNKNOWN]
        if len(idx) == 0:
            return u
        cell_lo = origin + idx * res
        near = np.clip(q, cell_lo, cell_lo + res) - q
        best = idx[int(np.argmin(np.einsum("ij,ij->i", near, near)))]
        w = origin + (best + 0.5) * res - p
        h = math.hypot(w[0], w[1])
        return u if h < 1e-9 else (w[0] / h, w[1] / h, 0.0)

    def slide(self, grid: OccupancyGrid, outside: int, p: np.ndarray, vp, obstacle: float):
        """A turn of the pilot's ``vp`` past the occupied cell that caps it (at ``obstacle`` m).

        Directions ``u`` turned by :attr:`slide_angles` about the vertical, nearest first, either
        way; the command kept along ``u`` is its projection ``(v_p . u) u``, capped by
        ``v_allow(d_u)`` of ``u``'s own obstacle distance. The first turn that passes the obstacle
        (its path's first obstacle, projected on the pilot's direction, lies at least a cell beyond
        the capping one) and whose projection the cap leaves whole wins; of the two sides, the one
        that gets farther. So the pilot pushing at a pillar passes beside it, on the side the
        pillar leaves open, at an oblique wall slides along it, and is turned while still at the
        stopping distance, where a small turn clears the obstacle. (The projection nearest the
        pilot's command at each step would not: slowing down straight on errs less than turning,
        until the vehicle is too close for any turn to clear.) When no turn is whole, the
        projection nearest the pilot's command, if nearer than the capped command itself, wins:
        so a turn never keeps more toward an obstacle than along itself allows.

        A turned direction must not approach an occupied cell nearer than ``r + m`` (the hull and
        the clearance the block keeps along the motion): such a cell is met at once. Otherwise
        sliding obliquely toward an obstacle the pilot is stopped at would creep into the
        clearance, which the straight command cannot; passing beside it is what the slide is for.

        A vehicle stopped within ``r + m`` of a face ahead (the map moved the obstacle, or it came
        into view late: the cap leaves the command nothing) approaches it along every such turn,
        and would hover there for good: then it steps sideways (a turn of 90 deg, approaching
        nothing within ``r + m``) at the speed of the widest turn, ``|v_p| cos(max slide angle)``,
        toward the side with more room, until a turn passes the face.

        Returns ``(v, hit)`` for the chosen direction, or None: the pilot's own direction.
        """
        c = self.config
        allow = c.classifier.allowed_speed
        th = c.unknown_threshold
        ball = c.hull_radius + c.margin
        sp2 = vp[0] * vp[0] + vp[1] * vp[1] + vp[2] * vp[2]
        sp = math.sqrt(sp2)
        s0 = min(sp, allow(obstacle))
        best_err = sp2 - 2.0 * s0 * sp + s0 * s0
        best = None
        hemmed = False  # every turn tried approaches an occupied cell within the clearance
        for a in self.slide_angles:
            whole = None
            for turn in (a, -a):
                ca, sa = math.cos(turn), math.sin(turn)
                w = (vp[0] * ca - vp[1] * sa, vp[0] * sa + vp[1] * ca, vp[2])
                n = _norm(w)
                u = (w[0] / n, w[1] / n, w[2] / n)
                proj = vp[0] * u[0] + vp[1] * u[1] + vp[2] * u[2]
                if proj <= 0.0:
                    continue
                ud = np.array(u)
                if self.sweep(grid, outside, p, ud, ball, ball).occupied == 0.0:
                    hemmed = True
                    continue  # toward an obstacle already within the clearance
                hit = self.sweep(grid, outside, p, ud)
                d = hit.obstacle(th)
                v = (u[0] * proj, u[1] * proj, u[2] * proj)
                reach = d * (proj / sp)  # how far along the pilot's direction this path gets
                if allow(d) >= proj and reach >= obstacle + grid.resolution:
                    if whole is None or reach > whole[0]:
                        whole = (reach, v, hit)
                    continue
                s = min(proj, allow(d))
                err = sp2 - 2.0 * s * proj + s * s
                if err < best_err:
                    best_err, best = err, (v, hit)
            if whole is not None:
                return whole[1], whole[2]
        if best is None and hemmed and s0 <= 0.0:  # stopped before the face, every turn into it
            return self._sidestep(grid, outside, p, vp, sp * math.cos(max(self.slide_angles)), ball)
        return best

    def _sidestep(self, grid: OccupancyGrid, outside: int, p: np.ndarray, vp, speed: float, ball: float):
        """The horizontal perpendicular of ``vp`` that approaches no occupied cell within ``ball`` and
        has more room ahead, at ``speed`` (capped by its own obstacle distance); None if neither."""
        h = math.hypot(vp[0], vp[1])
        if h < 1e-9:
            return None
        allow = self.config.classifier.allowed_speed
        th = self.config.unknown_threshold
        found = None
        for side in (1.0, -1.0):
            ud = np.array((-side * vp[1] / h, side * vp[0] / h, 0.0))
            if self.sweep(grid, outside, p, ud, ball, ball).occupied == 0.0:
                continue
            hit = self.sweep(grid, outside, p, ud)
            d = hit.obstacle(th)
            s = min(speed, allow(d))
            if s > 0.0 and (found is None or d > found[0]):
                found = (d, (ud[0] * s, ud[1] * s, 0.0), hit)
        return None if found is None else (found[1], found[2])

    def _vertical(self, arb: Arbitration, vz: float, grid, outside: int, p, vertical) -> Arbitration:
        """Add the vertical command to the horizontal outcome: held under an override, bounded by
        the measured floor and ceiling and by the first occupied cell above or below."""
        pilot_vz = vz

        def governed(vz: float) -> float:
            if vz == 0.0:
                return 0.0
            up = vz > 0.0
            d_occ = self.sweep(grid, outside, p, np.array((0.0, 0.0, 1.0 if up else -1.0))).occupied
            limit = min(
                vertical.allowed_speed(d_occ),
                vertical.allowed_speed(vertical.ceiling if up else vertical.floor),
            )
            return min(vz, limit) if up else max(vz, -limit)

        if self.hold_height and arb.level_current != ThreatLevel.NONE:
            vz = 0.0
        elif self.hold_height_at_rest and arb.level_command != ThreatLevel.NONE:
            # At rest, the horizontal command slowed or stopped: active perception turns the cones
            # to what holds it. A climb or a descent meanwhile takes the hull into a layer whose
            # cells beside it no sideways cone reaches (a 15 deg half-angle drops 0.5 m only 1.9 m
            # out): unknown within the hull's reach, held for good. The pilot's vertical is not
            # flown; the centre is brought to a horizontal cell face instead, the nearer one the
            # governor lets it approach: a ball of radius under one cell centred there lies in the
            # two layers either side of it, the layers the cones' lower and upper halves cross from
            # their first metre; on the way the ball stays within the layers it already reaches.
            # Any slowing cell, occupied too: a vertical command passed on some steps and not on
            # others chatters, and the command model, without the vehicle's delay and acceleration
            # limit, integrates the short descents the vehicle does not fly (est. z 1.4 m while the
            # vehicle climbed from 1.6 to 3.2 m on a train corridor flight).
            vz = 0.0 if self.recentre_time is None else self._toward_face(grid, float(p[2]), governed)
            return self._with_vz(arb, vz, pilot_vz, vz)
        wanted = vz
        vz = governed(vz)
        return self._with_vz(arb, vz, pilot_vz, wanted)

    def _toward_face(self, grid, z: float, governed) -> float:
        """Vertical speed bringing the centre (height ``z``) to the nearer horizontal cell face of
        ``grid`` that ``governed`` (the vertical bounds) lets it approach, over ``recentre_time``;
        0 within ``recentre_deadband`` of it, or where neither face may be approached."""
        res = float(grid.resolution)
        z0 = float(grid.origin[2])
        below = z0 + math.floor((z - z0) / res) * res
        for face in sorted((below, below + res), key=lambda f: abs(f - z)):
            off = face - z
            if abs(off) <= self.recentre_deadband:
                return 0.0
            vz = governed(off / self.recentre_time)
            if vz != 0.0:
                return vz
        return 0.0

    def _with_vz(self, arb: Arbitration, vz: float, pilot_vz: float, wanted: float) -> Arbitration:
        """``arb`` with the vertical speed ``vz`` (``wanted`` before the governor's bounds)."""
        v = arb.velocity
        if arb.pilot_speed_kept and vz == pilot_vz:
            return arb
        moving = vz != 0.0 or math.hypot(v[0], v[1]) > MIN_SPEED
        level = (
            arb.level if vz == wanted else max(arb.level, ThreatLevel.SLOW if moving else ThreatLevel.STOP)
        )
        return Arbitration(
            level,
            arb.level_current,
            arb.level_command,
            arb.k,
            arb.ttc_current,
            arb.ttc_command,
            arb.speed_limit,
            (v[0], v[1], vz),
            False,
        )

    def decide(
        self,
        grid: OccupancyGrid,
        position,
        velocity,
        yaw: float,
        pilot_action,
        outside: int = 0,
        vertical=None,
    ) -> Decision:
        """One step of Fig. 2.

        Parameters
        ----------
        grid : OccupancyGrid
            int8 cell classes (FREE -1, UNKNOWN 0, OCCUPIED 1) around the vehicle.
        position : array_like (3,)
            Vehicle position in the grid's frame, m.
        velocity : array_like (3,)
            Current velocity estimate, m/s.
        yaw : float
            Current yaw, rad.
        pilot_action : array_like (4,)
            The pilot's action in ``[-1, 1]^4``.
        outside : int
            Class of cells beyond the grid: UNKNOWN (0) for a map, FREE (-1) for ground truth.
        vertical : VerticalGovernor, optional
            Bounds the applied vertical speed by the measured floor and ceiling
            (:mod:`shields.decision.vertical`), whatever the level.

        Returns
        -------
        Decision
        """
        if vertical is None and self.square_kernel:
            d = self._decide_square(grid, position, velocity, yaw, pilot_action, outside)
            if d is not None:
                return d
        c = self.config
        command = self.scales.pilot(pilot_action)
        given, pilot = command.given, command.physical
        px, py, pz = _xyz(position)
        vcx, vcy, vcz = _xyz(velocity)
        yaw = float(yaw)
        isf = math.isfinite
        if not (isf(px) and isf(py) and isf(pz) and isf(vcx) and isf(vcy) and isf(vcz) and isf(yaw)):
            fault = "estimate: non-finite pose or velocity; hovering"
            return hover_decision(self.name, self.scales, given, fault, (px, py, pz), (vcx, vcy, vcz))
        if grid.data.dtype != np.int8 or not grid.data.flags.c_contiguous:
            raise ValueError(f"grid.data: expected C-contiguous int8 cell classes, got {grid.data.dtype}")
        th = c.unknown_threshold
        p = np.array((px, py, pz))
        vp = (pilot[0], pilot[1], pilot[2])
        vc = (vcx, vcy, vcz)
        sp = _norm(vp)
        vz_pilot = vp[2]
        if vertical is not None:  # the horizontal through the block, the vertical governed apart
            vp = (vp[0], vp[1], 0.0)
            vc = (vc[0], vc[1], 0.0)
            vcz = 0.0
            sp = _norm(vp)
        hit_p = _NO_HIT
        perception = INACTIVE
        if sp > MIN_SPEED:
            u_p = (vp[0] / sp, vp[1] / sp, vp[2] / sp)
            hit_p = self.sweep(grid, outside, p, np.array(u_p))
            look = u_p
            if self.look_at_blocking_cell and hit_p.unknown < min(hit_p.occupied, c.unknown_threshold):
                look = self.blocking_cell_direction(grid, outside, p, u_p, hit_p.unknown)
            perception = active_perception(
                self.ring,
                yaw,
                look,
                hit_p.unknown < hit_p.occupied,
                c.cover_fraction,
                c.perception_time_constant,
                c.max_yaw_rate,
            )
        sc = _norm(vc)
        hit_c = _NO_HIT
        if sc > MIN_SPEED:
            hit_c = self.sweep(grid, outside, p, np.array((vcx / sc, vcy / sc, vcz / sc)))
        self.last_command_hit, self.last_current_hit = hit_p, hit_c

        def along(u: tuple[float, float, float]) -> float:
            return self.sweep(grid, outside, p, np.array(u)).obstacle(th)

        vp_flown = vp
        d_p = d_flown = hit_p.obstacle(th)
        slid = None
        if (
            self.slide_angles
            and sp > MIN_SPEED
            and hit_p.occupied <= d_p
            and c.classifier.allowed_speed(d_p) < sp
        ):
            slid = self.slide(grid, outside, p, vp, d_p)
            if slid is not None:
                vp_flown, d_flown = slid[0], slid[1].obstacle(th)
        arb = arbitrate(
            c.classifier,
            c.evasive_speed,
            vp_flown,
            vc,
            d_flown,
            hit_c.obstacle(th),
            along,
            hit_c.occupied if self.evasive_needs_occupied else None,
            self.rest_speed,
        )
        if slid is not None:  # the pilot's direction was turned: an override, at least Slow
            arb = arb._replace(level=max(arb.level, ThreatLevel.SLOW), pilot_speed_kept=False)
        if vertical is not None:
            arb = self._vertical(arb, vz_pilot, grid, outside, p, vertical)
        shown = hit_p if sp > MIN_SPEED else hit_c
        return finish(
            self.name,
            self.scales,
            command,
            arb,
            perception=perception,
            distance=shown.distance,
            cell=shown.cell,
            position=p,
            velocity=vc,
        )

    def _decide_square(self, grid: OccupancyGrid, position, velocity, yaw, pilot_action, outside: int):
        """:meth:`decide` without options in :func:`._kernels.decide_square`; None leaves the step
        to the Python: an input it rejects or turns into a hover (shape, non-finite values, the
        grid's type) or a current speed beyond the braking table."""
        action = kernel_action(pilot_action)
        if action is None:
            return None
        given, (ax, ay, az, ar) = action
        px, py, pz = _xyz(position)
        vcx, vcy, vcz = _xyz(velocity)
        yaw = float(yaw)
        isf = math.isfinite
        if not (isf(px) and isf(py) and isf(pz) and isf(vcx) and isf(vcy) and isf(vcz) and isf(yaw)):
            return None
        data = grid.data
        if data.dtype != np.int8 or not data.flags.c_contiguous:
            return None
        result = _kernels.decide_square(
            data, grid.origin, grid.resolution, outside, px, py, pz, vcx, vcy, vcz, yaw,
            ax, ay, az, ar, *self.square_arguments(grid.resolution),
        )  # fmt: skip
        return self.kernel_decision(given, result) if result[0] else None

    def square_arguments(self, resolution: float) -> tuple:
        """The arguments of :func:`._kernels.decide_square` after the pilot's action, for a map of
        ``resolution`` (m): ``(fp, step, speeds, distances, azimuth, half_fov)``."""
        fp, speeds, distances, azimuth, half_fov = self._square
        fp[_kernels.DP_REST_SPEED] = self.rest_speed
        return fp, self._step or 0.25 * resolution, speeds, distances, azimuth, half_fov

    @property
    def square_kernel(self) -> bool:
        """Whether :meth:`decide` without a vertical governor runs :func:`._kernels.decide_square`."""
        return (
            self.use_kernel
            and self._square is not None
            and not self.slide_angles
            and not self.look_at_blocking_cell
            and not self.evasive_needs_occupied
        )

    def kernel_decision(self, given: np.ndarray, result: tuple) -> Decision:
        """The :class:`Decision` of a :func:`._kernels.decide_square` result (``ok`` True) for the
        pilot's action ``given`` (float64 (4,)); records the step's volume hits."""
        (_, p, v, applied, overridden, level, level_c, level_p, ttc, distance, cell, active,
         ttc_c, ttc_p, allow, yaw_error, po, pu, co, cu) = result  # fmt: skip
        self.last_command_hit = VolumeHit(po, pu) if po != math.inf or pu != math.inf else _NO_HIT
        self.last_current_hit = VolumeHit(co, cu) if co != math.inf or cu != math.inf else _NO_HIT
        return Decision.of(
            level=THREAT_LEVELS[level],
            overridden=overridden,
            ttc=ttc,
            distance=distance,
            cell=_CELLS[cell],
            pilot_action=given,
            applied_action=applied,
            active_perception=active,
            fault=None,
            shield=self.name,
            level_current=THREAT_LEVELS[level_c],
            level_command=THREAT_LEVELS[level_p],
            ttc_current=ttc_c,
            ttc_command=ttc_p,
            speed_limit=allow,
            position=p,
            velocity=v,
            yaw_error=yaw_error,
        )
