"""Pilots: the operators whose commands a shield filters.

``make_pilot(name, **kw)`` builds any of :func:`pilot_names` (add one with :func:`register_pilot`);
each is a :class:`Pilot` with ``reset(seed=None)`` and ``act(obs, info) -> action`` (float32 (4,)
in [-1, 1]).
"""

from agents.base import BasePilot, Pilot
from agents.registry import ModelNotShipped, make_pilot, pilot_names, register_pilot

__all__ = [
    "BasePilot",
    "ModelNotShipped",
    "Pilot",
    "make_pilot",
    "pilot_names",
    "register_pilot",
]
