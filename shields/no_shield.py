"""The ``none`` shield: the pilot's action passes (clipped into the box).

It is what ``gym.make(..., shield=None)`` puts between the pilot and the env, so that every env
has the same API: ``info["shield"]`` on every step (level ``none``, never overridden), the same
errors, the same ``render()``. Given a non-finite action (only with ``nonfinite_action="hover"``;
otherwise the wrapper raises first) it hovers and records the fault, like every shield.
"""

from __future__ import annotations

import numpy as np

from safeteleop_gym.sensor_frame import SensorFrame, SensorLayout
from shields.base import Decision, ShieldBase
from shields.decision.config import DecisionConfig
from shields.registry import register_shield


class NoShield(ShieldBase):
    """No shield: the pilot's action passes (clipped into the box); a non-finite one becomes hover.

    Parameters
    ----------
    layout : SensorLayout
    max_speed, max_vertical_speed, max_yaw_rate : float
        The action scales, m/s and rad/s (the wrapper passes the env's); ``max_yaw_rate`` None
        takes the default vehicle's.
    dt : float
        Control period, s.
    """

    name = "none"
    knows = "nothing"
    hull_clearance = None

    def __init__(
        self,
        layout: SensorLayout,
        max_speed: float = 5.0,
        max_vertical_speed: float = 2.0,
        max_yaw_rate: float | None = None,
        dt: float = 0.05,
    ) -> None:
        config = DecisionConfig(
            max_speed=max_speed, max_vertical_speed=max_vertical_speed, max_yaw_rate=max_yaw_rate, dt=dt
        )
        super().__init__(layout, config)

    def reset(self, frame: SensorFrame) -> None:
        self.last_frame = frame
        self.last_decision = None

    def step(self, frame: SensorFrame, pilot_action) -> Decision:
        given, clipped, _, fault = self.scales.pilot(pilot_action)
        d = Decision(
            level="stop" if fault else "none",
            overridden=fault is not None,
            cell="U",
            pilot_action=given,
            applied_action=np.array(clipped, dtype=np.float32),
            fault=fault,
            shield=self.name,
        )
        return self._remember(frame, d)


register_shield("none", NoShield, "passes the pilot's action")
