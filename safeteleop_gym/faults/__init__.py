"""Sensor faults: what can go wrong between the vehicle and the shield, and how to inject it.

``gym.make("SafeTeleop/Quadrotor-v0", faults=...)`` and ``safeteleop bench --faults`` take a
profile name (``none``, ``mild``, ``harsh``), a dict of :class:`FaultConfig` fields, or a
FaultConfig; the environment passes every sensor frame through a :class:`FaultInjector`.
"""

from safeteleop_gym.faults.injector import FaultInjector
from safeteleop_gym.faults.profiles import FIELDS, PROFILES, FaultConfig, resolve_faults

__all__ = ["FIELDS", "PROFILES", "FaultConfig", "FaultInjector", "resolve_faults"]
