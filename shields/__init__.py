"""Safety shields: FastSLAM, the decision block, baselines and the wrapper.

``make_shield(name, layout, **params)`` builds a registered shield (:func:`shield_names`; add
one with :func:`register_shield`); ``ShieldWrapper(env, shield=..., **params)`` puts one between
a pilot and a SafeTeleop env; :class:`Shield` and :class:`Decision` are the protocol and its
per-step result.
"""

from shields.base import Decision, Shield
from shields.registry import make_shield, register_shield, shield_names
from shields.wrapper import ShieldWrapper

__all__ = ["Decision", "Shield", "ShieldWrapper", "make_shield", "register_shield", "shield_names"]
