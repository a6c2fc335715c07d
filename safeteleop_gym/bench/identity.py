"""What an episode is, beyond the names on the command line: the world's content, the pilot's model,
the code that flew it.

A benchmark row is keyed by the *content hash* of the world it flew (:attr:`World.key` of the
concrete world, after a procedural one is drawn from its seed) and, for a learned pilot, by the
SHA-256 of its model file, so editing a world file or replacing a model and rerunning into the same
directory flies those episodes again instead of counting stale rows. The code version is recorded
in every row but is not part of the key (a new commit does not invalidate a finished benchmark;
the summary says which versions its rows came from).
"""

from __future__ import annotations

import functools
import hashlib
import subprocess
from pathlib import Path

from safeteleop_gym.worlds.splits import SeedSplit
from safeteleop_gym.worlds.world import World


def world_key(world: str | World, split: SeedSplit, seed: int) -> str:
    """The content hash of the world episode ``seed`` flies (a procedural world drawn from the split).

    ``world`` is a preset name or a world file, as given to ``gym.make`` (read now: a file edited
    since gives the new key), or its loaded :class:`~safeteleop_gym.worlds.World`.
    """
    from safeteleop_gym.worlds import load_world

    return load_world(world).realize(split.world_seed(seed)).key


def file_sha256(path: str | Path) -> str:
    """SHA-256 of a file's bytes, hex."""
    h = hashlib.sha256()
    with Path(path).open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def pilot_sha256(name: str) -> str | None:
    """SHA-256 of a learned pilot's model (the shipped ``.zip``, or the ``.zip`` given as the
    pilot); None for a scripted pilot."""
    try:
        from agents.registry import is_model_path, pilot_spec

        path = Path(name).expanduser() if is_model_path(name) else pilot_spec(name).model_path()
    except Exception:  # noqa: BLE001  (an unknown or custom pilot has no model file to hash)
        return None
    return file_sha256(path) if path is not None and path.is_file() else None


@functools.lru_cache(maxsize=1)
def code_version() -> str:
    """The package version and, in a git checkout, the commit and a dirty flag.

    ``0.1.0+git.a70db10c3f2e`` for a clean checkout, ``0.1.0+git.a70db10c3f2e.dirty`` with
    uncommitted changes to tracked files, ``0.1.0`` outside a checkout.
    """
    import safeteleop_gym

    version = safeteleop_gym.__version__
    root = Path(__file__).resolve().parents[2]
    try:
        if Path(_git(root, "rev-parse", "--show-toplevel")).resolve() != root:
            return version  # installed inside some other repository's tree
        sha = _git(root, "rev-parse", "--short=12", "HEAD")
        dirty = _git(root, "status", "--porcelain", "--untracked-files=no")
    except (OSError, subprocess.SubprocessError):
        return version
    return f"{version}+git.{sha}" + (".dirty" if dirty else "")


def _git(root: Path, *args: str) -> str:
    out = subprocess.run(
        ["git", "-C", str(root), *args], capture_output=True, text=True, timeout=10, check=True
    )
    return out.stdout.strip()
