"""The world families: seeded, validated, reachable, varied within their documented ranges."""

from __future__ import annotations

import itertools

import gymnasium as gym
import numpy as np
import pytest

import safeteleop_gym  # noqa: F401  (registers the ids)
from safeteleop_gym.errors import ConfigError, WorldGenerationError
from safeteleop_gym.worlds import World, load_world
from safeteleop_gym.worlds import footprints as fp
from safeteleop_gym.worlds.families import FAMILIES, family_of
from safeteleop_gym.worlds.reachability import reachable
from safeteleop_gym.worlds.registry import GENERATORS, world_spec
from safeteleop_gym.worlds.splits import SPLITS, TEST, TRAIN, resolve_split

FAMILY_PRESETS = [p for f in FAMILIES.values() for p in f.presets]
HULL = 0.38  # QuadrotorParams.hull_radius
SEEDS = (0, 1, TEST.first, TEST.first + 1)


def _edited(name: str, **settings) -> dict:
    spec = world_spec(name)  # a fresh copy
    spec["procedural"].update(settings)
    return spec


def _no_floor(w: World) -> World:
    """The same obstacles with the floor far below (distances to obstacles only)."""
    return World(w.name, w.bounds_min - [0, 0, 100], w.bounds_max, w.boxes, w.cylinders)


# --- every family preset -------------------------------------------------------------------------


def test_every_family_has_a_generator_presets_and_an_id() -> None:
    assert set(FAMILIES) == {"forest", "walls", "corridors", "overhangs", "clutter"}
    assert set(FAMILIES) <= set(GENERATORS.names())
    for fam in FAMILIES.values():
        assert fam.preset == fam.name
        for p in fam.presets:
            assert load_world(p).procedural["generator"] == fam.name
            assert family_of(p) == fam.name
        assert fam.env_id in gym.registry
    assert family_of("room") is None


@pytest.mark.parametrize("name", FAMILY_PRESETS)
def test_seeded_valid_and_varied(name: str) -> None:
    template = load_world(name)
    worlds = [template.realize(s) for s in range(12)]
    assert template.realize(5).key == worlds[5].key  # same seed, same world
    assert len({w.key for w in worlds}) == len(worlds)  # a new world per seed
    for w in worlds:
        assert not w.is_procedural and w.name == name
        # A realised world is a valid world file: start and goal in the bounds, above the floor,
        # outside every obstacle.
        assert load_world(w.to_dict()).key == w.key
        assert w.goal is not None
        # Sane counts: at most three PyBullet bodies of 16 shapes.
        assert 0 < len(w.boxes) + len(w.cylinders) <= 48
    if name not in ("clutter", "corridors", "corridor-l", "corridor-t", "corridor-zigzag"):
        starts = {tuple(w.start.position) for w in worlds}
        goals = {tuple(w.goal.position) for w in worlds}
        assert len(starts) == len(goals) == len(worlds)  # start and goal are drawn too


@pytest.mark.parametrize("name", FAMILY_PRESETS)
def test_goal_reachable_by_the_hull(name: str) -> None:
    template = load_world(name)
    for s in SEEDS:
        w = template.realize(s)
        assert reachable(w, HULL + 0.02, resolution=0.1), f"{name} seed {s}"


def test_reachability_check_can_fail() -> None:
    narrow = load_world(_edited("doorway", door={"width": [0.6, 0.6]}))
    assert reachable(narrow.realize(0), 0.25) and not reachable(narrow.realize(0), HULL)
    low = load_world(_edited("low-ceilings", ceiling={"underside": [0.5, 0.5]}))  # 0.5 m from the floor
    assert not reachable(low.realize(0), HULL)


# --- what each generator draws, within its documented ranges ------------------------------------


def test_forest_pillars_radius_gap_and_count() -> None:
    t = load_world("forest")
    cfg = t.procedural
    for s in range(20):
        w = t.realize(s)
        r = np.array([c.radius for c in w.cylinders])
        assert cfg["count"][0] <= len(r) <= cfg["count"][1]
        assert np.all((r >= cfg["radius"][0]) & (r <= cfg["radius"][1]))
        disks = [fp.cylinder_footprint(c)[0] for c in w.cylinders]
        gaps = [fp.footprint_distance(a, b) for a, b in itertools.combinations(disks, 2)]
        assert min(gaps) >= cfg["gap"][0] - 1e-9
        d = _no_floor(w).distance(np.stack([w.start.position, w.goal.position]))
        assert np.all(d > cfg["clear_radius"])
    thin = load_world("forest-thin").realize(0)
    assert max(c.radius for c in thin.cylinders) <= 0.12


