"""Numbers in Markdown that come from the report: markers, filling them in, checking them.

The docs quote results in two forms, both invisible when the Markdown is rendered:

* a **block**, regenerated whole (a table, a list, a provenance line)::

      <!-- report: scenario1.summary -->
      | ... |
      <!-- /report -->

  ``scenario1.summary`` names a renderer (:data:`Block`) registered by the part ``scenario1``;

* an **inline value** inside prose::

      at rest <!-- value: scenario1.first_stop_m spread -->1.21 (1.05–2.08)<!-- /value --> m

  a dotted path into a part's ``values`` (list items by index), and a format:
  :func:`format_value`.

:func:`fill` rewrites every marker's content from the results; :func:`check` lists the markers
whose content differs from what the results give (``tests/safeteleop_gym/report/test_docs_numbers.py``
fails on any). A number typed by hand outside a marker is not checked, so results go inside them.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from safeteleop_gym.errors import ConfigError

Results = Mapping[str, Mapping[str, Any]]
"""``{part name: part document}``; a document has ``values``, ``settings`` and ``stamp``."""
Block = Callable[[Results], str]
"""A block renderer: the results of every part -> the block's Markdown (no trailing newline)."""

# A marker quoted in inline code (a backtick just before it) is an example, not a marker.
_BLOCK = re.compile(r"(?<!`)<!-- report: (?P<name>[\w.-]+) -->\n(?P<body>.*?)<!-- /report -->", re.DOTALL)
_VALUE = re.compile(
    r"(?<!`)<!-- value: (?P<path>[\w.-]+)(?: (?P<spec>[^ ]+))? -->(?P<body>.*?)<!-- /value -->", re.DOTALL
)
DASH = "–"


@dataclass(frozen=True)
class Mismatch:
    """A marker whose content is not what the results give."""

    file: str
    line: int
    marker: str
    found: str
    expected: str

    def __str__(self) -> str:
        where = f"{self.file}:{self.line}: {self.marker}"
        return f"{where}: the doc has {self.found!r}, the report gives {self.expected!r}"


def _auto(value: Any) -> str:
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return "-" if not math.isfinite(value) else f"{value:.2f}"
    return str(value)


def _number(value: Any, spec: str | None) -> str:
    if value is None:
        return "-"
    if spec is None or isinstance(value, (str, bool)):
        return _auto(value)
    return format(value, spec)


def format_value(value: Any, spec: str | None = None) -> str:
    """Text for one value.

    ``spec`` is None (automatic: floats to 2 decimals, None as ``-``), a Python format spec after a
    colon (``:.1f``, ``:.0%``, ``:d``), ``spread`` / ``spread:.1f`` for a distribution
    (:func:`~safeteleop_gym.stats.spread`: ``median (min–max)``, or ``value (every seed)``),
    ``range`` / ``range:.1f`` (``min–max``), ``n`` (how many values a distribution holds), ``share`` for a
    :func:`~safeteleop_gym.stats.share` (``15 % [10–22]``, the Wilson 95 % interval) or ``pct``
    (``15 %``), or ``count`` (how many items a list holds).
    """
    kind, _, fmt = (spec or "").partition(":")
    fmt = fmt or None
    if kind == "count":
        if not isinstance(value, (list, tuple, Mapping)):
            raise ConfigError(f"format {spec!r}: needs a list, got {value!r}")
        return str(len(value))
    if kind in ("share", "pct"):
        if not isinstance(value, Mapping) or "share" not in value:
            raise ConfigError(f"format {spec!r}: needs a share (k, n, share, low, high), got {value!r}")
        return share_text(value, interval=kind == "share")
    if kind in ("spread", "range", "n"):
        if not isinstance(value, Mapping) or "median" not in value:
            raise ConfigError(f"format {spec!r}: needs a distribution (median, min, max), got {value!r}")
        if kind == "n":
            return str(value["n"])
        low, high = _number(value["min"], fmt), _number(value["max"], fmt)
        if low == high:  # the same at every seed
            return low if kind == "range" else f"{low} (every seed)"
        span = f"{low}{DASH}{high}"
        return span if kind == "range" else f"{_number(value['median'], fmt)} ({span})"
    if kind:
        raise ConfigError(f"format {spec!r}: expected spread, range, n, share, pct, count or :SPEC")
    return _number(value, fmt)


def spread_text(value: Mapping[str, Any] | None, unit: str = "", fmt: str = "spread") -> str:
    """A spread with its unit: ``1.40 (1.21–2.08) m``, ``0.38 m (every seed)``, or ``-`` if empty."""
    if value is None or value.get("median") is None:
        return "-"
    text = format_value(value, fmt)
    same = " (every seed)"
    if text.endswith(same):
        return f"{text[: -len(same)]} {unit}".rstrip() + same
    return f"{text} {unit}".rstrip()


