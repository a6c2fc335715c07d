"""``episodes.jsonl``: the append-only record of a benchmark, one JSON object per finished episode.

Durability: every row is written as one line, flushed and ``fsync``-ed before the next episode is
counted, so a run killed at any instant (SIGKILL, power loss) loses at most the episode being
written. A write that fails (a full disk) is undone — the file is cut back to its last complete
line — and is one :class:`~safeteleop_gym.errors.ConfigError` naming the file; a rerun resumes.

Trust: every row carries a checksum and is checked against the row schema when read
(:mod:`.row_schema`). Opening the store sets aside every line that fails (a last line cut short
by a kill, a flipped bit, a hand edit) in ``episodes.rejected.jsonl`` with its line number and
reason, warns naming them, and rewrites the file without them (write a temporary file, fsync,
rename), so their episodes run again: a rerun into the same directory completes every episode
exactly once, and no row counts unless it is exactly what was written. :func:`trusted_rows`
(what the summary reads) refuses a file with any such line.

Only one process writes a store at a time: :class:`EpisodeStore` holds an exclusive lock on
``.episodes.lock`` beside the file while open.
"""

from __future__ import annotations

import fcntl
import json
import os
import warnings
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from safeteleop_gym.bench.matrix import row_key
from safeteleop_gym.bench.row_schema import check_row, plain, with_checksum
from safeteleop_gym.documents import open_regular
from safeteleop_gym.errors import ConfigError

EPISODES_FILE = "episodes.jsonl"
REJECTED_FILE = "episodes.rejected.jsonl"
"""Where opening a store sets aside the lines that fail their checks (with line numbers and reasons)."""
MAX_ROW_BYTES = 1 << 20
"""Longest row read (a row is about 1 kB; an error row's traceback a few)."""


def encode_row(row: dict) -> str:
    """One line of strict JSON (no NaN/Infinity tokens), without the newline."""
    return json.dumps(plain(row), allow_nan=False, separators=(",", ":"))


@dataclass(frozen=True)
class BadLine:
    """A line of ``episodes.jsonl`` that cannot be trusted: its number (from 1), why, its text."""

    line: int
    reason: str
    text: str

    def __str__(self) -> str:
        return f"line {self.line}: {self.reason}"


def scan_rows(path: str | os.PathLike) -> tuple[list[dict], list[BadLine]]:
    """The rows of a jsonl file that pass their checks, and the lines that do not.

    A missing file has no rows; blank lines are ignored.
    """
    path = Path(path)
    if not path.exists():
        return [], []
    rows: list[dict] = []
    bad: list[BadLine] = []
    with open_regular(path, "out", "results file") as f:
        for number, raw in enumerate(iter(lambda: f.readline(MAX_ROW_BYTES + 1), b""), start=1):
            if not raw.strip():
                continue
            text = raw.decode("utf-8", errors="replace").rstrip("\n")
            try:
                if len(raw) > MAX_ROW_BYTES:
                    raise ValueError(f"longer than {MAX_ROW_BYTES} bytes")
                if not raw.endswith(b"\n"):
                    raise ValueError("cut short (a write interrupted)")
                try:
                    row = json.loads(raw.decode("utf-8"))
                except RecursionError:
                    raise ValueError("nested too deeply") from None
                except ValueError as e:  # JSONDecodeError, UnicodeDecodeError, a huge integer
                    raise ValueError(f"not JSON ({e})") from None
                check_row(row)
            except ValueError as e:
                bad.append(BadLine(number, str(e), text[:10_000]))
                continue
            rows.append(row)
    return rows, bad


def read_rows(path: str | os.PathLike) -> tuple[list[dict], int]:
    """The rows of a jsonl file that pass their checks, and the number of lines that do not."""
    rows, bad = scan_rows(path)
    return rows, len(bad)


def trusted_rows(path: str | os.PathLike) -> list[dict]:
    """Every row of ``path``, or a ConfigError naming each line that fails its checks."""
    rows, bad = scan_rows(path)
    if bad:
        raise ConfigError(
            f"summary: {path} cannot be trusted: {describe(bad)}. Nothing is summarised; run the "
            "benchmark again into the same --out to set those lines aside and fly their episodes again"
        )
    return rows


