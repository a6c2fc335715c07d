"""The entry point registered as ``SafeTeleop/Quadrotor-v0``: the env, wrapped in a shield on request."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium as gym

from safeteleop_gym.envs.quadrotor import QuadrotorEnv
from safeteleop_gym.errors import ConfigError


def make_env(
    shield: Any = None, shield_kwargs: Mapping[str, Any] | None = None, **env_kwargs: Any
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
    **env_kwargs
        The arguments of :class:`QuadrotorEnv`.
    """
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
