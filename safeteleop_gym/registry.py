"""One registry style for every kind of part: shields, pilots, worlds, sensor suites, backends.

A :class:`Registry` maps names to factories. A factory is a callable, or a ``"module:attribute"``
string imported only when first used (so a registry can list a pilot that needs torch without
importing torch). The parameters a part takes are those of its factory's signature: there is no
second list of them to keep in step.

Built-in parts register themselves in the module that defines them
(``register_shield("px4", PX4Shield)`` at the bottom of ``shields/px4.py``). A registry knows the
packages that hold built-in parts and imports each of their public modules the first time it is
asked for a name, so adding a part is writing its module; nothing else lists it. Code outside the
project registers its own parts the same way, before asking for them by name, or names them by
``"package.module:Name"`` wherever a registered name is taken (``make_shield``, ``make_pilot``,
``gym.make(shield=...)``, ``safeteleop bench --shields/--pilots``): a name with a ``:`` that is not
registered is imported as a target.

:meth:`Registry.resolve` is the one place a name becomes a factory; error messages, ``--help``
texts and the benchmark's checks all read :meth:`Registry.names`.
"""

from __future__ import annotations

import copy
import difflib
import importlib
import inspect
import pkgutil
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

from safeteleop_gym.errors import ConfigError


def _key(name: str) -> str:
    """Names compare case-insensitively, with ``_`` and ``-`` the same."""
    return name.strip().lower().replace("_", "-")


def load_target(target: str) -> Any:
    """Import ``"module:attribute"`` (the attribute may be dotted) and return the attribute."""
    module_name, _, attribute = target.partition(":")
    obj: Any = importlib.import_module(module_name)
    for part in attribute.split("."):
        obj = getattr(obj, part)
    return obj


def is_target(name: str) -> bool:
    """Whether ``name`` has the form ``"package.module:Name"`` (one ``:``, text on both sides)."""
    return isinstance(name, str) and name.count(":") == 1 and all(p.strip() for p in name.split(":"))


def import_target(target: str, path: str) -> Callable[..., Any]:
    """:func:`load_target` for a user's ``"package.module:Name"``, with one-line errors.

    Raises
    ------
    ConfigError
        ``target`` is malformed, its module cannot be found, it lacks the attribute, or the
        attribute is not callable (the message starts with ``path``). Errors raised *inside* the
        user's module while it imports propagate unchanged: they are the user's to read.
    """
    target = target.strip()
    if not is_target(target):
        raise ConfigError(f"{path}: {target!r}: expected 'package.module:Name'")
    module_name, _, attribute = target.partition(":")
    try:
        obj = load_target(target)
    except ModuleNotFoundError as e:
        if e.name is None or not module_name.startswith(e.name):
            raise
        raise ConfigError(
            f"{path}: {target!r}: no module named {e.name!r} (install it, or run from the directory "
            "that holds it, or add that directory to PYTHONPATH)"
        ) from None
    except AttributeError:
        raise ConfigError(
            f"{path}: {target!r}: module {module_name!r} has no attribute {attribute!r}"
        ) from None
    if not callable(obj):
        raise ConfigError(f"{path}: {target!r} is a {type(obj).__name__}, not a class or function")
    return obj


class SpecFactory:
    """A dict (a world or sensor spec) as a factory: each call returns a fresh deep copy."""

    def __init__(self, spec: Mapping[str, Any]) -> None:
        self._spec = copy.deepcopy(dict(spec))

    def __call__(self) -> dict[str, Any]:
        return copy.deepcopy(self._spec)


@dataclass(frozen=True)
class Entry:
    """One registered part.

    Attributes
    ----------
    name : str
        The registered name.
    target : callable or str
        The factory, or ``"module:attribute"`` of it.
    summary : str
        One line for listings and ``--help``.
    meta : mapping
        What else the registry of this kind records (a learned pilot's model file, ...).
    """

    name: str
    target: Callable[..., Any] | str
    summary: str = ""
    meta: Mapping[str, Any] = field(default_factory=lambda: MappingProxyType({}))

    def load(self) -> Callable[..., Any]:
        """The factory (imported on first use when the target is a string)."""
        return load_target(self.target) if isinstance(self.target, str) else self.target


