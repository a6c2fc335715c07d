"""User documents read within limits: bounded files, YAML and JSON, and plain data.

A world file is data from anyone. Whatever it holds, reading it answers in bounded time and
memory with a :class:`~safeteleop_gym.errors.ConfigError` that names the problem:

* **the file** — only a regular file is read (a FIFO, a device such as ``/dev/zero``, a
  directory are refused before any byte is read, so nothing blocks), of at most
  :data:`MAX_FILE_BYTES`, in UTF-8;
* **YAML** — parsed without executing anything (``SafeLoader``; libyaml's when installed); the
  composed document is measured *before* it is built: at most :data:`MAX_DEPTH` levels of
  nesting and :data:`MAX_VALUES` values once every alias is expanded, so a "billion laughs" of
  nested anchors is refused in microseconds instead of being expanded by whatever walks it; an
  alias that refers to a node containing it is refused;
* **JSON** — strict (no ``NaN``), with the same depth and size limits;
* **plain data** (a dict given in Python) — :func:`check_plain` applies the same limits and
  refuses a list or dict that contains itself.

Numbers too long to convert (Python refuses to parse integers of more than 4300 digits) are a
ConfigError too.
"""

from __future__ import annotations

import json
import os
import stat
from collections.abc import Mapping
from pathlib import Path
from typing import Any, BinaryIO

import yaml

from safeteleop_gym.errors import ConfigError

MAX_FILE_BYTES = 1 << 20
"""Largest document read, bytes (1 MiB: a world of a few thousand obstacles)."""
MAX_DEPTH = 32
"""Deepest nesting of mappings and lists (the world schema needs 5)."""
MAX_VALUES = 100_000
"""Most values (scalars, lists and mappings, each alias expanded) in one document."""

_Loader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


def open_regular(path: str | os.PathLike, where: str, what: str = "file") -> BinaryIO:
    """``path`` opened for reading in binary, if it is a regular file (else a ConfigError).

    A FIFO, a device or a directory is refused before any byte is read, so nothing blocks.
    """
    name = f"{what} {os.fspath(path)}"
    try:
        # O_NONBLOCK: opening a FIFO must not wait for a writer; it is refused below.
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except OSError as e:
        raise ConfigError(f"{where}: cannot read {name}: {e.strerror or e}") from None
    try:
        mode = os.fstat(fd).st_mode
        if not stat.S_ISREG(mode):
            kind = "a directory" if stat.S_ISDIR(mode) else "not a regular file"
            raise ConfigError(f"{where}: {name} is {kind}")
        os.set_blocking(fd, True)
        return os.fdopen(fd, "rb", closefd=True)
    except BaseException:
        os.close(fd)
        raise


def read_text(
    path: str | os.PathLike, where: str, what: str = "file", max_bytes: int = MAX_FILE_BYTES
) -> str:
    """The UTF-8 text of the regular file ``path``, at most ``max_bytes`` long.

    Errors read ``{where}: cannot read {what} {path}: No such file or directory``.
    """
    name = f"{what} {os.fspath(path)}"
    with open_regular(path, where, what) as f:
        try:
            size = os.fstat(f.fileno()).st_size
            if size > max_bytes:
                raise ConfigError(f"{where}: {name} holds {size} bytes, more than the {max_bytes} allowed")
            raw = f.read(max_bytes + 1)
        except OSError as e:
            raise ConfigError(f"{where}: cannot read {name}: {e.strerror or e}") from None
    if len(raw) > max_bytes:  # grew while being read
        raise ConfigError(f"{where}: {name} holds more than the {max_bytes} bytes allowed")
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as e:
        raise ConfigError(f"{where}: {name} is not UTF-8 text (byte {e.start})") from None


