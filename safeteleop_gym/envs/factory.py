"""The entry point registered as ``SafeTeleop/Quadrotor-v0``: the env, wrapped in a shield on request."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import gymnasium as gym

from safeteleop_gym.envs.quadrotor import QuadrotorEnv
from safeteleop_gym.errors import ConfigError
from safeteleop_gym.validation import show


def make_env(
    shield: Any = None,
    shield_kwargs: Mapping[str, Any] | None = None,
    record: str | Path | None = None,
    record_overwrite: bool = False,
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
        the shield's decisions as well as the sensor frames and ground truth. An existing file is
        refused (a ``ConfigError``) unless ``record_overwrite``; the log being replayed
        (``backend="replay"``) is refused always.
    record_overwrite : bool
        Replace an existing file at ``record``.
    **env_kwargs
        The arguments of :class:`QuadrotorEnv`.
    """
    if shield_kwargs is not None and not isinstance(shield_kwargs, Mapping):
        raise ConfigError(
            f"shield_kwargs: must be a dict of the shield's parameters, got {show(shield_kwargs)}"
        )
    if not isinstance(record_overwrite, bool):
        raise ConfigError(f"record_overwrite: must be True or False, got {show(record_overwrite)}")
    if record is None and record_overwrite:
        raise ConfigError("record_overwrite: given without record=PATH")
    env = _make_shielded(shield, shield_kwargs, env_kwargs)
    if record is None:
        return env
    from safeteleop_gym.backends.flight_log import FlightRecorder

    try:
        return FlightRecorder(env, record, overwrite=record_overwrite)
    except BaseException:  # a bad path must not leave the simulator open
        env.close()
        raise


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
    except BaseException:
        env.close()
        raise
