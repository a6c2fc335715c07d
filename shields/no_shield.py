"""The ``none`` shield: the pilot's action passes (clipped into the box); non-finite becomes hover."""

from __future__ import annotations

import numpy as np

from safeteleop_gym.sensor_frame import SensorFrame, SensorLayout
from shields.base import Decision, ShieldBase
from shields.decision.config import DecisionConfig
from shields.registry import register_shield


class NoShield(ShieldBase):
    """No shield: the pilot's action passes (clipped into the box); non-finite becomes hover.

    Parameters
    ----------
    layout : SensorLayout
    config : DecisionConfig, optional
        Only the action scales are used.
    """

    name = "none"
    knows = "nothing"
    hull_clearance = None

    def __init__(self, layout: SensorLayout, config: DecisionConfig | None = None) -> None:
        super().__init__(layout, DecisionConfig() if config is None else config)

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


register_shield("none", NoShield, "passes the pilot's action (a non-finite one still becomes hover)")