def share_text(s: Mapping[str, Any], interval: bool = True) -> str:
    """A :func:`~safeteleop_gym.stats.share` as ``71 % [64–77]`` (the Wilson 95 % interval in brackets)."""
    if s.get("share") is None:
        return "-"
    text = f"{100 * s['share']:.0f} %"
    return f"{text} [{100 * s['low']:.0f}{DASH}{100 * s['high']:.0f}]" if interval else text


def lookup(results: Results, path: str) -> Any:
    """The value at ``part.key.subkey...`` (list items by index) in the parts' ``values``."""
    part, _, rest = path.partition(".")
    if part not in results:
        raise KeyError(f"{path}: no results for part {part!r}")
    value: Any = results[part]["values"]
    for key in rest.split(".") if rest else ():
        if isinstance(value, Mapping) and key in value:
            value = value[key]
        elif isinstance(value, list) and key.lstrip("-").isdigit() and -len(value) <= int(key) < len(value):
            value = value[int(key)]
        else:
            raise KeyError(f"{path}: no {key!r} in the results")
    return value


def _render_block(name: str, results: Results, blocks: Mapping[str, Block]) -> str:
    if name not in blocks:
        raise ConfigError(f"{name}: no such report block; known: {', '.join(sorted(blocks))}")
    return blocks[name](results).rstrip("\n") + "\n"


def _line(text: str, offset: int) -> int:
    return text.count("\n", 0, offset) + 1


def _rewrite(
    text: str, results: Results, blocks: Mapping[str, Block], file: str
) -> tuple[str, list[Mismatch]]:
    """``text`` with every marker filled in, and the markers whose content changed."""
    mismatches: list[Mismatch] = []
    out: list[str] = []
    pos = 0
    for m in _BLOCK.finditer(text):
        out.append(_rewrite_values(text[pos : m.start()], results, file, _line(text, pos), mismatches))
        try:
            expected = _render_block(m["name"], results, blocks)
        except KeyError as e:  # a part not run yet: keep the text, report it
            expected = m["body"]
            why = f"no results for {e}"
            mismatches.append(Mismatch(file, _line(text, m.start()), f"report: {m['name']}", m["body"], why))
        else:
            if m["body"] != expected:
                line = _line(text, m.start())
                mismatches.append(Mismatch(file, line, f"report: {m['name']}", m["body"], expected))
        out.append(f"<!-- report: {m['name']} -->\n{expected}<!-- /report -->")
        pos = m.end()
    out.append(_rewrite_values(text[pos:], results, file, _line(text, pos), mismatches))
    return "".join(out), mismatches


def _rewrite_values(
    text: str, results: Results, file: str, first_line: int, mismatches: list[Mismatch]
) -> str:
    def one(m: re.Match) -> str:
        line = first_line + text.count("\n", 0, m.start())
        try:
            expected = format_value(lookup(results, m["path"]), m["spec"])
        except KeyError as e:
            mismatches.append(Mismatch(file, line, f"value: {m['path']}", m["body"], str(e)))
            return m.group(0)
        if m["body"] != expected:
            mismatches.append(Mismatch(file, line, f"value: {m['path']}", m["body"], expected))
        spec = f" {m['spec']}" if m["spec"] else ""
        return f"<!-- value: {m['path']}{spec} -->{expected}<!-- /value -->"

    return _VALUE.sub(one, text)


def markers(text: str) -> list[str]:
    """The names of the blocks and the paths of the values a Markdown text quotes, in order."""
    names = [f"report: {m['name']}" for m in _BLOCK.finditer(text)]
    outside = _BLOCK.sub("", text)
    return names + [f"value: {m['path']}" for m in _VALUE.finditer(outside)]


def parts_quoted(text: str) -> set[str]:
    """The parts whose results a Markdown text quotes (block and value markers)."""
    names = [m["name"] for m in _BLOCK.finditer(text)] + [m["path"] for m in _VALUE.finditer(text)]
    return {n.split(".", 1)[0] for n in names}


def fill(
    path: Path, results: Results, blocks: Mapping[str, Block], root: Path | None = None
) -> list[Mismatch]:
    """Rewrite the markers of the file at ``path`` from ``results``; the markers that changed."""
    text = path.read_text(encoding="utf-8")
    name = str(path.relative_to(root)) if root else str(path)
    new, changed = _rewrite(text, results, blocks, name)
    if new != text:
        path.write_text(new, encoding="utf-8")
    return changed


def check(
    paths: Iterable[Path], results: Results, blocks: Mapping[str, Block], root: Path | None = None
) -> list[Mismatch]:
    """Every marker in ``paths`` whose content differs from what ``results`` give (nothing written)."""
    out: list[Mismatch] = []
    for path in paths:
        name = str(path.relative_to(root)) if root else str(path)
        out += _rewrite(path.read_text(encoding="utf-8"), results, blocks, name)[1]
    return out


def render(text: str, results: Results, blocks: Mapping[str, Block]) -> str:
    """``text`` with every marker filled in (for a copy of a doc outside the repository)."""
    return _rewrite(text, results, blocks, "<text>")[0]