def describe(bad: list[BadLine], most: int = 5) -> str:
    """``line 4: reason; line 9: reason (and 3 more)``."""
    text = "; ".join(map(str, bad[:most]))
    return text + (f" (and {len(bad) - most} more)" if len(bad) > most else "")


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
    rejected : list of BadLine
        Lines set aside on opening because they failed their checks (a truncated last line, a
        changed byte); ``recovered_lines`` is their number.
    """

    def __init__(self, directory: str | os.PathLike, *, retry_errors: bool = False) -> None:
        self.directory = Path(directory)
        self.path = self.directory / EPISODES_FILE
        self._fd = -1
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
        try:
            rows, bad = scan_rows(self.path)
        except BaseException:
            self._unlock()
            raise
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
        self.rejected = bad
        """The lines set aside on opening (:class:`BadLine`), now in ``episodes.rejected.jsonl``."""
        self.recovered_lines = len(bad)
        self.retried_errors = dropped_errors
        try:
            if bad:
                self._set_aside(bad)
            if bad or len(kept) != len(rows) or self._needs_newline():
                self._rewrite(kept)
            self._fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT | os.O_CLOEXEC, 0o644)
        except OSError as e:
            self._unlock()
            raise ConfigError(f"out: cannot write {self.path}: {e.strerror or e}") from None
        if bad:
            warnings.warn(
                f"{self.path}: set aside {len(bad)} unreadable or untrusted line(s) in {REJECTED_FILE} "
                f"({describe(bad)}); their episodes run again",
                RuntimeWarning,
                stacklevel=2,
            )
        self.rows = kept
        self._keys = seen

    def _unlock(self) -> None:
        if not self._lock.closed:
            fcntl.flock(self._lock, fcntl.LOCK_UN)
            self._lock.close()

    def _set_aside(self, bad: list[BadLine]) -> None:
        with (self.directory / REJECTED_FILE).open("a", encoding="utf-8") as f:
            for b in bad:
                f.write(
                    json.dumps({"file": EPISODES_FILE, "line": b.line, "reason": b.reason, "text": b.text})
                )
                f.write("\n")
            f.flush()
            os.fsync(f.fileno())

    def _needs_newline(self) -> bool:
        if not self.path.exists() or self.path.stat().st_size == 0:
            return False
        with self.path.open("rb") as f:
            f.seek(-1, os.SEEK_END)
            return f.read(1) != b"\n"

    def _rewrite(self, rows: Iterable[dict]) -> None:
        tmp = self.path.with_name(self.path.name + ".tmp")
        try:
            with tmp.open("w", encoding="utf-8") as f:
                for row in rows:
                    f.write(encode_row(row) + "\n")
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, self.path)
        finally:
            tmp.unlink(missing_ok=True)  # only left behind by a failed write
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
        """Write one row durably, with its checksum; False (and nothing written) if its key is stored.

        Raises
        ------
        ConfigError
            If the row fails its checks (an episode function's bug), or the write fails (a full
            disk: the file is cut back to the rows before, so nothing is half-written).
        """
        row = with_checksum(plain(row))
        try:
            check_row(row)
        except ValueError as e:
            raise ConfigError(f"row: {e}") from None
        k = row_key(row)
        if k in self._keys:
            return False
        data = (json.dumps(row, allow_nan=False, separators=(",", ":")) + "\n").encode("utf-8")
        end = os.fstat(self._fd).st_size
        try:
            view = memoryview(data)
            while view:
                view = view[os.write(self._fd, view) :]
            os.fsync(self._fd)
        except OSError as e:
            try:
                os.ftruncate(self._fd, end)  # no half row on disk
            except OSError:
                pass
            raise ConfigError(
                f"out: cannot write {self.path}: {e.strerror or e}; the {len(self.rows)} episodes "
                "written before are kept, run the same command again to resume"
            ) from None
        self._keys.add(k)
        self.rows.append(json.loads(data))  # as a reader of the file will see it
        return True

    def close(self) -> None:
        """Close the file and release the lock; harmless twice."""
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1
        self._unlock()

    def __enter__(self) -> EpisodeStore:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
