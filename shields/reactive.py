"""The paper's baseline: a purely reactive shield, the same classifier without a map.

Mendes & Ventura contrast their method with "a simple reactive algorithm": no memory, so no
protection in the sonars' blind spots (Table I, first row). This shield feeds the decision
block's classifier and multiplexer (:func:`shields.decision.block.arbitrate`) with the current
reading of the sonar whose cone contains the motion direction, and nothing else:

* the direction ``u`` (the pilot's command, the current velocity, or for Evasive its reverse) is
  covered by sonar ``i`` when the angle between ``u`` and the sonar's world-frame boresight
  (full attitude: a pitched vehicle's sonars look down) is within half its cone; of several, the
  best aligned;
* a ``VALID`` echo is an obstacle at ``range + (R p_i) . u`` from the centre (``p_i`` the sonar's
  mounting point), cell ``"O"``; ``NO_ECHO`` is free space up to the range, ``"F"``;
* an ``INVALID`` reading of the covering sonar (a dropout, a sensor gone silent) is no evidence of
  free space: the pilot may not move into it (cell ``"U"``, distance 0 along the command; the
  current motion is not reversed on it, distance ``inf``), so a vehicle whose sonars fall silent
  stops rather than flies on blind;
* no sonar covering ``u`` is the blind spot the paper describes: the shield does not act (cell
  ``"U"``, distance ``inf``).

There is no active perception and no unknown-space rule. The current velocity is the frame's
estimate where the backend has one, otherwise the first-order response of the vehicle to the
commands applied so far (``dv/dt = (v_cmd - v) / tau``, the motion model FastSLAM predicts with).
"""

from __future__ import annotations

import math

import numpy as np

from safeteleop_gym.geometry import rotation
from safeteleop_gym.sensor_frame import SensorFrame, SensorLayout, SonarStatus
from shields.base import Decision, ShieldBase
from shields.decision.active_perception import INACTIVE
from shields.decision.block import MIN_SPEED, arbitrate, finish, hover_decision
from shields.decision.config import DecisionConfig
from shields.registry import register_shield


class VelocityModel:
    """Velocity estimate: the frame's where finite, else the first-order response to the commands.

    Parameters
    ----------
    time_constant : float
        ``tau`` of ``dv/dt = (v_cmd - v) / tau``, s.
    """

    def __init__(self, time_constant: float) -> None:
        self.tau = float(time_constant)
        self.v = np.zeros(3)

    def reset(self) -> None:
        self.v[:] = 0.0

    def estimate(self, frame: SensorFrame) -> np.ndarray:
        """The current velocity (3,), m/s."""
        if np.all(np.isfinite(frame.velocity)):
            self.v[:] = frame.velocity
        return self.v.copy()

    def advance(self, command: np.ndarray, dt: float) -> None:
        """Propagate the model over ``dt`` s under the applied ``command`` (vx, vy, vz, ...)."""
        a = 1.0 - math.exp(-dt / self.tau)
        self.v += a * (np.asarray(command[:3], dtype=np.float64) - self.v)


class ReactiveShield(ShieldBase):
    """The reactive baseline (see the module docstring).

    Parameters
    ----------
    layout : SensorLayout
    config : DecisionConfig, optional
    """

    name = "reactive"
    knows = "the current reading of the sonar whose cone contains the motion"

    def __init__(self, layout: SensorLayout, config: DecisionConfig | None = None) -> None:
        super().__init__(layout, DecisionConfig() if config is None else config)
        self._dirs = np.asarray(layout.directions, dtype=np.float64)
        self._pos = np.asarray(layout.positions, dtype=np.float64)
        self._cos_half = np.cos(0.5 * np.asarray(layout.fov, dtype=np.float64))
        self._velocity = VelocityModel(self.config.vehicle.velocity_time_constant)
        self.last_readings: dict[str, tuple[float, str]] = {}

    def reset(self, frame: SensorFrame) -> None:
        self._velocity.reset()
        self.last_frame = frame
        self.last_decision = None
        self.last_readings = {}

    def reading(
        self, frame: SensorFrame, rot: np.ndarray, u: np.ndarray, no_data: float = 0.0
    ) -> tuple[float, str]:
        """``(distance, cell)`` along unit ``u`` from the sonar whose cone contains it
        (``no_data``: the distance an INVALID reading of that sonar stands for)."""
        dirs_w = self._dirs @ rot.T
        cosines = dirs_w @ u
        inside = cosines >= self._cos_half
        if not np.any(inside):
            return math.inf, "U"
        i = int(np.argmax(np.where(inside, cosines, -2.0)))
        status = int(frame.sonar_status[i])
        if status == SonarStatus.VALID:
            r = float(frame.sonar_range[i])
            if not math.isfinite(r):
                return math.inf, "U"
            return max(0.0, r + float((rot @ self._pos[i]) @ u)), "O"
        if status == SonarStatus.NO_ECHO:
            return math.inf, "F"
        return no_data, "U"

    def step(self, frame: SensorFrame, pilot_action) -> Decision:
        c = self.config
        command = self.scales.pilot(pilot_action)
        given, pilot = command.given, command.physical
        vc = self._velocity.estimate(frame)
        att = frame.attitude
        if not (np.all(np.isfinite(att)) and np.all(np.isfinite(vc))):
            d = hover_decision(
                self.name, self.scales, given, "estimate: non-finite attitude or velocity; hovering"
            )
            self._velocity.advance(np.zeros(3), self.dt)
            return self._remember(frame, d)
        rot = rotation(*(float(x) for x in att))
        vp = (pilot[0], pilot[1], pilot[2])
        sp = math.sqrt(vp[0] ** 2 + vp[1] ** 2 + vp[2] ** 2)
        sc = float(math.sqrt(vc @ vc))
        d_p, cell_p = (math.inf, "U")
        if sp > MIN_SPEED:
            d_p, cell_p = self.reading(frame, rot, np.array(vp) / sp)
        d_c, cell_c = (math.inf, "U")
        if sc > MIN_SPEED:
            d_c, cell_c = self.reading(frame, rot, vc / sc, no_data=math.inf)
        self.last_readings = {"command": (d_p, cell_p), "current": (d_c, cell_c)}

        def along(u: tuple[float, float, float]) -> float:
            return self.reading(frame, rot, np.array(u))[0]

        arb = arbitrate(c.classifier, c.evasive_speed, vp, (vc[0], vc[1], vc[2]), d_p, d_c, along)
        distance, cell = (d_p, cell_p) if sp > MIN_SPEED else (d_c, cell_c)
        d = finish(
            self.name,
            self.scales,
            command,
            arb,
            perception=INACTIVE,
            distance=distance,
            cell=cell,
            position=(math.nan, math.nan, math.nan),
            velocity=vc,
        )
        self._velocity.advance(self.scales.flown(d.applied_action), self.dt)
        return self._remember(frame, d)


register_shield("reactive", ReactiveShield, "the paper's baseline: the reading facing the motion, no map")
