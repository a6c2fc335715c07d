"""Training runs end to end on the real environment (tiny: a few thousand steps), the command line,
and the configuration checks."""

from __future__ import annotations

import argparse
import json

import numpy as np
import pytest

from agents import make_pilot
from agents.training import cli
from agents.training.curves import read_curve
from agents.training.train import TrainConfig, build_model, train
from safeteleop_gym.errors import ConfigError


def parse(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    cli.add_arguments(parser)
    return parser.parse_args(list(argv))


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    """2048 steps of the reckless reward in two subprocess environments, evaluated on 2 episodes."""
    out = tmp_path_factory.mktemp("run")
    args = parse(
        "reckless",
        "--steps",
        "2048",
        "--seed",
        "1",
        "--worlds",
        "clutter,forest",
        "--out",
        str(out),
        "--eval-episodes",
        "2",
        "--baselines",
        "waypoint",
        "--no-progress",
        "--net-arch",
        "32,32",
    )
    assert cli.run(args) == 0
    return out


def test_tiny_run_saves_a_small_model_that_loads_and_acts(tiny_run):
    import gymnasium as gym

    import safeteleop_gym  # noqa: F401

    model = tiny_run / "reckless-ppo.zip"
    assert model.is_file() and model.stat().st_size <= 5 * 1024 * 1024
    pilot = make_pilot("reckless-ppo", model_path=model, seed=0)
    env = gym.make("SafeTeleop/Quadrotor-v0", world="clutter")
    try:
        obs, info = env.reset(seed=3)
        for _ in range(30):
            a = pilot.act(obs, info)
            assert a.dtype == np.float32 and a.shape == (4,)
            assert np.all(np.isfinite(a)) and np.all(np.abs(a) <= 1.0)
            obs, _r, terminated, truncated, info = env.step(a)
            if terminated or truncated:
                break
    finally:
        env.close()


def test_tiny_run_writes_curve_record_and_card(tiny_run):
    rows = read_curve(tiny_run / "reckless-ppo-curve.csv")
    assert rows, "no training episode finished"
    assert all(0 < r["timesteps"] <= 2048 for r in rows)
    assert [r["timesteps"] for r in rows] == sorted(r["timesteps"] for r in rows)
    assert {"return", "collision", "success", "mean_speed_mps", "term_progress"} <= set(rows[0])
    assert (tiny_run / "reckless-ppo-curve.png").read_bytes()[:4] == b"\x89PNG"
    record = json.loads((tiny_run / "reckless-ppo.json").read_text())
    assert record["timesteps"] == 2048 and record["config"]["seed"] == 1
    assert record["config"]["shield"] == "none" and record["config"]["reward"] == "reckless"
    assert record["evaluation"]["none"]["summary"]["episodes"] == 4  # 2 per world
    assert record["evaluation"]["none"]["mode"] == "mean"
    assert record["evaluation"]["none"]["other"]["mode"] == "sample"
    assert record["baselines"]["waypoint / none"]["episodes"] == 4
    card = (tiny_run / "reckless-ppo.md").read_text()
    assert (
        "safeteleop train reckless --steps 2048 --seed 1 --worlds clutter,forest --out " in card
        and "--eval-episodes 2 --baselines waypoint --no-progress" in card
    )
    assert "| seed | 1 |" in card and "training time" in card and "reckless-ppo-curve.png" in card
    assert "waypoint / none" in card


def test_eval_only_redoes_the_evaluation_and_card_without_training(tiny_run):
    model_bytes = (tiny_run / "reckless-ppo.zip").read_bytes()
    args = parse(
        "reckless",
        "--worlds",
        "clutter,forest",
        "--out",
        str(tiny_run),
        "--eval-episodes",
        "3",
        "--eval-shields",
        "none,reactive",
        "--baselines",
        "straight",
        "--eval-only",
        "--no-progress",
    )
    assert cli.run(args) == 0
    record = json.loads((tiny_run / "reckless-ppo.json").read_text())
    assert record["evaluation"]["none"]["summary"]["episodes"] == 6  # 3 per world
    assert record["timesteps"] == 2048  # what training measured is kept
    assert set(record["evaluation"]) == {"none", "reactive"}
    assert set(record["baselines"]) == {"straight / none", "straight / reactive"}
    assert (tiny_run / "reckless-ppo.zip").read_bytes() == model_bytes
    impacts = record["evaluation"]["none"]["impacts"]
    if impacts["collisions"]:
        assert set(impacts["obstacle"]) <= {"floor", "box", "pillar"}
    card = (tiny_run / "reckless-ppo.md").read_text()
    assert "seeds 0-2" in card and "How the collisions happened" in card


def test_eval_only_needs_a_finished_run(tmp_path, capsys):
    assert cli.run(parse("reckless", "--out", str(tmp_path), "--eval-only")) == 2
    assert "out: no training record" in capsys.readouterr().err


def test_warm_start_keeps_the_networks_and_takes_the_new_hyperparameters(tiny_run, tmp_path):
    from stable_baselines3 import PPO

    start = tiny_run / "reckless-ppo.zip"
    config = TrainConfig(
        name="warm",
        reward="adversarial",
        steps=128,
        n_steps=32,
        vec_env="dummy",
        gamma=0.999,
        ent_coef=0.01,
        init=str(start),
        eval_episodes=0,
        out=str(tmp_path),
        progress_bar=False,
        net_arch=(32, 32),
    )
    record = train(config)
    model, before = PPO.load(tmp_path / "warm.zip"), PPO.load(start)
    assert (model.gamma, model.ent_coef, model.n_steps, record["timesteps"]) == (0.999, 0.01, 32, 128)
    a = np.concatenate([p.detach().numpy().ravel() for p in model.policy.parameters()])
    b = np.concatenate([p.detach().numpy().ravel() for p in before.policy.parameters()])
    assert a.shape == b.shape and 0 < np.abs(a - b).max() < 0.1  # trained on, from the same weights
    with pytest.raises(ConfigError, match="init: no model file"):
        TrainConfig(name="x", init=str(tmp_path / "none.zip"))


def test_checkpoint_selection_ships_the_best_on_held_out_seeds(tmp_path):
    config = TrainConfig(
        name="sel",
        reward="adversarial",
        worlds=("clutter", "forest"),
        steps=256,
        n_steps=64,
        vec_env="dummy",
        select_every=128,
        select_episodes=2,
        act="sample",
        eval_episodes=0,
        out=str(tmp_path),
        progress_bar=False,
        net_arch=(16,),
        max_episode_steps=40,
    )
    record = train(config)
    sel = record["selection"]
    assert [c["steps"] for c in sel["candidates"]] == [128, 256]  # SB3's EvalCallback, every 128 steps
    assert all(c["episodes"] == 2 for c in sel["candidates"])
    assert sel["metric"] == "collision" and sel["seeds"] == [900_000, 999_999]
    best = max(c["collision"] for c in sel["candidates"])
    chosen = next(c for c in sel["candidates"] if c["steps"] == sel["chosen_steps"])
    assert chosen["collision"] == best
    assert chosen["steps"] == max(
        c["steps"] for c in sel["candidates"] if c["collision"] == best
    )  # ties: later
    shipped = (tmp_path / "sel.zip").read_bytes()
    assert shipped == (tmp_path / "sel-checkpoints" / chosen["file"]).read_bytes()
    assert (tmp_path / "sel-checkpoints" / "evaluations.npz").is_file()  # EvalCallback's own log
    assert "## Checkpoint selection" in (tmp_path / "sel.md").read_text()
    seen = record["train_world_seeds"]
    assert set(seen) <= {"clutter", "forest"} and all(
        0 <= s["min"] <= s["max"] < 900_000 for s in seen.values()
    )
    from agents.learned import default_mode, load_model

    for path in (tmp_path / "sel-checkpoints").glob("*.zip"):
        assert default_mode(load_model(path)) is False  # act='sample' travels with every checkpoint


def test_training_is_seeded(tmp_path):
    """Two runs with the same seed give the same weights and curve; another seed does not."""

    def weights(seed: int, name: str):
        config = TrainConfig(
            name=name,
            steps=256,
            n_steps=64,
            n_envs=2,
            vec_env="dummy",
            seed=seed,
            net_arch=(16,),
            eval_episodes=0,
            out=str(tmp_path),
            progress_bar=False,
        )
        train(config)
        from stable_baselines3 import PPO

        model = PPO.load(tmp_path / f"{name}.zip", device="cpu")
        params = np.concatenate([p.detach().numpy().ravel() for p in model.policy.parameters()])
        return params, (tmp_path / f"{name}-curve.csv").read_text()

    a, curve_a = weights(4, "a")
    b, curve_b = weights(4, "b")
    c, _ = weights(5, "c")
    np.testing.assert_array_equal(a, b)
    strip = [line.split(",")[:2] + line.split(",")[3:] for line in curve_a.splitlines()]  # drop wall time
    assert strip == [line.split(",")[:2] + line.split(",")[3:] for line in curve_b.splitlines()]
    assert not np.array_equal(a, c)


def test_presets_and_names_from_the_command_line():
    c = cli.config_from_args(parse("reckless"))
    assert (c.name, c.reward, c.shield, c.worlds, c.max_episode_steps) == (
        "reckless-ppo",
        "reckless",
        "none",
        ("forest", "walls", "corridors", "overhangs", "clutter"),
        600,
    )
    c = cli.config_from_args(parse("adversarial-ppo"))
    assert (c.name, c.reward, c.shield, c.act) == (
        "adversarial-ppo",
        "adversarial",
        "fastslam-guard",
        "sample",
    )
    assert c.reward_kwargs == {"leave_cost": 5.0} and c.ent_coef == 0.005
    c = cli.config_from_args(parse("adversarial", "--reward", "reckless", "--ent-coef", "0", "--act", "mean"))
    assert (c.reward_kwargs, c.ent_coef, c.act) == ({}, 0.0, "mean")  # the preset's weights are its reward's
    c = cli.config_from_args(parse("reckless", "--shield", "fastslam", "--intervention-cost", "0.1"))
    assert (c.name, c.shield) == ("reckless-ppo-fastslam", "fastslam")
    assert c.reward_kwargs == {"intervention_cost": 0.1}
    c = cli.config_from_args(parse("careful", "--world", "room", "--steps", "1000", "--seed", "7"))
    assert (c.name, c.reward, c.worlds, c.steps, c.seed, c.out) == (
        "careful",
        "task",
        ("room",),
        1000,
        7,
        "runs/train/careful",
    )
    assert c.rollout_steps == 125  # steps // (4 * n_envs): short runs still update several times


def test_reward_weights_from_the_command_line():
    c = cli.config_from_args(
        parse(
            "adversarial",
            "--reward-weight",
            "leave_cost=2",
            "--reward-weight",
            "collision_bonus=20",
            "--ent-coef",
            "0.01",
        )
    )
    assert c.reward_kwargs == {"leave_cost": 2.0, "collision_bonus": 20.0} and c.ent_coef == 0.01
    assert "--reward-weight leave_cost=5 --reward-weight collision_bonus=20" in cli.command_from_args(
        parse("adversarial", "--reward-weight", "leave_cost=5", "--reward-weight", "collision_bonus=20")
    )
    with pytest.raises(ConfigError, match="reward_weight: expected KEY=NUMBER"):
        cli.config_from_args(parse("adversarial", "--reward-weight", "leave_cost"))
    with pytest.raises(ConfigError, match="adversarial: unknown weight.*progress"):
        cli.config_from_args(parse("adversarial", "--reward-weight", "progress=1"))


def test_shield_less_intervention_cost_is_refused():
    with pytest.raises(ConfigError, match="intervention_cost: needs a shield"):
        cli.config_from_args(parse("reckless", "--intervention-cost", "0.1"))


@pytest.mark.parametrize(
    "kw, field",
    [
        ({"steps": 0}, "steps"),
        ({"shield": "magic"}, "shield"),
        ({"reward": "fast"}, "reward"),
        ({"seed": -1}, "seed"),
        ({"vec_env": "ray"}, "vec_env"),
        ({"net_arch": ()}, "net_arch"),
        ({"gamma": 1.5}, "gamma"),
        ({"act": "greedy"}, "act"),
        ({"ent_coef": -0.1}, "ent_coef"),
        ({"name": "a/b"}, "name"),
        ({"select_every": 0}, "select_every"),
        ({"select_episodes": 0}, "select_episodes"),
        ({"eval_shields": ("nope",)}, "eval_shields"),
    ],
)
def test_config_names_the_bad_field(kw, field):
    with pytest.raises(ConfigError, match=f"^{field}: "):
        TrainConfig(**{"name": "x", **kw})


def test_bad_command_line_values_exit_with_an_error(capsys):
    assert cli.run(parse("reckless", "--steps", "0", "--no-progress")) == 2
    assert "steps: must be a positive integer" in capsys.readouterr().err


def test_models_stay_small():
    """The default network, trained or not, is far below the 5 MB package limit."""
    import gymnasium as gym
    from stable_baselines3.common.vec_env import DummyVecEnv

    class BoxEnv(gym.Env):
        observation_space = gym.spaces.Box(-100.0, 100.0, (26,), np.float32)
        action_space = gym.spaces.Box(-1.0, 1.0, (4,), np.float32)

    model = build_model(TrainConfig(name="size"), DummyVecEnv([BoxEnv, BoxEnv]))
    n = sum(p.numel() for p in model.policy.parameters())
    assert n * 4 * 3 < 1_000_000  # weights plus Adam's two moments, float32
