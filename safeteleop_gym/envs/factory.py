"""The entry point registered as ``SafeTeleop/Quadrotor-v0``: the env inside its shield (``none`` too)."""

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
    nonfinite_action: str = "raise",
    **env_kwargs: Any,
) -> gym.Env:
    """Build a :class:`QuadrotorEnv` from ``env_kwargs`` and wrap it in its shield.

    Parameters
    ----------
    shield : None, str or shields.Shield
        ``None`` or ``"none"``: the ``none`` shield, which passes every action, so that the API
        (``info["shield"]``, errors, ``render()``) is the same with every shield. Otherwise a
        registered name or a Shield: ``shields.ShieldWrapper(env, shield=shield, **shield_kwargs)``
        (``shields`` is imported here, lazily, so the environment does not depend on it).
    shield_kwargs : dict, optional
        Parameters of the shield.
    nonfinite_action : {"raise", "hover"}
        A step with NaN/inf in the action raises ``ActionError`` (default), or, with ``"hover"``,
        the shield hovers and records the fault (:class:`shields.ShieldWrapper`).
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
    env = _make_shielded(shield, shield_kwargs, nonfinite_action, env_kwargs)
    if record is None:
        return env
    from safeteleop_gym.backends.flight_log import FlightRecorder

    try:
        return FlightRecorder(env, record, overwrite=record_overwrite)
    except BaseException:  # a bad path must not leave the simulator open
        env.close()
        raise


def _make_shielded(
    shield: Any, shield_kwargs: Mapping[str, Any] | None, nonfinite_action: str, env_kwargs: dict
) -> gym.Env:
    if shield is None:
        shield = "none"
    env = QuadrotorEnv(**env_kwargs)
    try:
        import shields
    except ImportError as e:  # pragma: no cover - shields ships with this package
        env.close()
        raise ConfigError(f"shield: the shields package cannot be imported ({e})") from e
    try:
        return shields.ShieldWrapper(
            env, shield=shield, nonfinite_action=nonfinite_action, **dict(shield_kwargs or {})
        )
    except BaseException:
        env.close()
        raise
