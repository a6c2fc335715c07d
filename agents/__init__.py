"""Pilots: the operators whose commands a shield filters.

``make_pilot(name, **kw)`` builds any of :data:`PILOT_NAMES`; each is a :class:`Pilot` with
``reset(seed=None)`` and ``act(obs, info) -> action`` (float32 (4,) in [-1, 1]).
"""

from agents.base import BasePilot, Pilot
from agents.registry import PILOT_NAMES, ModelNotShipped, make_pilot, pilot_names, register_pilot

__all__ = [
    "PILOT_NAMES",
    "BasePilot",
    "ModelNotShipped",
    "Pilot",
    "make_pilot",
    "pilot_names",
    "register_pilot",
]
