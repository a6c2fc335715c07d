"""A part of the report: one experiment, the numbers it produces and the Markdown blocks quoting them.

Each part lives in a module of :mod:`safeteleop_gym.report.parts` that ends with
``register_part(Part(...))``; the report's registry finds it there (nothing else lists it).
A part's ``run(settings, where)`` does the measuring and returns its ``values`` (plain JSON),
writing its figures into ``where.figures`` and any resumable work (a benchmark's episodes) under
``where.work``; its ``blocks`` render Markdown from the results of every part
(:data:`~safeteleop_gym.report.markdown.Block`), registered under ``"<part>.<block>"``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

from safeteleop_gym.registry import Registry
from safeteleop_gym.report.markdown import Block


@dataclass(frozen=True)
class Where:
    """Where a part writes: ``figures`` (the PNGs the docs include), ``work`` (scratch it may resume)."""

    figures: Path
    work: Path


Runner = Callable[[Mapping[str, Any], Where], dict]
"""``(settings, where) -> values``."""


@dataclass(frozen=True)
class Part:
    """One experiment of the report.

    Attributes
    ----------
    name : str
        The part's name: the results file ``<name>.json`` and the first word of every marker path.
    summary : str
        One line: what it measures.
    run : callable
        ``(settings, where) -> values`` (see the module docstring).
    full, quick : mapping
        The settings of the full run and of ``--quick`` (CI-sized).
    blocks : mapping
        Block name -> renderer.
    figures : tuple of str
        The file names ``run`` writes into ``where.figures``.
    minutes : float
        Rough CPU minutes of the full run on one core (the order parts run in: cheap first).
    """

    name: str
    summary: str
    run: Runner
    full: Mapping[str, Any]
    quick: Mapping[str, Any]
    blocks: Mapping[str, Block] = field(default_factory=lambda: MappingProxyType({}))
    figures: tuple[str, ...] = ()
    minutes: float = 1.0

    def __call__(self) -> Part:
        return self

    def settings(self, quick: bool) -> dict[str, Any]:
        """The settings of a full or ``--quick`` run."""
        return dict(self.quick if quick else self.full)


PARTS = Registry("report part", packages=("safeteleop_gym.report.parts",))


def register_part(part: Part) -> Part:
    """Add ``part`` to the report (at the end of the module defining it)."""
    PARTS.register(part.name, part, part.summary)
    return part


def part_names() -> tuple[str, ...]:
    """Every part, cheapest first (the order ``safeteleop report`` runs them)."""
    names = PARTS.names()
    return tuple(sorted(names, key=lambda n: (get_part(n).minutes, names.index(n))))


def get_part(name: str) -> Part:
    """The part registered as ``name`` (a :class:`~safeteleop_gym.errors.ConfigError` if unknown)."""
    return PARTS.resolve(name, "part")()


def all_blocks() -> dict[str, Block]:
    """Every block renderer of every part, keyed ``"<part>.<block>"``."""
    out: dict[str, Block] = {}
    for name in PARTS.names():
        part = get_part(name)
        out.update({f"{part.name}.{b}": fn for b, fn in part.blocks.items()})
    return out
