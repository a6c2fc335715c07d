"""The report's result files: one JSON document per part, ``<results dir>/<part>.json``.

A document holds ``part``, ``settings`` (what was run), ``values`` (the numbers the docs quote),
``stamp`` (:func:`~safeteleop_gym.report.provenance.stamp`: code version, source hash, model
hashes, the machine and its load at the start), ``load_average_end`` and ``timing`` (wall and CPU
seconds, the CPU time of finished child processes included). A part is *finished* when its file
exists with the same settings and the current source hash; ``safeteleop report`` skips those.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from safeteleop_gym.reproduce._common import jsonable

RESULTS_DIR = Path("docs") / "results"
"""Where the full report writes, relative to the repository root (the docs quote these files)."""


def path_of(directory: Path, part: str) -> Path:
    return Path(directory) / f"{part}.json"


def write(directory: Path, document: Mapping[str, Any]) -> Path:
    """Write one part's document (atomically: a killed run leaves the previous file or none)."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    path = path_of(directory, document["part"])
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(jsonable(document), indent=1, sort_keys=True) + "\n", encoding="utf-8")
    os.replace(tmp, path)
    return path


def read(directory: Path, part: str) -> dict[str, Any] | None:
    """The document of ``part`` in ``directory``, or None."""
    path = path_of(directory, part)
    if not path.is_file():
        return None
    return json.loads(path.read_text(encoding="utf-8"))


def read_all(directory: Path, parts: Iterable[str]) -> dict[str, dict[str, Any]]:
    """``{part: document}`` for every part of ``parts`` with a file in ``directory``."""
    out = {}
    for name in parts:
        doc = read(directory, name)
        if doc is not None:
            out[name] = doc
    return out


def status(document: Mapping[str, Any] | None, settings: Mapping[str, Any], source_sha256: str) -> str:
    """``"missing"``, ``"other settings"``, ``"stale"`` (the code changed since) or ``"finished"``."""
    if document is None:
        return "missing"
    if jsonable(dict(settings)) != document.get("settings"):
        return "other settings"
    if document.get("stamp", {}).get("source_sha256") != source_sha256:
        return "stale"
    return "finished"
