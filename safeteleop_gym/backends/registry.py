"""The vehicle backends by name: :func:`register_backend`, :func:`backend_names`, :func:`make_backend`.

Each backend module registers its class (``register_backend("sim", SimBackend)``); the registry
imports the modules of this package before its first lookup. A factory is called as
``factory(world=World, sensors=spec, dt=s, max_speed=m/s, render_mode=mode, **backend_kwargs)``
and returns a :class:`~safeteleop_gym.backends.base.VehicleBackend`; ``backend_kwargs`` are
checked against its signature.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

from safeteleop_gym.backends.base import VehicleBackend
from safeteleop_gym.errors import ConfigError
from safeteleop_gym.registry import Entry, Registry

BACKENDS = Registry("backend", packages=("safeteleop_gym.backends",))
"""Every registered backend."""

ENV_ARGUMENTS = ("world", "sensors", "dt", "max_speed", "render_mode")
"""What the env hands every backend (the env's own arguments of those names)."""


def register_backend(
    name: str, factory: Callable[..., VehicleBackend] | str, summary: str = "", *, overwrite: bool = False
) -> Entry:
    """Add a backend: ``factory(world=, sensors=, dt=, max_speed=, render_mode=, **kw) -> VehicleBackend``."""
    return BACKENDS.register(name, factory, summary, overwrite=overwrite)


def backend_names() -> tuple[str, ...]:
    """The names ``gym.make(..., backend=...)`` accepts."""
    return BACKENDS.names()


def make_backend(
    name: str,
    *,
    world: Any,
    sensors: Any,
    dt: float,
    max_speed: float,
    render_mode: str | None,
    backend_kwargs: Mapping[str, Any] | None = None,
) -> VehicleBackend:
    """Build the backend registered as ``name`` for the env's arguments and ``backend_kwargs``."""
    factory = BACKENDS.resolve(name)
    kwargs = dict(backend_kwargs or {})
    _check_copyable(kwargs)
    for key in ENV_ARGUMENTS:
        if key in kwargs:
            raise ConfigError(f"backend_kwargs.{key}: set it as the env's own argument {key}=")
    named, var_kw = BACKENDS.parameters(factory)
    accepted = [p.name for p in named if p.name not in ENV_ARGUMENTS]
    unknown = sorted(set(kwargs) - set(accepted))
    if unknown and not var_kw:
        raise ConfigError(
            f"backend_kwargs.{unknown[0]}: not accepted by the {name!r} backend; "
            f"accepted: {', '.join(accepted) or 'none'}"
        )
    try:
        backend = factory(
            world=world, sensors=sensors, dt=dt, max_speed=max_speed, render_mode=render_mode, **kwargs
        )
    except TypeError as e:
        raise ConfigError(f"backend_kwargs: not accepted by the {name!r} backend ({e})") from None
    if not isinstance(backend, VehicleBackend):
        raise ConfigError(f"backend: {name!r} made a {type(backend).__name__}, not a VehicleBackend")
    return backend


def _check_copyable(kwargs: dict[str, Any]) -> None:
    """A one-line ConfigError for a ``backend_kwargs`` value gymnasium cannot deep-copy.

    gymnasium keeps ``gym.make``'s arguments in ``env.spec`` and deep-copies that spec in every
    wrapper; an open socket or radio cannot be copied. The backend object itself can (a live link
    shares itself): pass it as ``backend=``.
    """
    import copy

    for key, value in kwargs.items():
        try:
            copy.deepcopy(value)
        except Exception:
            raise ConfigError(
                f"backend_kwargs.{key}: a live {type(value).__name__} cannot go in gym.make's arguments "
                f"(gymnasium copies them); pass the backend itself, e.g. backend=MavlinkBackend({key}=...)"
            ) from None
