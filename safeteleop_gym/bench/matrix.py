"""The benchmark matrix: pilots x shields x worlds x fault profiles x seeds.

One cell of the matrix is a (pilot, shield, world, faults) combination; each cell is flown for
``episodes`` seeds. Every episode has a stable key (:attr:`EpisodeSpec.key`) built from what it
flies, so a rerun into the same output directory can tell which episodes are already done,
however the matrix was ordered or split between workers: the pilot (with its model's hash, for a
learned one), the shield, the world's *content* hash (of the concrete world the seed draws, see
:mod:`safeteleop_gym.bench.identity`), the fault profile and the seed.

A seed is an index into a split of world seeds (:mod:`safeteleop_gym.worlds.splits`): seed ``i``
of the ``test`` split flies world seed ``1 000 000 + i`` of a procedural world.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

from safeteleop_gym.action_scales import DEFAULT_DT
from safeteleop_gym.errors import ConfigError
from safeteleop_gym.worlds.splits import SPLITS


@dataclass(frozen=True)
class EpisodeSpec:
    """Everything needed to fly one episode, and nothing that varies from run to run.

    Attributes
    ----------
    pilot, shield, world, faults : str
        Names as given on the command line (``shield="none"`` and ``faults="none"`` mean no
        shield and no faults). ``world`` may also be a path to a world file.
    seed : int
        Seed of the environment reset, an index into ``split``; the pilot's seed is derived from
        it (:func:`safeteleop_gym.bench.episode.pilot_seed`).
    max_steps : int
        Episode time limit in control periods (truncation after ``max_steps`` steps).
    dt : float
        Control period, s; the episode's time limit is ``max_steps * dt`` seconds.
    split : str
        The world seeds a procedural world is drawn from (``"test"`` or ``"train"``).
    world_key : str or None
        Content hash of the concrete world the episode flies; None: identify it by its name.
    pilot_sha256 : str or None
        SHA-256 of a learned pilot's model file; None for a scripted pilot.
    pilot_kwargs, shield_kwargs : str
        The pilot's and the shield's parameters as canonical JSON (sorted keys, no spaces; ``""``:
        none), as ``safeteleop bench --pilot-kwargs/--shield-kwargs`` gives them.
    """

    pilot: str
    shield: str
    world: str
    faults: str
    seed: int
    max_steps: int
    dt: float = DEFAULT_DT
    split: str = "test"
    world_key: str | None = None
    pilot_sha256: str | None = None
    pilot_kwargs: str = ""
    shield_kwargs: str = ""

    def __post_init__(self) -> None:
        for name in ("pilot", "shield", "world", "faults"):
            value = getattr(self, name)
            if not isinstance(value, str) or not value or "|" in value:
                raise ConfigError(f"{name}: expected a non-empty name without '|', got {value!r}")
        if int(self.seed) != self.seed or self.seed < 0:
            raise ConfigError(f"seed: expected a non-negative integer, got {self.seed!r}")
        if int(self.max_steps) != self.max_steps or self.max_steps < 1:
            raise ConfigError(f"max_steps: expected a positive integer, got {self.max_steps!r}")
        if not self.dt > 0:
            raise ConfigError(f"dt: expected a positive control period in s, got {self.dt!r}")
        if self.split not in SPLITS:
            raise ConfigError(f"split: expected one of {', '.join(SPLITS)}, got {self.split!r}")
        for name in ("pilot_kwargs", "shield_kwargs"):
            text = getattr(self, name)
            if not isinstance(text, str) or "|" in text or (text and not text.startswith("{")):
                raise ConfigError(f"{name}: expected JSON text of an object without '|', got {text!r}")

    @property
    def cell(self) -> tuple[str, str, str, str]:
        """``(pilot, shield, world, faults)``: the cell this episode belongs to."""
        return (self.pilot, self.shield, self.world, self.faults)

    @property
    def key(self) -> str:
        """Stable identity of the episode: ``pilot|shield|world|faults|seed``.

        ``pilot`` is ``name@<first 12 hex of the model's SHA-256>`` for a learned pilot, ``world``
        the world's content hash when known (:attr:`world_key`); parameters follow their name as
        JSON (``fastslam{"margin":1.5}``).
        """
        return episode_key(
            pilot_id(self.pilot + self.pilot_kwargs, self.pilot_sha256),
            self.shield + self.shield_kwargs,
            self.world_key or self.world,
            self.faults,
            self.seed,
        )

    @property
    def max_time_s(self) -> float:
        """The episode time limit in simulated seconds."""
        return self.max_steps * self.dt

    def to_dict(self) -> dict:
        return asdict(self)


def episode_key(pilot: str, shield: str, world: str, faults: str, seed: int) -> str:
    """The key of an episode, as stored in every row of ``episodes.jsonl``."""
    return f"{pilot}|{shield}|{world}|{faults}|{int(seed)}"


def pilot_id(pilot: str, sha256: str | None) -> str:
    """The pilot part of an episode key: ``name@<12 hex of the model's SHA-256>`` for a learned pilot."""
    return f"{pilot}@{sha256[:12]}" if sha256 else pilot