class Registry:
    """Names of one kind of part, each with a factory.

    Parameters
    ----------
    kind : str
        What the parts are, for messages (``"shield"``).
    packages : iterable of str
        Packages whose public modules (names not starting with ``_``; subpackages excluded) are
        imported once, before the first lookup, so that the parts they define register themselves.
    targets : bool
        Whether an unregistered ``"package.module:Name"`` is imported as a part (shields, pilots).
    """

    def __init__(self, kind: str, packages: Iterable[str] = (), targets: bool = False) -> None:
        self.kind = kind
        self.targets = targets
        self._packages = tuple(packages)
        self._entries: dict[str, Entry] = {}
        self._discovered = not self._packages

    # ------------------------------------------------------------------ registration

    def register(
        self,
        name: str,
        target: Callable[..., Any] | str,
        summary: str = "",
        *,
        overwrite: bool = False,
        **meta: Any,
    ) -> Entry:
        """Add ``name``; ``target`` is the factory or ``"module:attribute"``.

        Raises
        ------
        ConfigError
            ``name`` is empty or taken (unless ``overwrite``), or ``target`` is neither callable
            nor ``"module:attribute"``.
        """
        if not isinstance(name, str) or not name.strip():
            raise ConfigError(f"name: a {self.kind} name must be a non-empty string, got {name!r}")
        key = _key(name)
        if key in self._entries and not overwrite:
            raise ConfigError(
                f"name: {self.kind} {name!r} is already registered (pass overwrite=True to replace it)"
            )
        if isinstance(target, str):
            if target.count(":") != 1 or not all(target.split(":")):
                raise ConfigError(f"target: must be 'module:attribute', got {target!r}")
        elif not callable(target):
            raise ConfigError(f"target: expected a callable or 'module:attribute', got {target!r}")
        entry = Entry(key, target, summary, MappingProxyType(dict(meta)))
        self._entries[key] = entry
        return entry

    def register_spec(
        self,
        name: str,
        spec: Mapping[str, Any] | Callable[[], Mapping[str, Any]],
        summary: str = "",
        *,
        overwrite: bool = False,
    ) -> Entry:
        """Register a data spec (a dict, or a function returning one) whose factory hands out copies."""
        return self.register(
            name, spec if callable(spec) else SpecFactory(spec), summary, overwrite=overwrite
        )

    def spec(self, name: str, field_path: str | None = None) -> dict[str, Any]:
        """A fresh copy of the spec registered as ``name``."""
        return dict(self.resolve(name, field_path)())

    # ------------------------------------------------------------------ lookup

    def _discover(self) -> None:
        if self._discovered:
            return
        self._discovered = True  # first: a module that asks for names while importing sees the rest
        for package_name in self._packages:
            package = importlib.import_module(package_name)
            for info in pkgutil.iter_modules(package.__path__):
                if not info.ispkg and not info.name.startswith("_"):
                    importlib.import_module(f"{package_name}.{info.name}")

    def names(self) -> tuple[str, ...]:
        """Every registered name, in registration order."""
        self._discover()
        return tuple(self._entries)

    def __contains__(self, name: object) -> bool:
        self._discover()
        return isinstance(name, str) and _key(name) in self._entries

    def entry(self, name: str, field_path: str | None = None) -> Entry:
        """The :class:`Entry` of ``name``.

        A name that is not registered but reads ``"package.module:Name"`` is imported
        (:func:`import_target`) and returned as an unregistered entry of that name.

        Raises
        ------
        ConfigError
            For an unknown name; the message (starting with ``field_path``, by default the kind)
            lists every known name and suggests the closest.
        """
        self._discover()
        path = self.kind if field_path is None else field_path
        if not isinstance(name, str):
            raise ConfigError(f"{path}: a {self.kind} name must be a string, got {type(name).__name__}")
        key = _key(name)
        if key not in self._entries and self.targets and is_target(name):
            factory = import_target(name, path)
            doc = (factory.__doc__ or "").strip()
            return Entry(name.strip(), factory, doc.splitlines()[0] if doc else "")
        if key not in self._entries:
            close = difflib.get_close_matches(key, list(self._entries), n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise ConfigError(
                f"{path}: unknown {self.kind} {name!r}{hint}; known: {', '.join(self._entries)}"
                + (" (or 'package.module:Name')" if self.targets else "")
            )
        return self._entries[key]

    def resolve(self, name: str, field_path: str | None = None) -> Callable[..., Any]:
        """The factory registered as ``name`` (the one place a name becomes code)."""
        return self.entry(name, field_path).load()

    # ------------------------------------------------------------------ parameters

    @staticmethod
    def parameters(factory: Callable[..., Any], skip: int = 0) -> tuple[list[inspect.Parameter], bool]:
        """The keyword parameters of ``factory`` after its first ``skip``, and whether it takes ``**kw``."""
        params = list(inspect.signature(factory).parameters.values())[skip:]
        named = [p for p in params if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)]
        return named, any(p.kind is p.VAR_KEYWORD for p in params)

    def check_params(
        self,
        name: str,
        factory: Callable[..., Any],
        given: Iterable[str],
        skip: int = 0,
        extra: Iterable[str] = (),
        exclude: Iterable[str] = (),
    ) -> None:
        """Raise :class:`ConfigError` naming a parameter ``factory`` does not take, or one it needs.

        ``extra`` are names accepted besides the factory's own, ``exclude`` factory parameters the
        caller fills itself (both handled by the caller).
        """
        named, var_kw = self.parameters(factory, skip)
        named = [p for p in named if p.name not in set(exclude)]
        given = set(given)
        accepted = [*extra, *(p.name for p in named)]
        unknown = sorted(given - set(accepted))
        if unknown and not var_kw:
            raise ConfigError(
                f"{unknown[0]}: not a parameter of the {name!r} {self.kind}; "
                f"accepted: {', '.join(accepted) or 'none'}"
            )
        for p in named:
            if p.default is p.empty and p.name not in given:
                raise ConfigError(f"{p.name}: the {name!r} {self.kind} needs {p.name}=")

    def accepts(self, factory: Callable[..., Any], parameter: str, skip: int = 0) -> bool:
        """Whether ``factory`` takes a keyword ``parameter`` by name."""
        named, _ = self.parameters(factory, skip)
        return any(p.name == parameter for p in named)
