"""The two ranges of world seeds: *train* and *test*. This module is the one place that defines them.

A procedural world (:mod:`safeteleop_gym.worlds.procedural`) is a function of its settings and a
world seed. The seeds are split so that what a result is measured on was never looked at while
building what is measured:

========= ======================== ===============================================================
split     world seeds              for
========= ======================== ===============================================================
``train`` 0 ... 999 999            tuning shields, training learned pilots, choosing checkpoints
``test``  1 000 000 ... 1 999 999  the headline benchmark and every number the docs report
========= ======================== ===============================================================

A learned pilot is trained on :data:`FIT` (train seeds 0 ... 899 999) and its checkpoint chosen on
:data:`SELECTION` (train seeds 900 000 ... 999 999), held out of its training: the checkpoint is
chosen on worlds it never flew, and the test split stays unseen until the benchmark
(``safeteleop train``, :mod:`agents.training.train`).

An environment given ``split=`` (the family ids ``SafeTeleop/Forest-v0`` ... default to
``"test"``) flies world ``split.world_seed(i)`` after ``reset(seed=i)``: the reset seed is an
index into the split (taken modulo its size), so ``reset(seed=0)``, ``reset(seed=1)``, ... are
different worlds of the same split, and ``reset()`` without a seed draws an index from the
environment's random stream. ``safeteleop bench`` flies the test split unless told otherwise.
"""

from __future__ import annotations

from dataclasses import dataclass

from safeteleop_gym.errors import ConfigError


@dataclass(frozen=True)
class SeedSplit:
    """A contiguous range of world seeds: ``first, ..., first + size - 1``.

    Attributes
    ----------
    name : str
        ``"train"`` or ``"test"``.
    first : int
        The first world seed of the range.
    size : int
        How many world seeds the range holds.
    purpose : str
        What the range is for (one line, for listings).
    """

    name: str
    first: int
    size: int
    purpose: str

    @property
    def last(self) -> int:
        """The last world seed of the range."""
        return self.first + self.size - 1

    def world_seed(self, index: int) -> int:
        """The world seed of episode index ``index`` (a reset seed): ``first + index % size``."""
        if isinstance(index, bool) or not isinstance(index, int) or index < 0:
            raise ConfigError(f"seed: must be a non-negative integer, got {index!r}")
        return self.first + index % self.size

    def __contains__(self, world_seed: object) -> bool:
        return isinstance(world_seed, int) and self.first <= world_seed <= self.last

    def overlaps(self, other: SeedSplit) -> bool:
        """Whether the two ranges share a world seed."""
        return self.first <= other.last and other.first <= self.last

    def within(self, other: SeedSplit) -> bool:
        """Whether every world seed of this range lies in ``other``."""
        return other.first <= self.first and self.last <= other.last


TRAIN = SeedSplit("train", 0, 1_000_000, "tuning, learned pilots, checkpoint selection")
TEST = SeedSplit("test", 1_000_000, 1_000_000, "the headline and every reported number")
SPLITS: dict[str, SeedSplit] = {s.name: s for s in (TRAIN, TEST)}
FIT = SeedSplit("fit", 0, 900_000, "training learned pilots: the train split less SELECTION")
SELECTION = SeedSplit(
    "selection", 900_000, 100_000, "choosing learned pilots' checkpoints: held out of training"
)


def resolve_split(split: str | SeedSplit | None) -> SeedSplit | None:
    """``None``, a :class:`SeedSplit`, or the split named ``split`` (``"train"``, ``"test"``)."""
    if split is None or isinstance(split, SeedSplit):
        return split
    if isinstance(split, str) and split in SPLITS:
        return SPLITS[split]
    raise ConfigError(f"split: expected one of {', '.join(SPLITS)} or None, got {split!r}")