def fields_key(row: Mapping[str, Any]) -> str:
    """The episode key a stored row's cell fields give (parameters as their JSON text, if any)."""
    return episode_key(
        pilot_id(row["pilot"] + (row.get("pilot_kwargs") or ""), row.get("pilot_sha256")),
        row["shield"] + (row.get("shield_kwargs") or ""),
        row.get("world_key") or row["world"],
        row.get("faults", "none"),
        row["seed"],
    )


def row_key(row: Mapping[str, Any]) -> str:
    """The episode key of a stored row (its ``key`` field, or rebuilt by :func:`fields_key`)."""
    return str(row["key"]) if "key" in row else fields_key(row)


def _unique(values: Iterable[str], field: str) -> tuple[str, ...]:
    out: list[str] = []
    for v in values:
        v = v.strip()
        if not v:
            raise ConfigError(f"{field}: empty name in the list")
        if v not in out:
            out.append(v)
    if not out:
        raise ConfigError(f"{field}: at least one name is needed")
    return tuple(out)


def build_matrix(
    pilots: Sequence[str],
    shields: Sequence[str],
    worlds: Sequence[str],
    faults: Sequence[str] = ("none",),
    episodes: int = 10,
    *,
    max_steps: int,
    dt: float = DEFAULT_DT,
    seed_offset: int = 0,
    split: str = "test",
    world_key: Callable[[str, int], str | None] | None = None,
    pilot_sha256: Callable[[str], str | None] | None = None,
    pilot_kwargs: Mapping[str, str] | None = None,
    shield_kwargs: Mapping[str, str] | None = None,
) -> list[EpisodeSpec]:
    """Every episode of a matrix, grouped by environment configuration.

    Episodes are ordered world, faults, shield, pilot, seed, so consecutive episodes share an
    environment configuration (a worker can reuse its environment) and an interrupted run leaves
    whole cells done rather than every cell half done.

    Parameters
    ----------
    pilots, shields, worlds, faults : sequences of str
        The axes; duplicates are dropped, order kept.
    episodes : int
        Seeds per cell: ``seed_offset, ..., seed_offset + episodes - 1``.
    max_steps : int
        Episode time limit in control periods.
    dt : float
        Control period, s.
    seed_offset : int
        First seed.
    split : str
        The world seeds the seeds index (``"test"`` or ``"train"``).
    world_key : callable, optional
        ``world_key(world, seed)``: the content hash of the world an episode flies
        (:func:`safeteleop_gym.bench.identity.world_key`); without it episodes are keyed by name.
    pilot_sha256 : callable, optional
        ``pilot_sha256(pilot)``: its model's hash (:func:`safeteleop_gym.bench.identity.pilot_sha256`).
    pilot_kwargs, shield_kwargs : mappings, optional
        Name -> parameters as canonical JSON (:attr:`EpisodeSpec.pilot_kwargs`); a name not in
        the mapping has none.
    """
    if int(episodes) != episodes or episodes < 1:
        raise ConfigError(f"episodes: expected a positive integer, got {episodes!r}")
    if int(seed_offset) != seed_offset or seed_offset < 0:
        raise ConfigError(f"seed_offset: expected a non-negative integer, got {seed_offset!r}")
    axes = (
        _unique(worlds, "worlds"),
        _unique(faults, "faults"),
        _unique(shields, "shields"),
        _unique(pilots, "pilots"),
    )
    seeds = range(int(seed_offset), int(seed_offset) + int(episodes))
    worlds_keys = {(w, seed): world_key(w, seed) if world_key else None for w in axes[0] for seed in seeds}
    hashes = {p: pilot_sha256(p) if pilot_sha256 else None for p in axes[3]}
    return [
        EpisodeSpec(
            pilot=p,
            shield=s,
            world=w,
            faults=f,
            seed=seed,
            max_steps=int(max_steps),
            dt=float(dt),
            split=split,
            world_key=worlds_keys[w, seed],
            pilot_sha256=hashes[p],
            pilot_kwargs=(pilot_kwargs or {}).get(p, ""),
            shield_kwargs=(shield_kwargs or {}).get(s, ""),
        )
        for w, f, s, p in itertools.product(*axes)
        for seed in seeds
    ]
