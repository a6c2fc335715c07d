"""``make_pilot(name, **kw)``: every pilot by name.

Each pilot module registers its pilots with :func:`register_pilot` (the modules of
:mod:`agents.pilots` are imported before the first lookup), so a new pilot is one module. A
target may be ``"module:attribute"``, imported only when that pilot is made (so ``keyboard``
loads pygame and the learned pilots load torch only when used).

A learned pilot's target is called as ``target(model_path, **kw)`` and returns a
:class:`~agents.base.Pilot`; until its model file exists (or ``model_path=`` names one),
:func:`make_pilot` raises :class:`ModelNotShipped`. :func:`resolve_pilot` is the one place a
name becomes a factory.

Besides registered names, :func:`make_pilot` takes ``"package.module:Name"`` (a pilot class or
factory of the user's own, imported then) and the path of a Stable-Baselines3 ``.zip`` (a model
``safeteleop train`` wrote, loaded by :func:`agents.learned.load_pilot`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from agents.base import Pilot
from safeteleop_gym.errors import ConfigError
from safeteleop_gym.registry import Registry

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
    target : str or callable
        The class or factory, or ``"module:attribute"`` of it; called with the user's keyword
        arguments (learned pilots: with the model path first).
    summary : str
        One line for listings.
    model_file : str or None
        For learned pilots, the file name under :data:`MODELS_DIR`.
    """

    name: str
    target: str | Callable[..., Any]
    summary: str
    model_file: str | None = None

    @property
    def learned(self) -> bool:
        """Whether the pilot loads a trained model."""
        return self.model_file is not None

    def model_path(self) -> Path | None:
        """The shipped model's path (which may not exist), or None for non-learned pilots."""
        return None if self.model_file is None else MODELS_DIR / self.model_file


PILOTS = Registry("pilot", packages=("agents.pilots",), targets=True)
"""Every registered pilot."""


def register_pilot(
    name: str,
    target: str | Callable[..., Any],
    summary: str = "",
    *,
    model_file: str | None = None,
    overwrite: bool = False,
) -> PilotSpec:
    """Add a pilot to :func:`make_pilot`; ``target`` is the class or factory, or ``"module:attribute"``.

    ``model_file`` marks a learned pilot: its file name under :data:`MODELS_DIR`.

    Raises
    ------
    ConfigError
        If ``name`` is taken (and not ``overwrite``) or ``target`` is neither callable nor
        ``"module:attribute"``.
    """
    entry = PILOTS.register(name, target, summary, overwrite=overwrite, model_file=model_file)
    return _spec(entry.name)


def _spec(key: str) -> PilotSpec:
    e = PILOTS.entry(key, "name")
    return PilotSpec(e.name, e.target, e.summary, e.meta.get("model_file"))


def is_model_path(name: str) -> bool:
    """Whether ``name`` names a saved SB3 model (a path ending in ``.zip``) rather than a pilot."""
    return isinstance(name, str) and name.strip().lower().endswith(".zip")


def _model_pilot(path: Path, kw: dict[str, Any]) -> Pilot:
    from agents.learned import load_pilot

    if not path.is_file():
        raise ConfigError(f"pilot: no model file {path} (a .zip written by `safeteleop train`)")
    spec = PilotSpec(path.name, load_pilot, "a saved model")
    _check_kwargs(spec, load_pilot, kw, skip=1)
    return load_pilot(path, **kw)


def pilot_spec(name: str) -> PilotSpec:
    """The :class:`PilotSpec` of ``name`` (case and ``_``/``-`` insensitive).

    Raises
    ------
    ConfigError
        For an unknown name; the message lists every known name.
    """
    return _spec(name)


def resolve_pilot(name: str) -> Callable[..., Any]:
    """The class or factory registered as ``name``."""
    spec = pilot_spec(name)
    try:
        return PILOTS.resolve(spec.name, "name")
    except ModuleNotFoundError as e:
        module_name = spec.target.split(":")[0] if isinstance(spec.target, str) else ""
        if spec.learned and e.name and module_name.startswith(e.name):
            raise ModelNotShipped(
                f"{spec.name}: the learned-pilot loader {module_name} is not in this version yet"
            ) from e
        raise


def _check_kwargs(spec: PilotSpec, factory: Callable[..., Any], kw: dict[str, Any], skip: int) -> None:
    """Raise ConfigError naming keyword arguments ``factory`` does not take."""
    named, var_kw = PILOTS.parameters(factory, skip)
    if var_kw:
        return
    accepted = [p.name for p in named]
    unknown = sorted(set(kw) - set(accepted))
    if unknown:
        raise ConfigError(
            f"{spec.name}: unknown argument{'s' * (len(unknown) > 1)} {', '.join(map(repr, unknown))}; "
            f"{spec.name!r} accepts: {', '.join(accepted) or 'no arguments'}"
        )


def make_pilot(name: str, **kw: Any) -> Pilot:
    """Build the pilot called ``name`` with keyword arguments ``kw``.

    ``name`` is a registered name, ``"package.module:Name"`` of a pilot class or factory, or the
    path of an SB3 ``.zip`` (loaded with :func:`agents.learned.load_pilot`, which takes ``kw``).
    Every built-in pilot takes ``seed`` (int or None); see each class for the rest
    (:mod:`agents.pilots`). Learned pilots also take ``model_path`` to load a model other than
    the shipped one.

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
    if is_model_path(name):
        return _model_pilot(Path(name.strip()).expanduser(), kw)
    spec = pilot_spec(name)
    if not spec.learned:
        factory = resolve_pilot(spec.name)
        _check_kwargs(spec, factory, kw, skip=0)
        return factory(**kw)
    path = kw.pop("model_path", None)
    path = spec.model_path() if path is None else Path(path)
    if not path.is_file():
        raise ModelNotShipped(
            f"{spec.name}: the trained model is not shipped yet (no file {path}); train one with "
            f"`safeteleop train {spec.name.split('-')[0]}` and pass model_path=<its .zip>"
        )
    factory = resolve_pilot(spec.name)
    _check_kwargs(spec, factory, kw, skip=1)
    return factory(path, **kw)


def pilot_names() -> tuple[str, ...]:
    """Every registered name."""
    return PILOTS.names()
