"""How the report states a number measured more than once: a spread over seeds, or a share.

A scalar is never reported from one lucky seed: :func:`spread` keeps every seed's value with
their median and range (missing values, such as a stop that did not happen, counted apart), and
:func:`share` a count of successes with its Wilson 95 % interval.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np

from safeteleop_gym.bench.summary import wilson_interval


def _finite(x: Any) -> bool:
    return x is not None and not isinstance(x, bool) and math.isfinite(float(x))


def spread(values: Iterable[float | None], digits: int = 4) -> dict[str, Any]:
    """``{n, median, min, max, missing, values}`` of the finite values among ``values``.

    ``values`` keeps every entry in order (None where a seed had none), so a reader can see each
    seed; ``missing`` counts the None/non-finite ones; with no finite value the statistics are None.
    """
    raw = list(values)
    kept = [float(x) for x in raw if _finite(x)]
    out: dict[str, Any] = {
        "n": len(kept),
        "missing": len(raw) - len(kept),
        "values": [round(float(x), digits) if _finite(x) else None for x in raw],
    }
    if kept:
        out.update(
            median=round(float(np.median(kept)), digits),
            min=round(min(kept), digits),
            max=round(max(kept), digits),
        )
    else:
        out.update(median=None, min=None, max=None)
    return out


def share(flags: Sequence[bool]) -> dict[str, Any]:
    """``{k, n, share, low, high}``: how many of ``flags`` are true, with the Wilson 95 % interval."""
    n, k = len(flags), int(sum(bool(f) for f in flags))
    low, high = wilson_interval(k, n) if n else (0.0, 1.0)
    return {"k": k, "n": n, "share": k / n if n else None, "low": round(low, 4), "high": round(high, 4)}
