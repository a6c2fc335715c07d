"""Where a number comes from: the code that produced it, the models it flew, the machine it ran on.

Every result file of ``safeteleop report`` carries a :func:`stamp`, and every figure it writes
carries the same stamp in a PNG text chunk (:func:`stamp_png`), so a number or a plot in the docs
can be traced to the code version and model files that made it.

``source_sha256`` hashes the contents of the code that computes results (the Python files of
``safeteleop_gym``, ``shields`` and ``agents``, the shipped models, ``pyproject.toml``), not the
docs, the results, or the report's own code (:data:`_NOT_MEASURING`): regenerating and committing
the docs leaves it unchanged, and any change to what is measured changes it. A result whose stamp differs
from the current tree's is *stale* (``safeteleop report --status``).
"""

from __future__ import annotations

import hashlib
import json
import os
import platform
import subprocess
import sys
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

REPO_ROOT = Path(__file__).resolve().parents[2]
"""The repository (or installed tree) root: the parent of ``safeteleop_gym``."""

SOURCE_PACKAGES = ("safeteleop_gym", "shields", "agents")
MODELS_DIR = REPO_ROOT / "agents" / "models"
_NOT_MEASURING = "safeteleop_gym/report/"
"""The report's own code (its parts, their tables, the command): it runs the measuring code and
reduces what it returns, so editing it leaves the episodes flown unchanged; a part whose reduction
changed is rerun with ``safeteleop report --only PART --force`` (a benchmark resumes its episodes)."""
PNG_KEY = "safeteleop-report"
"""The PNG text chunk holding a figure's stamp (JSON)."""


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def source_files(root: Path = REPO_ROOT) -> list[Path]:
    """The files :func:`source_sha256` hashes, sorted (see the module docstring)."""
    files: list[Path] = []
    for package in SOURCE_PACKAGES:
        files += [p for p in (root / package).rglob("*.py") if "__pycache__" not in p.parts]
    files += sorted((root / "agents" / "models").glob("*.zip"))
    if (root / "pyproject.toml").is_file():
        files.append(root / "pyproject.toml")
    return sorted(p for p in set(files) if not p.relative_to(root).as_posix().startswith(_NOT_MEASURING))


def source_sha256(root: Path = REPO_ROOT) -> str:
    """One SHA-256 over the relative path and contents of every :func:`source_files` entry."""
    h = hashlib.sha256()
    for path in source_files(root):
        h.update(path.relative_to(root).as_posix().encode())
        h.update(b"\0")
        h.update(_sha256(path).encode())
    return h.hexdigest()


def model_hashes(models_dir: Path = MODELS_DIR) -> dict[str, str]:
    """``{file name: SHA-256}`` of every shipped model (``agents/models/*.zip``)."""
    return {p.name: _sha256(p) for p in sorted(Path(models_dir).glob("*.zip"))}


def code_version(root: Path = REPO_ROOT) -> str:
    """``git describe --always`` of the checkout, ``+dirty`` when measuring code is uncommitted.

    ``"unknown"`` outside a git checkout (an installed copy); :func:`source_sha256` identifies
    the code either way.
    """
    try:
        described = subprocess.run(
            ["git", "-C", str(root), "describe", "--always", "--abbrev=12"],
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout.strip()
        changed = subprocess.run(
            ["git", "-C", str(root), "status", "--porcelain", "--", *SOURCE_PACKAGES, "pyproject.toml"],
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    changed_lines = [line for line in changed.splitlines() if _NOT_MEASURING not in line]
    return described + ("+dirty" if changed_lines else "")


def machine() -> dict[str, Any]:
    """What a timing depends on: CPU count, load average now, platform, Python."""
    try:
        load = [round(x, 2) for x in os.getloadavg()]
    except OSError:
        load = None
    return {
        "cpus": os.cpu_count(),
        "load_average": load,
        "platform": platform.platform(),
        "processor": platform.machine(),
        "python": sys.version.split()[0],
    }


def stamp(root: Path = REPO_ROOT) -> dict[str, Any]:
    """The provenance of a result produced now: code version, source hash, model hashes, machine."""
    return {
        "code_version": code_version(root),
        "source_sha256": source_sha256(root),
        "models": model_hashes(root / "agents" / "models"),
        "machine": machine(),
    }


def stamp_png(path: Path | str, record: Mapping[str, Any]) -> Path:
    """Write ``record`` (a stamp, JSON) into the PNG at ``path`` as the text chunk :data:`PNG_KEY`."""
    from PIL import Image, PngImagePlugin

    path = Path(path)
    with Image.open(path) as image:
        image.load()
        info = PngImagePlugin.PngInfo()
        for key, value in image.text.items() if hasattr(image, "text") else ():
            if key != PNG_KEY:
                info.add_text(key, value)
        info.add_text(PNG_KEY, json.dumps(dict(record), sort_keys=True))
        image.save(path, pnginfo=info)
    return path


def png_stamp(path: Path | str) -> dict[str, Any] | None:
    """The stamp :func:`stamp_png` wrote into a PNG, or None if it has none."""
    from PIL import Image

    with Image.open(path) as image:
        text = getattr(image, "text", {}).get(PNG_KEY)
    return json.loads(text) if text else None


def short(record: Mapping[str, Any], names: Iterable[str] | None = None) -> str:
    """One line for a doc: ``code 6e7e696, models reckless-ppo 1a2b3c4d, ...`` (hashes shortened)."""
    models = record.get("models", {})
    chosen = sorted(models) if names is None else [n for n in names if n in models]
    parts = [f"code {record.get('code_version', 'unknown')}"]
    parts += [f"{Path(n).stem} {models[n][:8]}" for n in chosen]
    return ", ".join(parts)