def parse(text: str, kind: str, where: str) -> Any:
    """The document in ``text`` (``kind`` ``"yaml"`` or ``"json"``), within the limits above.

    ``text`` may come from a file (:func:`read_text` already bounded it) or straight from a user
    (JSON text on the command line), so its length is bounded here too.
    """
    if len(text) > MAX_FILE_BYTES:
        raise ConfigError(f"{where}: longer than {MAX_FILE_BYTES} characters")
    if kind == "json":
        try:
            data = json.loads(text, parse_constant=_refuse_constant)
        except RecursionError:
            raise ConfigError(f"{where}: nested deeper than {MAX_DEPTH} levels") from None
        except ValueError as e:  # JSONDecodeError, or an integer too long to convert
            raise ConfigError(f"{where} is not valid JSON: {_one_line(e)}") from None
        check_plain(data, where)
        return data
    if kind != "yaml":
        raise ValueError(f"kind: expected 'yaml' or 'json', got {kind!r}")
    loader = _Loader(text)
    try:
        node = loader.get_single_node()
        if node is None:
            return None
        _measure(node, where)
        return loader.construct_document(node)
    except ConfigError:  # a limit, already worded (ConfigError is a ValueError: not the one below)
        raise
    except yaml.YAMLError as e:
        raise ConfigError(f"{where} is not valid YAML: {_one_line(e)}") from None
    except RecursionError:  # the pure-Python composer, on nesting libyaml would have refused
        raise ConfigError(f"{where}: nested deeper than {MAX_DEPTH} levels") from None
    except ValueError as e:  # an integer of more than 4300 digits
        raise ConfigError(f"{where}: a value cannot be read ({_one_line(e)})") from None
    finally:
        loader.dispose()


def check_plain(value: Any, where: str) -> None:
    """Refuse plain data deeper than :data:`MAX_DEPTH`, larger than :data:`MAX_VALUES`, or
    containing itself (dicts, lists and tuples are walked; anything else is one value)."""
    count = 0
    # An explicit stack: (container, depth, ids of the containers above it).
    stack: list[tuple[Any, int, frozenset[int]]] = [(value, 1, frozenset())]
    while stack:
        node, depth, above = stack.pop()
        count += 1
        if count > MAX_VALUES:
            raise ConfigError(f"{where}: more than {MAX_VALUES} values")
        if isinstance(node, Mapping):
            children = list(node.values())
        elif isinstance(node, list | tuple):
            children = list(node)
        else:
            continue
        if id(node) in above:
            raise ConfigError(f"{where}: a list or mapping contains itself")
        if depth > MAX_DEPTH:
            raise ConfigError(f"{where}: nested deeper than {MAX_DEPTH} levels")
        inner = above | {id(node)}
        stack.extend((child, depth + 1, inner) for child in children)


def _measure(root: yaml.Node, where: str) -> None:
    """Depth and expanded size of a composed YAML graph, in time linear in its distinct nodes.

    Aliases make the graph a DAG whose expansion can be exponential in its size; sizes and
    depths are memoised per node, so nothing is expanded to be measured.
    """
    size: dict[int, int] = {}
    depth: dict[int, int] = {}
    on_path: set[int] = set()
    stack: list[tuple[yaml.Node, bool]] = [(root, False)]
    while stack:
        node, done = stack.pop()
        key = id(node)
        kids = _children(node)
        if done:
            on_path.discard(key)
            size[key] = 1 + sum(size[id(k)] for k in kids)
            depth[key] = 1 + max((depth[id(k)] for k in kids), default=0)
            if size[key] > MAX_VALUES:
                raise ConfigError(f"{where}: more than {MAX_VALUES} values once its aliases are expanded")
            if depth[key] > MAX_DEPTH:
                raise ConfigError(f"{where}: nested deeper than {MAX_DEPTH} levels")
            continue
        if key in size:
            continue
        on_path.add(key)
        stack.append((node, True))
        for k in kids:
            if id(k) in on_path:
                raise ConfigError(f"{where}: an alias refers to a node that contains it")
            if id(k) not in size:
                stack.append((k, False))


def _children(node: yaml.Node) -> list[yaml.Node]:
    if isinstance(node, yaml.SequenceNode):
        return list(node.value)
    if isinstance(node, yaml.MappingNode):
        return [n for pair in node.value for n in pair]
    return []


def _refuse_constant(name: str) -> Any:
    raise ValueError(f"{name} is not JSON (write a finite number)")


def _one_line(e: Exception) -> str:
    text = " ".join(str(e).split())
    return text if len(text) <= 200 else text[:197] + "..."


def suffix_kind(path: Path) -> str | None:
    """``"yaml"`` or ``"json"`` from a file's suffix, None for anything else."""
    return {".yaml": "yaml", ".yml": "yaml", ".json": "json"}.get(path.suffix.lower())
