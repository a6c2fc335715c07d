"""``make_shield(name, layout, **params)``: the shields by name.

=========== ==========================================================================
``none``     passes the pilot's action (a non-finite one still becomes hover)
``reactive`` the paper's baseline: the classifier on the current reading of the sonar
             facing the motion, no map (:mod:`shields.reactive`)
``fastslam`` the paper's shield: FastSLAM + the decision block (:mod:`shields.fastslam_shield`)
``oracle``   ground-truth map and pose through the decision block; needs ``world=``
             (:mod:`shields.oracle`)
``px4``      PX4 Collision Prevention's bin-based velocity limiting (:mod:`shields.px4`)
=========== ==========================================================================

Every shield takes the decision-block parameters of
:class:`~shields.decision.config.DecisionConfig` (the action scales ``max_speed``,
``max_vertical_speed``, ``max_yaw_rate`` and the period ``dt`` among them, defaulting to the env's
defaults 5, 2, ``QuadrotorParams.max_yaw_rate`` and 0.05), plus its own:

* ``fastslam``: ``num_particles`` (10), ``resolution`` (1.0 m), ``seed``, ``map_window``, and any
  :class:`~shields.fastslam.FastSLAM` parameter (``measurement_update``, ``motion_model``, ...);
* ``oracle``: ``world`` (required), ``resolution`` (1.0 m);
* ``px4``: ``cp_dist``, ``cp_delay``, ``cp_guide_ang_deg``, ``cp_go_no_data``, ``xy_p``,
  ``acc_hor``, ``jerk_max``, ``bin_deg``.

An unknown name or parameter raises :class:`~safeteleop_gym.errors.ConfigError` naming it.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from safeteleop_gym.errors import ConfigError
from safeteleop_gym.sensor_frame import SensorFrame, SensorLayout
from shields.base import Decision, ShieldBase
from shields.decision.config import DecisionConfig


class NoShield(ShieldBase):
    """No shield: the pilot's action passes (clipped into the box); non-finite becomes hover."""

    name = "none"

    def reset(self, frame: SensorFrame) -> None:
        self.last_frame = frame
        self.last_decision = None

    def step(self, frame: SensorFrame, pilot_action) -> Decision:
        import numpy as np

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


def _reactive(layout, config, **params):
    from shields.reactive import ReactiveShield

    return ReactiveShield(layout, config, **params)


def _fastslam(layout, config, **params):
    from shields.fastslam_shield import FastSLAMShield

    return FastSLAMShield(layout, config, **params)


def _oracle(layout, config, **params):
    from shields.oracle import OracleShield

    return OracleShield(layout, config=config, **params)


def _px4(layout, config, **params):
    from shields.px4 import PX4Shield

    return PX4Shield(layout, config, **params)


def _none(layout, config, **params):
    return NoShield(layout, config, **params)


SHIELDS: dict[str, Callable[..., Any]] = {
    "none": _none,
    "reactive": _reactive,
    "fastslam": _fastslam,
    "oracle": _oracle,
    "px4": _px4,
}
"""Shield name -> factory ``(layout, config, **own_params)``."""

_OWN_PARAMS = {
    "none": (),
    "reactive": (),
    "fastslam": None,  # FastSLAM validates its own keywords
    "oracle": ("world", "resolution"),
    "px4": (
        "cp_dist",
        "cp_delay",
        "cp_guide_ang_deg",
        "cp_go_no_data",
        "xy_p",
        "acc_hor",
        "jerk_max",
        "bin_deg",
    ),
}


def shield_names() -> tuple[str, ...]:
    """The names :func:`make_shield` accepts."""
    return tuple(SHIELDS)


def make_shield(name: str, layout: SensorLayout, **params: Any):
    """Build the shield called ``name`` for a vehicle with sonar ``layout``.

    Parameters
    ----------
    name : str
        One of :func:`shield_names` (module docstring).
    layout : SensorLayout
        The sonars of the frames the shield will see.
    **params
        Decision-block parameters (:class:`~shields.decision.config.DecisionConfig`) and the
        shield's own (module docstring).

    Returns
    -------
    Shield

    Raises
    ------
    ConfigError
        Unknown name or parameter, or a parameter out of range.
    """
    if not isinstance(name, str) or name not in SHIELDS:
        raise ConfigError(f"shield: unknown shield {name!r}; choose one of {', '.join(SHIELDS)}")
    if not isinstance(layout, SensorLayout):
        raise ConfigError(f"layout: expected a SensorLayout, got {type(layout).__name__}")
    config, own = DecisionConfig.split(params)
    allowed = _OWN_PARAMS[name]
    if allowed is not None:
        unknown = sorted(set(own) - set(allowed))
        if unknown:
            accepted = ", ".join(DecisionConfig.names() + tuple(allowed))
            raise ConfigError(f"{unknown[0]}: not a parameter of the {name!r} shield; accepted: {accepted}")
    if name == "oracle" and "world" not in own:
        raise ConfigError("world: the 'oracle' shield needs world=<World> (ground truth)")
    return SHIELDS[name](layout, config, **own)
