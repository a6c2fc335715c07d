"""The vocabulary of ``info["shield"]``: its contract keys and the threat levels of the paper's Fig. 5.

Every shield reports one of these levels per step, the environment's users (the benchmark,
training, the flight log) count them, and the decision block computes them; all read them here.
"""

from __future__ import annotations

from enum import IntEnum

CONTRACT_KEYS: tuple[str, ...] = (
    "level",
    "overridden",
    "ttc",
    "distance",
    "cell",
    "pilot_action",
    "applied_action",
    "active_perception",
)
"""The keys of ``info["shield"]`` that every shield reports (more may follow them)."""


class ThreatLevel(IntEnum):
    """The four levels of Fig. 5, ordered by severity."""

    NONE = 0
    SLOW = 1
    STOP = 2
    EVASIVE = 3

    @property
    def label(self) -> str:
        """The name used in ``info["shield"]["level"]`` (``"none"``, ``"slow"``, ...)."""
        return self.name.lower()


THREAT_LEVELS: tuple[str, ...] = tuple(level.label for level in ThreatLevel)
"""``("none", "slow", "stop", "evasive")``: the ``info["shield"]["level"]`` values, by severity."""
