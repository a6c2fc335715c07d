"""``safeteleop train``: train a learned pilot with PPO.

::

    safeteleop train reckless                       # unshielded, reckless reward -> reckless-ppo
    safeteleop train adversarial                    # against fastslam-guard -> adversarial-ppo
    safeteleop train reckless --shield fastslam     # the same learner with a shield in the loop
    safeteleop train my-pilot --reward task         # any other name: a new pilot, the env's reward

Training flies every world family on the train world seeds 0-899 999; ``--select-every N`` chooses
the shipped checkpoint on the held-out train seeds 900 000-999 999; seeds of the test split are
refused for both (:mod:`safeteleop_gym.worlds.splits`).

Writes ``<out>/<name>.zip`` (load it with ``make_pilot("reckless-ppo", model_path=...)`` or
``agents.learned.load_pilot``), the learning curve (``-curve.csv``, ``-curve.png``), the record
(``.json``) and the model card (``.md``). ``--out agents/models`` replaces the shipped model.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from safeteleop_gym.errors import ConfigError

DEFAULT_STEPS = 200_000


def _names(text: str) -> tuple[str, ...]:
    return tuple(s.strip() for s in text.split(",") if s.strip())


def _ints(text: str) -> tuple[int, ...]:
    try:
        return tuple(int(s) for s in text.split(",") if s.strip())
    except ValueError as e:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers, got {text!r}") from e


def _seed_range(text: str) -> tuple[int, int]:
    first, sep, last = text.partition("-")
    try:
        a, b = int(first), int(last if sep else first)
    except ValueError as e:
        raise argparse.ArgumentTypeError(f"expected a world seed range FIRST-LAST, got {text!r}") from e
    if not 0 <= a <= b:
        raise argparse.ArgumentTypeError(f"expected 0 <= FIRST <= LAST, got {text!r}")
    return a, b


def _split(name: str, span: tuple[int, int] | None, default):
    from safeteleop_gym.worlds.splits import SeedSplit

    if span is None:
        return default
    return SeedSplit(name, span[0], span[1] - span[0] + 1, f"{name.replace('_', ' ')} of this run")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The arguments of ``safeteleop train``."""
    from agents.training.rewards import REWARDS
    from safeteleop_gym.worlds.families import FAMILIES
    from safeteleop_gym.worlds.splits import FIT, SELECTION
    from shields import shield_names

    parser.add_argument(
        "pilot",
        metavar="PILOT",
        help="reckless, adversarial (or reckless-ppo, adversarial-ppo), or a name for a new pilot",
    )
    parser.add_argument(
        "--reward", choices=REWARDS, default=None, help="reward (default: the pilot's; 'task' for a new name)"
    )
    parser.add_argument(
        "--shield",
        default=None,
        help=f"shield in the loop while training ({', '.join(shield_names())}; default: none; "
        "fastslam-guard for adversarial)",
    )
    parser.add_argument(
        "--steps",
        type=int,
        default=DEFAULT_STEPS,
        metavar="N",
        help=f"environment steps of training (default {DEFAULT_STEPS:,})",
    )
    parser.add_argument("--seed", type=int, default=0, metavar="K", help="seed (default 0)")
    parser.add_argument(
        "--worlds",
        "--world",
        type=_names,
        default=None,
        metavar="W,W",
        help=f"world presets or files, flown in turn (default: every family, {','.join(FAMILIES)})",
    )
    parser.add_argument(
        "--train-seeds",
        type=_seed_range,
        default=None,
        metavar="A-B",
        help=f"world seeds of training (default {FIT.first}-{FIT.last}: the train split less selection's)",
    )
    parser.add_argument(
        "--select-seeds",
        type=_seed_range,
        default=None,
        metavar="A-B",
        help=f"world seeds of checkpoint selection, held out of training (default {SELECTION.first}-"
        f"{SELECTION.last})",
    )
    parser.add_argument(
        "--out", default=None, metavar="DIR", help="output directory (default runs/train/NAME)"
    )
    parser.add_argument(
        "--name",
        default=None,
        help="model name (default: reckless-ppo / adversarial-ppo, with -SHIELD when the "
        "shield is not the default; else PILOT)",
    )
    parser.add_argument(
        "--n-envs", type=int, default=2, metavar="N", help="parallel environments (default 2)"
    )
    parser.add_argument(
        "--vec-env",
        choices=("subproc", "dummy"),
        default="subproc",
        help="one process per environment, or all in this one (default subproc)",
    )
    parser.add_argument(
        "--net-arch", type=_ints, default=(64, 64), metavar="H,H", help="hidden layer sizes (default 64,64)"
    )
    parser.add_argument(
        "--n-steps",
        type=int,
        default=None,
        metavar="N",
        help="PPO rollout length per environment (default: from --steps, at most 1024)",
    )
    parser.add_argument(
        "--max-time",
        type=float,
        default=30.0,
        metavar="S",
        help="episode time limit, simulated s (default 30, the benchmark's)",
    )
    parser.add_argument(
        "--reward-weight",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a weight of the reward, e.g. collision_bonus=20 (repeatable; see "
        "agents.training.rewards; adversarial's default: leave_cost=5)",
    )
    parser.add_argument(
        "--act",
        choices=("mean", "sample"),
        default=None,
        help="how the saved pilot acts by default: the policy's mean, or a seeded sample "
        "(default: sample for adversarial, else mean)",
    )
    parser.add_argument(
        "--init",
        default=None,
        metavar="ZIP",
        help="start from this saved PPO model (e.g. another pilot's) instead of from scratch; "
        "loading a model runs code stored in it (SB3 unpickles it): trusted files only",
    )
    parser.add_argument(
        "--select-every",
        type=int,
        default=None,
        metavar="N",
        help="keep a checkpoint every N steps and ship the best on held-out seeds "
        "(collisions for adversarial, goals otherwise)",
    )
    parser.add_argument(
        "--select-episodes",
        type=int,
        default=30,
        metavar="N",
        help="episodes per checkpoint in that selection (default 30)",
    )
    parser.add_argument("--gamma", type=float, default=0.99, metavar="G", help="discount (default 0.99)")
    parser.add_argument(
        "--ent-coef",
        type=float,
        default=None,
        metavar="C",
        help="PPO entropy bonus (default: 0.005 for adversarial, else 0)",
    )
    parser.add_argument(
        "--intervention-cost",
        type=float,
        default=0.0,
        metavar="C",
        help="with a shield: reward cost per step the shield overrides the pilot (default 0)",
    )
    parser.add_argument(
        "--eval-episodes",
        type=int,
        default=50,
        metavar="N",
        help="evaluation episodes after training (default 50; 0 skips)",
    )
    parser.add_argument(
        "--eval-shields",
        type=_names,
        default=None,
        metavar="S,S",
        help="shields to evaluate against (default: the training shield)",
    )
    parser.add_argument(
        "--baselines",
        type=_names,
        default=(),
        metavar="P,P",
        help="other pilots to evaluate in the same episodes, e.g. straight,waypoint,random,human-model",
    )
    parser.add_argument(
        "--notes",
        type=Path,
        default=None,
        metavar="FILE",
        help="Markdown to print in the model card under 'Findings'",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument(
        "--eval-only",
        action="store_true",
        help="do not train: evaluate the model already in --out again and rewrite its card",
    )


def config_from_args(args: argparse.Namespace, command: str = ""):
    """The :class:`~agents.training.train.TrainConfig` of parsed arguments."""
    from agents.training.train import PRESETS, WORLDS, TrainConfig
    from safeteleop_gym.worlds.splits import FIT, SELECTION

    key = args.pilot.strip().lower()
    preset = PRESETS.get(key) or PRESETS.get(key.removesuffix("-ppo"))
    if preset is None:
        preset = {"reward": "task", "shield": "none", "name": args.pilot, "act": "mean"}
    reward = args.reward or preset["reward"]
    shield = args.shield or preset["shield"]
    name = args.name
    if name is None:
        name = preset["name"]
        if shield != preset["shield"]:
            name = f"{name}-{shield}"
    if not (isinstance(args.max_time, float) and args.max_time > 0):
        raise ConfigError(f"max_time: must be a positive number of seconds, got {args.max_time!r}")
    # The preset's weights hold for its own reward; --reward-weight adds to or overrides them.
    reward_kwargs = dict(preset.get("reward_kwargs", {})) if reward == preset["reward"] else {}
    for item in args.reward_weight:
        key, sep, value = item.partition("=")
        try:
            reward_kwargs[key.strip()] = float(value)
        except ValueError:
            sep = ""
        if not sep or not key.strip():
            raise ConfigError(f"reward_weight: expected KEY=NUMBER, got {item!r}")
    if args.intervention_cost:
        if shield == "none":
            raise ConfigError("intervention_cost: needs a shield in the loop (--shield)")
        reward_kwargs["intervention_cost"] = args.intervention_cost
    notes = args.notes.read_text() if args.notes is not None else ""
    return TrainConfig(
        name=name,
        reward=reward,
        shield=shield,
        worlds=tuple(args.worlds) if args.worlds else WORLDS,
        train_seeds=_split("train_seeds", args.train_seeds, FIT),
        select_seeds=_split("select_seeds", args.select_seeds, SELECTION),
        steps=args.steps,
        seed=args.seed,
        n_envs=args.n_envs,
        vec_env=args.vec_env,
        net_arch=tuple(args.net_arch),
        n_steps=args.n_steps,
        ent_coef=preset.get("ent_coef", 0.0) if args.ent_coef is None else args.ent_coef,
        act=args.act or preset["act"],
        init=args.init,
        gamma=args.gamma,
        select_every=args.select_every,
        select_episodes=args.select_episodes,
        max_episode_steps=max(1, round(args.max_time / 0.05)),
        reward_kwargs=reward_kwargs,
        eval_episodes=args.eval_episodes,
        eval_shields=args.eval_shields,
        baselines=tuple(args.baselines),
        notes=notes,
        out=args.out or str(Path("runs") / "train" / name),
        progress_bar=not args.no_progress,
        command=command,
    )


def command_from_args(args: argparse.Namespace) -> str:
    """The ``safeteleop train`` command that gives ``args``: the pilot and every non-default option."""
    import shlex

    parser = argparse.ArgumentParser(prog="safeteleop train")
    add_arguments(parser)
    defaults = parser.parse_args([args.pilot])
    words = ["safeteleop", "train", args.pilot]
    for action in parser._actions:
        if not action.option_strings or action.dest == "help":
            continue
        value = getattr(args, action.dest, None)
        if value == getattr(defaults, action.dest):
            continue
        flag = action.option_strings[0]
        if isinstance(action, argparse._StoreTrueAction):
            words.append(flag)
        elif isinstance(action, argparse._AppendAction):
            for v in value:
                words += [flag, str(v)]
        elif isinstance(value, (tuple, list)):
            words += [flag, ",".join(str(v) for v in value)]
        else:
            words += [flag, str(value)]
    return shlex.join(words)


def run(args: argparse.Namespace) -> int:
    """Train, evaluate and write the model, curve and card; print where they went."""
    from agents.training.card import eval_table
    from agents.training.train import evaluate_only, train

    try:
        if args.eval_only:
            config = config_from_args(args)
            record = evaluate_only(config)
        else:
            config = config_from_args(args, command=command_from_args(args))
            record = train(config)
    except ConfigError as e:
        print(f"safeteleop train: error: {e}", file=sys.stderr)
        return 2
    out = Path(config.out)
    print(
        f"{config.name}: {record['timesteps']:,} steps in {record['train_time_s']:.0f} s "
        f"({record['steps_per_s']:.0f} steps/s); model {out / record['model_file']} "
        f"({record['model_bytes'] / 1e6:.2f} MB); card {out / (config.name + '.md')}"
    )
    rows = {}
    for s, e in record["evaluation"].items():
        rows[f"{config.name} / {s} ({e.get('mode', 'mean')})"] = e["summary"]
        if "other" in e:
            rows[f"{config.name} / {s} ({e['other']['mode']})"] = e["other"]["summary"]
    rows.update(record.get("baselines") or {})
    if rows:
        print("\n".join(eval_table(rows)))
    return 0