def test_walls_block_everything_but_their_openings() -> None:
    t = load_world("walls")
    top = t.bounds_max[2]
    for s in range(10):
        w = t.realize(s)
        assert all(
            b.center[2] + b.half_extents[2] == pytest.approx(top) for b in w.boxes if b.half_extents[2] > 0.6
        )
        assert w.start.position[0] < min(b.center[0] for b in w.boxes) < w.goal.position[0]
    one_door = load_world("doorway")
    for s in range(10):
        w = one_door.realize(s)
        assert len(w.boxes) == 3  # two pieces and the lintel
        pieces = sorted(
            (b for b in w.boxes if b.center[2] - b.half_extents[2] == 0.0), key=lambda b: b.center[1]
        )
        gap = fp.footprint_distance(fp.box_footprint(pieces[0])[0], fp.box_footprint(pieces[1])[0])
        assert 1.0 - 1e-6 <= gap <= 1.4 + 1e-6
    window = load_world("window").realize(0)
    assert len(window.boxes) == 4  # two pieces, the sill and the head


def test_corridors_shapes_width_and_ceiling() -> None:
    for name, n_boxes in (("corridor-l", (6, 7)), ("corridor-t", (8, 9)), ("corridor-zigzag", (8, 15))):
        t = load_world(name)
        for s in range(10):
            w = t.realize(s)
            walls = [b for b in w.boxes if b.half_extents[2] > 1.0 or b.center[2] - b.half_extents[2] == 0]
            assert n_boxes[0] <= len(w.boxes) <= n_boxes[1], (name, s, len(w.boxes))
            # Start and goal on the centre line: at least half the narrowest width from every wall.
            d = World("w", w.bounds_min - [0, 0, 100], w.bounds_max, tuple(walls)).distance(
                np.stack([w.start.position, w.goal.position])
            )
            assert np.all(d >= 0.8 - 1e-6), (name, s, d)
    ceilings = [
        any(b.center[2] - b.half_extents[2] > 0 for b in load_world("corridors").realize(s).boxes)
        for s in range(20)
    ]
    assert 3 <= sum(ceilings) <= 17  # about half the corridors have a ceiling


def test_overhangs_items_within_ranges() -> None:
    t = load_world("beams")
    cfg = t.procedural
    undersides = []
    for s in range(20):
        w = t.realize(s)
        beams = w.boxes[2:]  # after the two side walls
        assert cfg["items"][0] <= len(beams) <= cfg["items"][1]
        undersides += [b.center[2] - b.half_extents[2] for b in beams]
        xs = sorted((b.center[0] - b.half_extents[0], b.center[0] + b.half_extents[0]) for b in beams)
        assert all(b[0] - a[1] >= cfg["spacing"] - 1e-9 for a, b in itertools.pairwise(xs))
    u = np.array(undersides)
    assert np.all((u >= 1.0) & (u <= 2.2)) and u.min() < 1.4 and u.max() > 1.9  # above and below the hull
    kinds = set()
    for s in range(20):
        for b in load_world("overhangs").realize(s).boxes[2:]:
            bottom, top = b.center[2] - b.half_extents[2], b.center[2] + b.half_extents[2]
            kinds.add(
                "ceiling" if top == pytest.approx(3.5) else "beam" if b.half_extents[1] > 1.9 else "shelf"
            )
            assert bottom > 0.5
    assert kinds == {"beam", "shelf", "ceiling"}


# --- validation and budgets ----------------------------------------------------------------------


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        (_edited("forest", radius=[0.3, 0.1]), "procedural.radius: min must not exceed max"),
        (_edited("forest", pillars=3), "procedural.pillars: unknown field"),
        (_edited("forest", count=-1), "procedural.count: must be an integer"),
        (_edited("forest", start_region={"min": [0, 0], "max": [50, 1]}), "procedural.start_region: "),
        (_edited("walls", door={"height": [2, 3.5]}), "procedural.door.height: at most the bounds' height"),
        (_edited("walls", window={"sill": [1, 2]}), "procedural.window: the highest sill"),
        (_edited("walls", window_share=1.5), "procedural.window_share: must be a probability"),
        (_edited("corridors", shape=["L", "O"]), "procedural.shape[1]: unknown choice 'O'"),
        (_edited("corridors", turn=[0, 120]), "procedural.turn: must lie in [0, 90]"),
        (_edited("corridors", ceiling_height=[2, 4]), "procedural.ceiling_height: must stay under"),
        (_edited("overhangs", width=[4, 9]), "procedural.width: the widest hall"),
        (_edited("overhangs", shelf={"depth": [1, 5]}), "procedural.shelf.depth: must stay below"),
        (_edited("overhangs", kinds=[]), "procedural.kinds: must be a non-empty list"),
        (_edited("overhangs", beam={"underside": "low"}), "procedural.beam.underside: must be 2 numbers"),
    ],
)
def test_bad_settings_name_the_field(spec: dict, message: str) -> None:
    with pytest.raises(ConfigError) as e:
        load_world(spec)
    assert str(e.value).startswith(message), str(e.value)


