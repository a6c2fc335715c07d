"""``make_pilot(name, **kw)``: every pilot by name, built lazily.

Each name maps to a :class:`PilotSpec`: a ``"module:attribute"`` target imported only when that
pilot is made (so ``keyboard`` loads pygame and the learned pilots load torch only when used),
and, for learned pilots, the model file shipped in ``agents/models/``.

A learned pilot's target is called as ``target(model_path, **kw)`` and returns a
:class:`~agents.base.Pilot`; until its model file exists (or ``model_path=`` names one),
:func:`make_pilot` raises :class:`ModelNotShipped`. Other code can add names with
:func:`register_pilot`.
"""

from __future__ import annotations

import difflib
import importlib
import inspect
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from agents.base import Pilot
from safeteleop_gym.errors import ConfigError

MODELS_DIR = Path(__file__).resolve().parent / "models"
"""Where the trained pilots ship, one ``<name>.zip`` each (Stable-Baselines3 format)."""


class ModelNotShipped(ConfigError):
    """A learned pilot was asked for, but its trained model is not in the package (yet)."""


@dataclass(frozen=True)
class PilotSpec:
    """How to build one named pilot.

    Attributes
    ----------
    name : str
        The registry name (``"wall-follow"``).
    target : str
        ``"module:attribute"`` of the class or factory; called with the user's keyword arguments
        (learned pilots: with the model path first).
    summary : str
        One line for listings.
    model_file : str or None
        For learned pilots, the file name under :data:`MODELS_DIR`.
    """

    name: str
    target: str
    summary: str
    model_file: str | None = None

    @property
    def learned(self) -> bool:
        """Whether the pilot loads a trained model."""
        return self.model_file is not None

    def model_path(self) -> Path | None:
        """The shipped model's path (which may not exist), or None for non-learned pilots."""
        return None if self.model_file is None else MODELS_DIR / self.model_file


_REGISTRY: dict[str, PilotSpec] = {}


def register_pilot(
    name: str, target: str, summary: str, *, model_file: str | None = None, overwrite: bool = False
) -> PilotSpec:
    """Add a pilot to :func:`make_pilot`; ``target`` is ``"module:attribute"``.

    Raises
    ------
    ConfigError
        If ``name`` is taken (and not ``overwrite``) or ``target`` is not ``"module:attribute"``.
    """
    if not isinstance(name, str) or not name:
        raise ConfigError(f"name: must be a non-empty string, got {name!r}")
    if name in _REGISTRY and not overwrite:
        raise ConfigError(f"name: pilot {name!r} is already registered (pass overwrite=True to replace it)")
    if not isinstance(target, str) or target.count(":") != 1:
        raise ConfigError(f"target: must be 'module:attribute', got {target!r}")
    spec = PilotSpec(name, target, summary, model_file)
    _REGISTRY[name] = spec
    return spec


def pilot_spec(name: str) -> PilotSpec:
    """The :class:`PilotSpec` of ``name`` (case and ``_``/``-`` insensitive).

    Raises
    ------
    ConfigError
        For an unknown name; the message lists every known name.
    """
    if not isinstance(name, str):
        raise ConfigError(f"name: a pilot name must be a string, got {type(name).__name__}")
    key = name.strip().lower().replace("_", "-")
    if key not in _REGISTRY:
        close = difflib.get_close_matches(key, list(_REGISTRY), n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise ConfigError(f"name: unknown pilot {name!r}{hint}; known pilots: {', '.join(_REGISTRY)}")
    return _REGISTRY[key]


def _resolve(spec: PilotSpec) -> Callable[..., Any]:
    module_name, attribute = spec.target.split(":")
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as e:
        if spec.learned and e.name and module_name.startswith(e.name):
            raise ModelNotShipped(
                f"{spec.name}: the learned-pilot loader {module_name} is not in this version yet"
            ) from e
        raise
    return getattr(module, attribute)


def _check_kwargs(spec: PilotSpec, factory: Callable[..., Any], kw: dict[str, Any], skip: int) -> None:
    """Raise ConfigError naming keyword arguments ``factory`` does not take."""
    params = list(inspect.signature(factory).parameters.values())[skip:]
    if any(p.kind is p.VAR_KEYWORD for p in params):
        return
    accepted = [p.name for p in params if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)]
    unknown = sorted(set(kw) - set(accepted))
    if unknown:
        raise ConfigError(
            f"{spec.name}: unknown argument{'s' * (len(unknown) > 1)} {', '.join(map(repr, unknown))}; "
            f"{spec.name!r} accepts: {', '.join(accepted) or 'no arguments'}"
        )


def make_pilot(name: str, **kw: Any) -> Pilot:
    """Build the pilot called ``name`` with keyword arguments ``kw``.

    Every built-in pilot takes ``seed`` (int or None); see each class for the rest
    (:mod:`agents.scripted`, :mod:`agents.human_model`, :mod:`agents.keyboard`). Learned pilots
    also take ``model_path`` to load a model other than the shipped one.

    Raises
    ------
    ConfigError
        For an unknown name (the message lists the names) or an argument the pilot does not take
        (the message names it and lists those it takes); :class:`ModelNotShipped` for a learned
        pilot whose model is not available.

    Examples
    --------
    >>> import numpy as np
    >>> from agents import make_pilot
    >>> pilot = make_pilot("straight", direction=(0, 1, 0), speed=0.5)
    >>> pilot.reset(seed=0)
    >>> pilot.act(np.zeros(26, np.float32), {})
    array([0. , 0.5, 0. , 0. ], dtype=float32)
    """
    spec = pilot_spec(name)
    if not spec.learned:
        factory = _resolve(spec)
        _check_kwargs(spec, factory, kw, skip=0)
        return factory(**kw)
    path = kw.pop("model_path", None)
    path = spec.model_path() if path is None else Path(path)
    if not path.is_file():
        raise ModelNotShipped(
            f"{spec.name}: the trained model is not shipped yet (no file {path}); train one with "
            f"`safeteleop train {spec.name.split('-')[0]}` and pass model_path=<its .zip>"
        )
    factory = _resolve(spec)
    _check_kwargs(spec, factory, kw, skip=1)
    return factory(path, **kw)


def pilot_names() -> tuple[str, ...]:
    """Every registered name, in registration order."""
    return tuple(_REGISTRY)


for _name, _target, _summary, _model in (
    ("straight", "agents.scripted:StraightPilot", "constant full-speed command (paper scenario 1)", None),
    (
        "wall-follow",
        "agents.scripted:WallFollowPilot",
        "approach, follow, separate, re-approach (scenario 2)",
        None,
    ),
    ("waypoint", "agents.scripted:WaypointPilot", "greedy toward the goal, blind to obstacles", None),
    ("random", "agents.scripted:RandomPilot", "smooth random commands (Ornstein-Uhlenbeck)", None),
    (
        "human-model",
        "agents.human_model:HumanModelPilot",
        "a tired operator: delay, noise, overshoot, lapses",
        None,
    ),
    ("keyboard", "agents.keyboard:KeyboardPilot", "keyboard or gamepad through pygame", None),
    (
        "reckless-ppo",
        "agents.learned:load_pilot",
        "PPO rewarded for speed, not penalised for collisions",
        "reckless-ppo.zip",
    ),
    (
        "adversarial-ppo",
        "agents.learned:load_pilot",
        "PPO rewarded for collisions against fastslam",
        "adversarial-ppo.zip",
    ),
):
    register_pilot(_name, _target, _summary, model_file=_model)

PILOT_NAMES: tuple[str, ...] = pilot_names()
"""The names of the contract (DESIGN.md section 2), in order."""
