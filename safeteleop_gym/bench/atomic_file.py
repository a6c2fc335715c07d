"""Output files written whole or not at all: a temporary file beside the target, then a rename.

A full disk or a kill while a summary or a plot is written leaves the previous version of the file
(or none) and no temporary behind, never half a file.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path


def replace_atomically(path: str | os.PathLike, write: Callable[[Path], object]) -> Path:
    """Call ``write(tmp)`` to write a temporary file, fsync it and rename it onto ``path``.

    The temporary keeps ``path``'s suffix (``.summary.tmp.png``), so writers that infer the format
    from the name (``Figure.savefig``) write the right one.
    """
    path = Path(path)
    tmp = path.with_name(f".{path.stem}.tmp{path.suffix}")
    try:
        write(tmp)
        fd = os.open(tmp, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)  # only left behind by a failed write
    return path
