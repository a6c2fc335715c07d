"""What a row of ``episodes.jsonl`` must be: its fields, their types and ranges, and its checksum.

A row is trusted only if it passes :func:`check_row`:

* the cell fields ``key``, ``pilot``, ``shield``, ``world``, ``faults`` (strings) and ``seed`` (an
  integer >= 0) are present, and ``key`` is the one those fields (with ``pilot_kwargs`` and
  ``shield_kwargs``) give (:func:`~.matrix.fields_key`), so a row cannot count for another episode;
* every other known field present has its type and range (``collision`` a boolean,
  ``intervention_rate`` in [0, 1], ``steps`` an integer >= 0, ...); metrics are null only in
  an error row (``error`` a string);
* ``checksum`` is ``sha256:`` and the first 16 hex digits of the SHA-256 of the row's other
  fields as canonical JSON (sorted keys, no spaces), so any changed byte of a value is caught.

The store (:mod:`.store`) adds the checksum when it appends a row and checks every row when it
opens a file; the runners check each row an episode function returns (:mod:`.runner`).
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Mapping
from typing import Any

from safeteleop_gym.bench.matrix import fields_key
from safeteleop_gym.shield_info import THREAT_LEVELS
from safeteleop_gym.validation import show

CHECKSUM = "checksum"
"""The field holding a row's checksum."""
_CELL = ("pilot", "shield", "world", "faults")
_FRACTIONS = ("intervention_rate", *(f"frac_{lv}" for lv in THREAT_LEVELS))
_NON_NEGATIVE = (
    "sim_time_s",
    "mean_speed_mps",
    "collisions_per_min",
    "time_to_goal_s",
    "mean_command_deviation",
    "max_time_s",
    "dt",
    "wall_time_s",
    "cpu_time_s",
)
_FLAGS = ("collision", "success")
_COUNTS = ("steps",)
_OPTIONAL_INTS = ("pilot_seed", "world_seed")
_OPTIONAL_TEXT = (
    "split", "family", "world_key", "pilot_sha256", "pilot_kwargs", "shield_kwargs", "outcome",
    "code_version", "traceback",
)  # fmt: skip


def plain(value: Any) -> Any:
    """Plain JSON values: numpy scalars and arrays unwrapped, non-finite floats as null."""
    if isinstance(value, Mapping):
        return {str(k): plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [plain(v) for v in value]
    if hasattr(value, "tolist"):  # numpy scalar or array
        return plain(value.tolist())
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def checksum(row: Mapping[str, Any]) -> str:
    """The checksum of ``row``'s fields other than :data:`CHECKSUM` (see the module docstring)."""
    body = {k: v for k, v in row.items() if k != CHECKSUM}
    text = json.dumps(body, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return "sha256:" + hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]


def with_checksum(row: Mapping[str, Any]) -> dict[str, Any]:
    """``row`` (plain JSON values) with its checksum as the last field."""
    body = {k: v for k, v in row.items() if k != CHECKSUM}
    body[CHECKSUM] = checksum(body)
    return body


def check_row(row: Any, *, need_checksum: bool = True) -> None:
    """Raise ``ValueError`` naming the first field of ``row`` that is wrong (see the module docstring)."""
    if not isinstance(row, Mapping):
        raise ValueError(f"a row must be a JSON object, got {show(row)}")
    for name in ("key", *_CELL):
        if not isinstance(row.get(name), str) or not row[name]:
            raise ValueError(f"{name}: must be a non-empty string, got {show(row.get(name, '<missing>'))}")
    seed = row.get("seed")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"seed: must be an integer >= 0, got {show(seed)}")
    for name in _OPTIONAL_TEXT:
        if row.get(name) is not None and not isinstance(row[name], str):
            raise ValueError(f"{name}: must be a string or null, got {show(row[name])}")
    for name in _OPTIONAL_INTS:
        value = row.get(name)
        if value is not None and (isinstance(value, bool) or not isinstance(value, int)):
            raise ValueError(f"{name}: must be an integer or null, got {show(value)}")
    expected = fields_key(row)
    if row["key"] != expected:
        raise ValueError(f"key: {show(row['key'])} is not the key of its fields ({show(expected)})")
    error = row.get("error")
    if error is not None and not isinstance(error, str):
        raise ValueError(f"error: must be a string or null, got {show(error)}")
    failed = error is not None
    for name in _FLAGS:
        if name in row and not (isinstance(row[name], bool) or (failed and row[name] is None)):
            raise ValueError(f"{name}: must be true or false, got {show(row[name])}")
    for name in _COUNTS:
        _number(row, name, failed, lo=0.0, integer=True)
    for name in _FRACTIONS:
        _number(row, name, failed, lo=0.0, hi=1.0)
    for name in _NON_NEGATIVE:
        _number(row, name, failed, lo=0.0, nullable=True)
    _number(row, "min_clearance_m", failed, lo=-math.inf, nullable=True)  # null: nothing in range
    if need_checksum:
        given = row.get(CHECKSUM)
        if not isinstance(given, str):
            raise ValueError(f"{CHECKSUM}: missing (a row the store did not write)")
        if given != checksum(row):
            raise ValueError(f"{CHECKSUM}: {given} does not match the row's fields (changed since written)")


def _number(
    row: Mapping[str, Any],
    name: str,
    failed: bool,
    *,
    lo: float,
    hi: float = math.inf,
    integer: bool = False,
    nullable: bool = False,
) -> None:
    if name not in row:
        return
    value = row[name]
    if value is None and (failed or nullable):
        return
    ok = not isinstance(value, bool) and isinstance(value, int if integer else int | float)
    if not ok or not lo <= value <= hi:
        what = "an integer" if integer else "a number"
        bounds = f" in [{lo:g}, {hi:g}]" if math.isfinite(hi) else f" >= {lo:g}" if math.isfinite(lo) else ""
        raise ValueError(f"{name}: must be {what}{bounds}, got {show(value)}")
