"""The shields by name: :func:`register_shield`, :func:`shield_names`, :func:`make_shield`.

Every shield module registers what it defines (``register_shield("px4", PX4Shield)`` at its
end); the registry imports the modules of this package before its first lookup, so a new shield
is one new module. A factory is called as ``factory(layout, **params)`` and returns a
:class:`~shields.base.Shield`; its parameters are those of its signature:

* a factory with a ``config`` parameter (the shields of this package) receives the decision-block
  parameters of :class:`~shields.decision.config.DecisionConfig` (``margin``, ``max_speed``, ...)
  as one validated ``config``, and its own parameters by name;
* any other factory receives every parameter by name;
* a parameter the factory does not name (unless it takes ``**kwargs``) or a required one left out
  raises :class:`~safeteleop_gym.errors.ConfigError` naming it.

:class:`~shields.ShieldWrapper` fills in what the env knows (the action scales, ``dt``, the
vehicle, the world) for every such parameter the factory names, unless given.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from safeteleop_gym.errors import ConfigError
from safeteleop_gym.registry import Entry, Registry
from safeteleop_gym.sensor_frame import SensorLayout
from shields.decision.config import DecisionConfig

SHIELDS = Registry("shield", packages=("shields",), targets=True)
"""Every registered shield (see the module docstring)."""


def register_shield(
    name: str, factory: Callable[..., Any] | str, summary: str = "", *, overwrite: bool = False
) -> Entry:
    """Add a shield to :func:`make_shield`: ``factory(layout, **params) -> Shield``.

    ``factory`` may be ``"module:attribute"``, imported when the shield is first made.

    Raises
    ------
    ConfigError
        ``name`` is taken (and not ``overwrite``), or ``factory`` is neither callable nor a target.
    """
    return SHIELDS.register(name, factory, summary or _first_line(factory), overwrite=overwrite)


def shield_names() -> tuple[str, ...]:
    """The names :func:`make_shield` accepts."""
    return SHIELDS.names()


def resolve_shield(name: str) -> Callable[..., Any]:
    """The factory registered as ``name`` (ConfigError listing the names if there is none)."""
    return SHIELDS.resolve(name)


def _takes_config(factory: Callable[..., Any]) -> bool:
    return SHIELDS.accepts(factory, "config", skip=1)


def shield_parameters(name: str) -> tuple[str, ...]:
    """The parameters the shield ``name`` takes by name (decision-block ones included)."""
    factory = resolve_shield(name)
    named, _ = SHIELDS.parameters(factory, skip=1)
    own = tuple(p.name for p in named if p.name != "config")
    return (*DecisionConfig.names(), *own) if _takes_config(factory) else own


def make_shield(name: str, layout: SensorLayout, **params: Any):
    """Build the shield called ``name`` for a vehicle with sonar ``layout``.

    Parameters
    ----------
    name : str
        One of :func:`shield_names`.
    layout : SensorLayout
        The sonars of the frames the shield will see.
    **params
        The shield's parameters (module docstring).

    Returns
    -------
    Shield

    Raises
    ------
    ConfigError
        Unknown name or parameter, or a parameter out of range.
    """
    factory = resolve_shield(name)
    if not isinstance(layout, SensorLayout):
        raise ConfigError(f"layout: expected a SensorLayout, got {type(layout).__name__}")
    if not _takes_config(factory):
        SHIELDS.check_params(name, factory, params, skip=1)
        return factory(layout, **params)
    config, own = DecisionConfig.split(params)
    SHIELDS.check_params(name, factory, own, skip=1, extra=DecisionConfig.names(), exclude=("config",))
    return factory(layout, config=config, **own)


def _first_line(factory: Any) -> str:
    doc = getattr(factory, "__doc__", None) if not isinstance(factory, str) else None
    return doc.strip().splitlines()[0] if doc else ""