@pytest.mark.parametrize(
    ("spec", "what"),
    [
        (_edited("forest", count=[300, 300], max_attempts=50), "no room for pillar"),
        (_edited("walls", walls=[12, 12], max_attempts=50), "no room for 12 walls"),
        (_edited("doorway", door={"width": [15, 15]}), "1 opening(s) of wall 1 need 15.00 m"),
        (_edited("corridors", legs=[60, 80], max_attempts=20), "no room for a corridor inside the bounds"),
        (_edited("overhangs", items=[20, 20], max_attempts=20), "no room for 20 overhead items"),
        (
            {
                **_edited("forest", start_region={"min": [9.5, -0.5], "max": [10.5, 0.5]}, max_attempts=5),
                "boxes": [{"center": [10, 0, 2], "half_extents": [1, 1, 2]}],  # over the whole region
            },
            "no room for the start",
        ),
    ],
)
def test_an_exhausted_budget_is_a_clear_error(spec: dict, what: str) -> None:
    template = load_world(spec)
    with pytest.raises(WorldGenerationError) as e:
        template.realize(0)
    msg = str(e.value)
    assert msg.startswith("procedural: ") and what in msg, msg
    assert "procedural." in msg.split(";", 1)[1]  # it names what to change


# --- seed splits and the family ids --------------------------------------------------------------


def test_splits_are_disjoint_ranges() -> None:
    assert TRAIN.last < TEST.first and set(SPLITS) == {"train", "test"}
    assert TEST.world_seed(0) == TEST.first and TEST.world_seed(TEST.size + 3) == TEST.first + 3
    assert TRAIN.world_seed(7) == 7 and 7 in TRAIN and 7 not in TEST
    with pytest.raises(ConfigError, match="split: expected one of train, test"):
        resolve_split("validation")
    with pytest.raises(ConfigError, match="seed"):
        TEST.world_seed(-1)


def test_family_ids_draw_test_worlds_per_reset_seed() -> None:
    env = gym.make("SafeTeleop/Walls-v0")
    try:
        u = env.unwrapped
        env.reset(seed=5)
        first = (u.world_seed, u.world.key)
        assert u.world_seed == TEST.first + 5 and u.world.name == "walls"
        assert u.world.key == load_world("walls").realize(TEST.first + 5).key
        env.reset(seed=6)
        assert u.world_seed == TEST.first + 6 and u.world.key != first[1]
        env.reset(seed=5)
        assert (u.world_seed, u.world.key) == first
        env.reset()  # no seed: an index drawn from the env's stream, still a test world
        assert u.world_seed in TEST
    finally:
        env.close()
    env = gym.make("SafeTeleop/Forest-v0", split="train", world="forest-thin")
    try:
        env.reset(seed=5)
        assert env.unwrapped.world_seed == 5 and env.unwrapped.world.name == "forest-thin"
    finally:
        env.close()


def test_quadrotor_id_draws_world_seeds_as_before() -> None:
    """``SafeTeleop/Quadrotor-v0`` is unchanged: the world seed follows the episode's stream."""
    env = gym.make("SafeTeleop/Quadrotor-v0", world="clutter")
    try:
        env.reset(seed=11)
        episode = int(np.random.default_rng(11).integers(0, 2**63 - 1))
        expected = int(np.random.default_rng(episode).integers(2**63 - 1))
        assert env.unwrapped.world_seed == expected
        assert env.unwrapped.world.key == load_world("clutter").realize(expected).key
    finally:
        env.close()
    env = gym.make("SafeTeleop/Quadrotor-v0", world="room", split="test")
    try:
        env.reset(seed=1)  # a fixed world ignores the split
        assert env.unwrapped.world_seed is None and env.unwrapped.world.name == "room"
    finally:
        env.close()
