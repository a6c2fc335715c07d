"""``episodes.jsonl``: the append-only record of a benchmark, one JSON object per finished episode.

Durability: every row is written as one line, flushed and ``fsync``-ed before the next episode is
counted, so a run killed at any instant (SIGKILL, power loss) loses at most the episode being
written. Opening the store reads the existing rows; a last line cut short by such a kill (or any
line that does not parse) is dropped and the file rewritten cleanly (write a temporary file, fsync,
rename), so a rerun into the same directory completes every episode exactly once.

Only one process writes a store at a time: :class:`EpisodeStore` holds an exclusive lock on
``.episodes.lock`` beside the file while open.
"""

from __future__ import annotations

import fcntl
import json
import math
import os
import warnings
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from safeteleop_gym.bench.matrix import row_key
from safeteleop_gym.errors import ConfigError

EPISODES_FILE = "episodes.jsonl"


def _jsonable(value: Any) -> Any:
    """Plain JSON values: numpy scalars and arrays unwrapped, non-finite floats as null."""
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if hasattr(value, "tolist"):  # numpy scalar or array
        return _jsonable(value.tolist())
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def encode_row(row: dict) -> str:
    """One line of strict JSON (no NaN/Infinity tokens), without the newline."""
    return json.dumps(_jsonable(row), allow_nan=False, separators=(",", ":"))


def read_rows(path: str | os.PathLike) -> tuple[list[dict], int]:
    """The rows of a jsonl file that parse, and the number of lines that did not.

    A missing file has no rows. Blank lines are ignored.
    """
    path = Path(path)
    if not path.exists():
        return [], 0
    rows: list[dict] = []
    bad = 0
    with path.open("rb") as f:
        for raw in f:
            if not raw.strip():
                continue
            try:
                row = json.loads(raw)
            except (json.JSONDecodeError, UnicodeDecodeError):
                bad += 1
                continue
            if not isinstance(row, dict) or "pilot" not in row:
                bad += 1
                continue
            rows.append(row)
    return rows, bad


def _fsync_dir(directory: Path) -> None:
    fd = os.open(directory, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


class EpisodeStore:
    """The episodes of one output directory.

    Parameters
    ----------
    directory : path
        Created if missing. The rows live in ``directory/episodes.jsonl``.
    retry_errors : bool
        Drop stored error rows on opening, so that their episodes run again.

    Attributes
    ----------
    rows : list of dict
        Every stored row, in file order (rows appended through :meth:`append` included).
    recovered_lines : int
        Lines dropped on opening because they did not parse (a truncated last line).
    """

    def __init__(self, directory: str | os.PathLike, *, retry_errors: bool = False) -> None:
        self.directory = Path(directory)
        self.path = self.directory / EPISODES_FILE
        try:
            self.directory.mkdir(parents=True, exist_ok=True)
            self._lock = (self.directory / ".episodes.lock").open("a")
        except OSError as e:
            raise ConfigError(f"out: cannot write results in {self.directory}: {e.strerror or e}") from None
        try:
            fcntl.flock(self._lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            self._lock.close()
            raise ConfigError(f"out: {self.directory} is in use by another benchmark run") from None
        rows, bad = read_rows(self.path)
        # Keep the first row of each key: the file may only gain rows, never change its mind.
        seen: set[str] = set()
        kept: list[dict] = []
        dropped_errors = 0
        for row in rows:
            k = row_key(row)
            if k in seen:
                continue
            if retry_errors and row.get("error"):
                dropped_errors += 1
                continue
            seen.add(k)
            kept.append(row)
        self.recovered_lines = bad
        self.retried_errors = dropped_errors
        if bad:
            warnings.warn(
                f"{self.path}: dropped {bad} unreadable line(s) (a run killed mid-write); rewriting it",
                RuntimeWarning,
                stacklevel=2,
            )
        if bad or len(kept) != len(rows) or self._needs_newline():
            self._rewrite(kept)
        self.rows = kept
        self._keys = seen
        self._file = self.path.open("a", encoding="utf-8")

    def _needs_newline(self) -> bool:
        if not self.path.exists() or self.path.stat().st_size == 0:
            return False
        with self.path.open("rb") as f:
            f.seek(-1, os.SEEK_END)
            return f.read(1) != b"\n"

    def _rewrite(self, rows: Iterable[dict]) -> None:
        tmp = self.path.with_name(self.path.name + ".tmp")
        with tmp.open("w", encoding="utf-8") as f:
            for row in rows:
                f.write(encode_row(row) + "\n")
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, self.path)
        _fsync_dir(self.directory)

    @property
    def keys(self) -> set[str]:
        """Keys of every stored episode."""
        return set(self._keys)

    def __contains__(self, key: str) -> bool:
        return key in self._keys

    def __len__(self) -> int:
        return len(self.rows)

    def append(self, row: dict) -> bool:
        """Write one row durably; False (and nothing written) if its key is already stored."""
        k = row_key(row)
        if k in self._keys:
            return False
        line = encode_row(row)
        self._file.write(line + "\n")
        self._file.flush()
        os.fsync(self._file.fileno())
        self._keys.add(k)
        self.rows.append(json.loads(line))  # as a reader of the file will see it
        return True

    def close(self) -> None:
        """Close the file and release the lock; harmless twice."""
        if not self._file.closed:
            self._file.close()
        if not self._lock.closed:
            fcntl.flock(self._lock, fcntl.LOCK_UN)
            self._lock.close()

    def __enter__(self) -> EpisodeStore:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
