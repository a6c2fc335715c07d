"""Ratios paired by round: each figure over its reference measured in the same round.

The perf commands interleave what they compare (the bare env, each shield, gym-pybullet-drones)
and repeat the interleaving in rounds, so a machine whose speed drifts between rounds (other jobs,
a host that throttles the VM) moves both sides of a ratio alike; the median and range are over
rounds.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np


def paired_ratios(
    rounds: Sequence[Mapping[str, float]], reference: str, *, inverse: bool = False
) -> dict[str, dict[str, float]]:
    """Per name of ``rounds[0]`` other than ``reference``: ``r[name] / r[reference]`` in each round
    (``r[reference] / r[name]`` with ``inverse``: a step's time over the reference's, from rates),
    as ``{"rounds", "median", "min", "max"}``.

    Raises
    ------
    ValueError
        When ``rounds`` is empty or a round lacks the reference.
    """
    if not rounds or any(reference not in r for r in rounds):
        raise ValueError(f"rounds: every round needs the {reference} figure")
    out = {}
    for name in rounds[0]:
        if name == reference:
            continue
        ratios = [r[reference] / r[name] if inverse else r[name] / r[reference] for r in rounds]
        out[name] = {
            "rounds": len(ratios),
            "median": float(np.median(ratios)),
            "min": float(min(ratios)),
            "max": float(max(ratios)),
        }
    return out
