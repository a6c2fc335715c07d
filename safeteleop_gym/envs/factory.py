"""The entry point registered as ``SafeTeleop/Quadrotor-v0``: the env, wrapped in a shield on request."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import gymnasium as gym

from safeteleop_gym.envs.quadrotor import QuadrotorEnv
from safeteleop_gym.errors import ConfigError


def make_env(
    shield: Any = None,
    shield_kwargs: Mapping[str, Any] | None = None,
    record: str | Path | None = None,
    **env_kwargs: Any,
) -> gym.Env:
    """Build a :class:`QuadrotorEnv` from ``env_kwargs`` and, if ``shield`` is given, wrap it.

    Parameters
    ----------
    shield : None, str or shields.Shield
        ``None`` or ``"none"``: no shield. Otherwise the env is wrapped in
        ``shields.ShieldWrapper(env, shield=shield, **shield_kwargs)`` (``shields`` is imported
        only then, so the environment does not depend on it).
    shield_kwargs : dict, optional
        Parameters of the shield.
    record : path, optional
        Write a flight log of every step there. The recorder is the outermost wrapper, so it sees
        the shield's decisions as well as the sensor frames and ground truth.
    **env_kwargs
        The arguments of :class:`QuadrotorEnv`.
    """
    env = _make_shielded(shield, shield_kwargs, env_kwargs)
    if record is None:
        return env
    from safeteleop_gym.backends.flight_log import FlightRecorder

    return FlightRecorder(env, record)


def _make_shielded(shield: Any, shield_kwargs: Mapping[str, Any] | None, env_kwargs: dict) -> gym.Env:
    if shield is None or (isinstance(shield, str) and shield == "none"):
        if shield_kwargs:
            raise ConfigError("shield_kwargs: given without a shield (set shield=...)")
        return QuadrotorEnv(**env_kwargs)
    env = QuadrotorEnv(**env_kwargs)
    try:
        import shields
    except ImportError as e:  # pragma: no cover - shields ships with this package
        env.close()
        raise ConfigError(f"shield: the shields package cannot be imported ({e})") from e
    try:
        return shields.ShieldWrapper(env, shield=shield, **dict(shield_kwargs or {}))
    except Exception:
        env.close()
        raise
