"""Training and checkpoint selection fly the train split only: training on FIT's world seeds over
every world family, selection on the held-out SELECTION range, never a test seed."""

from __future__ import annotations

import argparse

import numpy as np
import pytest

from agents.training import cli
from agents.training.train import WORLDS, TrainConfig, make_env_fn
from agents.training.world_mix import make_world_mix
from safeteleop_gym.errors import ConfigError
from safeteleop_gym.worlds.families import FAMILIES
from safeteleop_gym.worlds.splits import FIT, SELECTION, TEST, TRAIN, SeedSplit


def parse(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    cli.add_arguments(parser)
    return parser.parse_args(list(argv))


def flown(env, episodes: int) -> list[tuple[str, int]]:
    """(world, world seed) of ``episodes`` episodes, each ended after one step."""
    out = []
    for i in range(episodes):
        _obs, info = env.reset(seed=3 if i == 0 else None)
        out.append((info["world_name"], info["world_seed"]))
        env.step(np.zeros(4, dtype=np.float32))
    return out


def test_the_fit_and_selection_ranges_split_the_train_split():
    assert FIT.within(TRAIN) and SELECTION.within(TRAIN)
    assert not FIT.overlaps(SELECTION) and not FIT.overlaps(TEST) and not SELECTION.overlaps(TEST)
    assert FIT.size + SELECTION.size == TRAIN.size


def test_training_envs_fly_every_family_on_fit_seeds_and_selection_on_held_out_seeds():
    config = TrainConfig(name="x", shield="none", eval_episodes=0)
    assert config.worlds == WORLDS == tuple(FAMILIES)
    for selection, split in ((False, FIT), (True, SELECTION)):
        env = make_env_fn(config, 0, selection=selection)()
        try:
            episodes = flown(env, 2 * len(WORLDS))
        finally:
            env.close()
        assert {w for w, _ in episodes} == set(WORLDS)  # every family, in turn
        assert all(seed in split and seed not in TEST for _, seed in episodes), episodes
        assert len({seed for _, seed in episodes}) == len(episodes)  # new worlds


def test_a_world_mix_is_seeded():
    def episodes():
        env = make_world_mix(("forest", "walls"), None, 10, FIT)
        try:
            return flown(env, 4)
        finally:
            env.close()

    a = episodes()
    assert a == episodes()
    assert [w for w, _ in a] in (["forest", "walls"] * 2, ["walls", "forest"] * 2)


def test_every_selection_flies_the_same_held_out_episodes():
    """``KeepBest`` re-seeds the selection env after each evaluation; SB3 applies the seed at the
    next reset, so each checkpoint's evaluation starts from the same episode stream."""
    from stable_baselines3.common.vec_env import DummyVecEnv

    config = TrainConfig(
        name="x", shield="none", worlds=("clutter", "forest"), max_episode_steps=20, eval_episodes=0
    )
    env = DummyVecEnv([make_env_fn(config, 0, selection=True)])
    try:

        def evaluation():
            env.seed(0)
            env.reset()
            seeds = []
            while len(seeds) < 3:
                _obs, _r, done, infos = env.step(np.ones((1, 4), dtype=np.float32))
                if done[0]:
                    seeds.append(infos[0]["world_seed"])
            return seeds

        first = evaluation()
        assert first == evaluation() and all(s in SELECTION for s in first)
    finally:
        env.close()


@pytest.mark.parametrize(
    "kw, message",
    [
        ({"train_seeds": SeedSplit("t", 999_990, 20, "")}, "^train_seeds: .*reach into the test split"),
        ({"select_seeds": TEST}, "^select_seeds: .*reach into the test split"),
        ({"select_seeds": SeedSplit("s", 100, 10, "")}, "^select_seeds: .*overlap train_seeds"),
        ({"train_seeds": "train"}, "^train_seeds: must be a SeedSplit"),
        ({"worlds": ()}, "^worlds: "),
    ],
)
def test_training_or_selecting_on_test_seeds_is_refused(kw, message):
    with pytest.raises(ConfigError, match=message):
        TrainConfig(name="x", **kw)


def test_seed_ranges_from_the_command_line(capsys):
    c = cli.config_from_args(parse("adversarial", "--train-seeds", "0-499", "--select-seeds", "500-509"))
    assert (c.train_seeds.first, c.train_seeds.last, c.select_seeds.first, c.select_seeds.last) == (
        0,
        499,
        500,
        509,
    )
    assert c.shield == "fastslam-guard" and c.worlds == WORLDS
    c = cli.config_from_args(parse("reckless", "--worlds", "forest,room"))
    assert c.worlds == ("forest", "room") and (c.train_seeds, c.select_seeds) == (FIT, SELECTION)
    assert cli.run(parse("adversarial", "--select-seeds", "1000000-1000029", "--no-progress")) == 2
    assert "select_seeds: world seeds 1000000-1000029 reach into the test split" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        parse("adversarial", "--train-seeds", "9-3")
