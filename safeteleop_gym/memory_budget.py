"""How much memory one allocation driven by user input may take, checked before allocating.

Maps, grids and particle sets grow with their arguments (cells ~ volume / resolution^3, tile
tables ~ particles x cells). Each is estimated from its arguments first and refused with a
:class:`~safeteleop_gym.errors.ConfigError` naming the argument when it would exceed
:func:`budget_bytes` (a quarter of this machine's physical memory), so an argument that cannot fit
is one clear line, not a ``MemoryError`` from inside numpy or the OOM killer.
"""

from __future__ import annotations

import functools
import os

from safeteleop_gym.errors import ConfigError

MEMORY_FRACTION = 0.25
"""Share of physical memory one allocation may take (several envs and workers share a machine)."""
_FALLBACK_BYTES = 8 << 30


@functools.cache
def physical_memory() -> int:
    """This machine's physical memory, bytes (8 GiB where the system does not say)."""
    try:
        return int(os.sysconf("SC_PAGE_SIZE")) * int(os.sysconf("SC_PHYS_PAGES"))
    except (AttributeError, OSError, ValueError):
        return _FALLBACK_BYTES


def budget_bytes() -> int:
    """The most one allocation may take: :data:`MEMORY_FRACTION` of :func:`physical_memory`."""
    return int(MEMORY_FRACTION * physical_memory())


def size(nbytes: float) -> str:
    """``nbytes`` in readable units (``1.5 GiB``)."""
    for unit, scale in (("TiB", 2**40), ("GiB", 2**30), ("MiB", 2**20), ("KiB", 2**10)):
        if nbytes >= scale:
            return f"{nbytes / scale:.3g} {unit}"
    return f"{nbytes:.0f} B"


def check(path: str, nbytes: float, what: str, hint: str) -> None:
    """Refuse an allocation of ``nbytes`` for ``what`` beyond :func:`budget_bytes`.

    The message reads ``{path}: {what} needs {size}, more than the {budget} one allocation may
    take here (a quarter of {memory}); {hint}``.
    """
    limit = budget_bytes()
    if not nbytes <= limit:
        raise ConfigError(
            f"{path}: {what} needs {size(nbytes)}, more than the {size(limit)} one allocation may take "
            f"here ({MEMORY_FRACTION:.0%} of {size(physical_memory())}); {hint}"
        )
