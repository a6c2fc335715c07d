"""The world families: one procedural generator each, its presets, and its Gymnasium id.

=============== ====================================== ====================================
family          presets (the first is the family mix)  Gymnasium id
=============== ====================================== ====================================
``forest``      ``forest``, ``forest-thin``            ``SafeTeleop/Forest-v0``
``walls``       ``walls``, ``doorway``, ``window``     ``SafeTeleop/Walls-v0``
``corridors``   ``corridors``, ``corridor-l``,         ``SafeTeleop/Corridors-v0``
                ``corridor-t``, ``corridor-zigzag``
``overhangs``   ``overhangs``, ``beams``, ``shelves``, ``SafeTeleop/Overhangs-v0``
                ``low-ceilings``
``clutter``     ``clutter``                            ``SafeTeleop/Clutter-v0``
=============== ====================================== ====================================

A family's presets are the registered worlds of its generator (each generator's module registers
its own). ``gym.make("SafeTeleop/Forest-v0")`` is ``SafeTeleop/Quadrotor-v0`` with ``world="forest"`` and
``split="test"``: every ``reset(seed=i)`` flies test world ``i`` of the family (a new forest,
start and goal included; :mod:`safeteleop_gym.worlds.splits`). Pass ``split="train"`` to train
or tune, and any other argument of ``Quadrotor-v0`` (``shield=``, ``world=`` a variant preset or
a file of the same generator, ...). The headline benchmark flies every family's mix.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Family:
    """A world family: a procedural generator, its presets and its Gymnasium id.

    Attributes
    ----------
    name : str
        The family, its generator (``procedural.generator``) and its own preset (the mix of its
        variants).
    env_id : str
        Its Gymnasium id.
    summary : str
        One line for listings.
    """

    name: str
    env_id: str
    summary: str

    @property
    def preset(self) -> str:
        """The family's own preset (the mix of its variants)."""
        return self.name

    @property
    def presets(self) -> tuple[str, ...]:
        """Every registered preset of the family's generator, its own first."""
        return (self.name, *(w for w in _generator_presets().get(self.name, ()) if w != self.name))


FAMILIES: dict[str, Family] = {
    f.name: f
    for f in (
        Family("forest", "SafeTeleop/Forest-v0", "thin pillars at a minimum gap"),
        Family("walls", "SafeTeleop/Walls-v0", "walls with doors and windows"),
        Family("corridors", "SafeTeleop/Corridors-v0", "walled corridors with turns: L, T, zigzag"),
        Family("overhangs", "SafeTeleop/Overhangs-v0", "beams, shelves and low ceilings overhead"),
        Family("clutter", "SafeTeleop/Clutter-v0", "boxes and pillars standing on the floor"),
    )
}


def _generator_presets() -> dict[str, tuple[str, ...]]:
    """Generator name -> the registered presets that use it, in registration order."""
    from safeteleop_gym.worlds.registry import WORLDS

    out: dict[str, list[str]] = {}
    for name in WORLDS.names():
        generator = (WORLDS.spec(name).get("procedural") or {}).get("generator")
        if generator is not None:
            out.setdefault(generator, []).append(name)
    return {g: tuple(names) for g, names in out.items()}


def family_of(world_name: str) -> str | None:
    """The family a preset belongs to, or None (a fixed preset, a file)."""
    from safeteleop_gym.worlds.registry import WORLDS

    if not isinstance(world_name, str) or world_name not in WORLDS:
        return None
    generator = (WORLDS.spec(world_name).get("procedural") or {}).get("generator")
    return generator if generator in FAMILIES else None
