"""Train a learned pilot with PPO (Stable-Baselines3) and write the model, its curve and its card.

:func:`train` runs one :class:`TrainConfig`:

1. ``n_envs`` environments, each a :class:`~agents.training.world_mix.WorldMix` of the config's
   worlds (by default every world family) on the train seeds (:data:`~safeteleop_gym.worlds.splits.FIT`),
   goal task, the config's shield, episodes cut at ``max_episode_steps``, wrapped in the reward
   (:mod:`.rewards`) and an :class:`~agents.training.monitor.EpisodeRecorder`, in a
   ``SubprocVecEnv`` (one process per env) or a ``DummyVecEnv`` (in process);
2. PPO with an ``MlpPolicy`` of small hidden layers and :class:`~agents.learned.SymlogFeatures`
   input scaling, on the CPU, seeded (``PPO(seed=...)`` seeds Python, numpy, torch and the
   environments ``seed + i``); torch uses one thread, so a run is repeatable and leaves the other
   core to the second environment process;
3. with ``select_every``, SB3's ``EvalCallback`` flies the same held-out episodes (world seeds of
   :data:`~safeteleop_gym.worlds.splits.SELECTION`, never trained on) every ``select_every`` steps
   and :class:`~agents.training.monitor.KeepBest` keeps the checkpoint that scored best
   (:data:`SELECT_METRIC`): that one is shipped;
4. a progress bar and the per-episode learning curve (CSV and PNG);
5. the model saved as ``<out>/<name>.zip``, loaded back as a :class:`~agents.learned.LearnedPilot`
   and evaluated over seeded episodes of the test split (:mod:`.evaluate`);
6. ``<out>/<name>.json`` (everything measured) and ``<out>/<name>.md``, the model card.

Training and selection refuse world seeds of the test split (:class:`ConfigError`).
"""

from __future__ import annotations

import json
import math
import platform
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from safeteleop_gym.errors import ConfigError
from safeteleop_gym.worlds import load_world
from safeteleop_gym.worlds.families import FAMILIES
from safeteleop_gym.worlds.splits import FIT, SELECTION, TEST, TRAIN, SeedSplit
from shields.registry import SHIELDS

SELECT_METRIC = {"adversarial": "collision", "reckless": "success", "task": "success"}
"""What checkpoint selection maximises, per reward: the share of held-out episodes that ended in a
collision or reached the goal (an :data:`~agents.training.monitor.EPISODE_FIELDS` flag)."""
SELECT_SEED = 0
"""Seed of the selection environment: every evaluation flies the same held-out episodes."""
WORLDS = tuple(FAMILIES)
"""The default training worlds: every world family's own preset."""

PRESETS: dict[str, dict[str, Any]] = {
    "reckless": {"reward": "reckless", "shield": "none", "name": "reckless-ppo", "act": "mean"},
    "adversarial": {
        "reward": "adversarial",
        "shield": "fastslam-guard",
        "name": "adversarial-ppo",
        "act": "sample",
        "reward_kwargs": {"leave_cost": 5.0},
        "ent_coef": 0.005,
    },
}
"""What ``safeteleop train reckless`` and ``... adversarial`` mean: reward and its weights, default
shield, model name, how the pilot acts (``act``) and PPO's entropy bonus where it differs from 0."""


@dataclass
class TrainConfig:
    """One training run.

    Attributes
    ----------
    name : str
        Model name: the files are ``<out>/<name>.zip``, ``.md``, ``.json``, ``-curve.csv``, ``-curve.png``.
    reward : {"reckless", "adversarial", "task"}
        The reward wrapper (:func:`agents.training.rewards.wrap_reward`); ``task`` is the env's own.
    shield : str
        The shield in the loop while training (``"none"``: unshielded).
    worlds : tuple of str
        World presets or files, flown in turn (:class:`~agents.training.world_mix.WorldMix`);
        default :data:`WORLDS`, every family.
    train_seeds : SeedSplit
        World seeds of training (default :data:`~safeteleop_gym.worlds.splits.FIT`); must lie in
        the train split.
    select_seeds : SeedSplit
        World seeds of checkpoint selection (default
        :data:`~safeteleop_gym.worlds.splits.SELECTION`); in the train split, apart from
        ``train_seeds``.
    steps : int
        Environment steps of training (over all environments).
    seed : int
        Seed of everything random in the run.
    n_envs : int
        Parallel environments.
    vec_env : {"subproc", "dummy"}
        One process per environment, or all in this process.
    max_episode_steps : int
        Episode time limit in control periods (600 = 30 s, the benchmark's default).
    net_arch : tuple of int
        Hidden layer sizes of the policy and of the value network (separate networks).
    n_steps : int or None
        Rollout length per environment per update; None: ``min(1024, max(32, steps // (4 n_envs)))``
        so that short runs still do several updates.
    batch_size, n_epochs, learning_rate, gamma, gae_lambda, clip_range, ent_coef, log_std_init
        PPO's hyperparameters (SB3's meaning).
    act : {"mean", "sample"}
        How the saved pilot acts by default (:data:`agents.learned.MODE_ATTRIBUTE`): the policy's
        mean, or a sample from it seeded by the pilot's seed (a policy whose exploration noise is
        part of what it does).
    init : str or None
        A saved PPO model to start from (its networks; this config's hyperparameters), e.g. another
        pilot's ``.zip``; None starts from scratch.
    select_every : int or None
        Every this many steps, fly ``select_episodes`` episodes on ``select_seeds`` (SB3's
        ``EvalCallback``) and ship the checkpoint with the highest rate of :data:`SELECT_METRIC`
        (ties: the later); None ships the final model.
    select_episodes : int
        Episodes per checkpoint in that selection.
    reward_kwargs : dict
        Weights of the reward (see its class); ``intervention_cost`` charges shield overrides.
    eval_episodes : int
        Evaluation episodes after training, per world (test world seeds 0 ... N-1 of each; 0 skips).
    eval_shields : tuple of str or None
        Shields to evaluate against; None: the training shield.
    baselines : tuple of str
        Other pilots (``make_pilot`` names) to evaluate in the same episodes, for the card.
    notes : str
        Markdown for the card's "Findings" section.
    out : str
        Output directory.
    progress_bar : bool
        Show a tqdm bar.
    command : str
        The command line that started the run, for the card.
    """

    name: str
    reward: str = "reckless"
    shield: str = "none"
    worlds: tuple[str, ...] = WORLDS
    train_seeds: SeedSplit = FIT
    select_seeds: SeedSplit = SELECTION
    steps: int = 200_000
    seed: int = 0
    n_envs: int = 2
    vec_env: str = "subproc"
    max_episode_steps: int = 600
    net_arch: tuple[int, ...] = (64, 64)
    n_steps: int | None = None
    batch_size: int = 256
    n_epochs: int = 10
    learning_rate: float = 3e-4
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    ent_coef: float = 0.0
    log_std_init: float = -0.5
    act: str = "mean"
    init: str | None = None
    select_every: int | None = None
    select_episodes: int = 30
    reward_kwargs: dict[str, Any] = field(default_factory=dict)
    eval_episodes: int = 50
    eval_shields: tuple[str, ...] | None = None
    baselines: tuple[str, ...] = ()
    notes: str = ""
    out: str = "runs/train"
    progress_bar: bool = True
    command: str = ""

    def __post_init__(self) -> None:
        from agents.training.rewards import REWARDS, check_weights

        if not isinstance(self.name, str) or not self.name or "/" in self.name:
            raise ConfigError(f"name: must be a non-empty file name, got {self.name!r}")
        if self.reward not in REWARDS:
            raise ConfigError(f"reward: must be one of {', '.join(REWARDS)}, got {self.reward!r}")
        # Names as the registries read them (any case; a typo gets a suggestion), and the world
        # read here, so that a bad one fails in this process, not in a vectorised env's worker.
        self.shield = SHIELDS.entry(self.shield, "shield").name
        if self.eval_shields is not None:
            self.eval_shields = tuple(SHIELDS.entry(s, "eval_shields").name for s in self.eval_shields)
        self.worlds = tuple(self.worlds)
        if not self.worlds:
            raise ConfigError("worlds: need at least one world")
        for world in self.worlds:
            load_world(world)
        _check_seeds("train_seeds", self.train_seeds)
        _check_seeds("select_seeds", self.select_seeds)
        if self.select_seeds.overlaps(self.train_seeds):
            raise ConfigError(
                f"select_seeds: world seeds {_span(self.select_seeds)} overlap train_seeds "
                f"{_span(self.train_seeds)}; selection must fly worlds held out of training"
            )
        for key in ("steps", "n_envs", "max_episode_steps", "batch_size", "n_epochs"):
            value = getattr(self, key)
            if not (isinstance(value, int) and not isinstance(value, bool) and value >= 1):
                raise ConfigError(f"{key}: must be a positive integer, got {value!r}")
        if not (isinstance(self.seed, int) and self.seed >= 0):
            raise ConfigError(f"seed: must be a non-negative integer, got {self.seed!r}")
        if self.n_steps is not None and not (isinstance(self.n_steps, int) and self.n_steps >= 2):
            raise ConfigError(f"n_steps: must be an integer >= 2 or None, got {self.n_steps!r}")
        every = self.select_every
        if every is not None and not (isinstance(every, int) and every >= 1):
            raise ConfigError(f"select_every: must be a positive integer or None, got {self.select_every!r}")
        if not (isinstance(self.select_episodes, int) and self.select_episodes >= 1):
            raise ConfigError(f"select_episodes: must be a positive integer, got {self.select_episodes!r}")
        if self.init is not None and not Path(self.init).is_file():
            raise ConfigError(f"init: no model file {self.init}")
        if self.act not in ("mean", "sample"):
            raise ConfigError(f"act: must be 'mean' or 'sample', got {self.act!r}")
        if self.vec_env not in ("subproc", "dummy"):
            raise ConfigError(f"vec_env: must be 'subproc' or 'dummy', got {self.vec_env!r}")
        if not self.net_arch or not all(isinstance(h, int) and h >= 1 for h in self.net_arch):
            raise ConfigError(f"net_arch: must be positive layer sizes, got {self.net_arch!r}")
        if not (isinstance(self.eval_episodes, int) and self.eval_episodes >= 0):
            raise ConfigError(f"eval_episodes: must be a non-negative integer, got {self.eval_episodes!r}")
        ent = self.ent_coef
        if not (isinstance(ent, (int, float)) and math.isfinite(ent) and ent >= 0):
            raise ConfigError(f"ent_coef: must be a finite number >= 0, got {self.ent_coef!r}")
        check_weights(self.reward, self.reward_kwargs)
        for key in ("learning_rate", "gamma", "gae_lambda", "clip_range"):
            value = getattr(self, key)
            if not (isinstance(value, (int, float)) and 0 < value <= 1):
                raise ConfigError(f"{key}: must be in (0, 1], got {value!r}")

    @property
    def rollout_steps(self) -> int:
        """PPO's ``n_steps`` (per environment per update)."""
        if self.n_steps is not None:
            return self.n_steps
        return min(1024, max(32, self.steps // (4 * self.n_envs)))

    @property
    def shielded(self) -> bool:
        return self.shield != "none"


def _span(split: SeedSplit) -> str:
    return f"{split.first}-{split.last}"


def _check_seeds(field_name: str, split: object) -> None:
    """Raise ConfigError unless ``split`` is a range of train world seeds (never the test split's)."""
    if not isinstance(split, SeedSplit):
        raise ConfigError(f"{field_name}: must be a SeedSplit, got {split!r}")
    if split.overlaps(TEST):
        raise ConfigError(
            f"{field_name}: world seeds {_span(split)} reach into the test split ({_span(TEST)}), which "
            f"only the benchmark flies; train and select on the train split ({_span(TRAIN)})"
        )
    if not split.within(TRAIN):
        raise ConfigError(
            f"{field_name}: world seeds {_span(split)} lie outside the train split ({_span(TRAIN)})"
        )


def make_env_fn(config: TrainConfig, rank: int, selection: bool = False):
    """A picklable thunk building training environment ``rank`` (for the vectorised env), or with
    ``selection`` the environment of checkpoint selection (held-out seeds, the selection flag in
    ``info["is_success"]``)."""
    return _EnvFactory(
        config.worlds,
        config.shield,
        config.max_episode_steps,
        config.reward,
        dict(config.reward_kwargs),
        config.select_seeds if selection else config.train_seeds,
        SELECT_METRIC[config.reward] if selection else None,
    )


class _EnvFactory:
    """Builds one training environment; a class (not a closure) so subprocesses can unpickle it."""

    def __init__(
        self,
        worlds: tuple[str, ...],
        shield: str,
        max_steps: int,
        reward: str,
        reward_kwargs: dict,
        seeds: SeedSplit,
        success: str | None,
    ) -> None:
        self.worlds, self.shield, self.max_steps = worlds, shield, max_steps
        self.reward, self.reward_kwargs = reward, reward_kwargs
        self.seeds, self.success = seeds, success

    def __call__(self):
        import torch
        from stable_baselines3.common.monitor import Monitor

        from agents.training.monitor import EpisodeRecorder
        from agents.training.rewards import wrap_reward
        from agents.training.world_mix import make_world_mix

        torch.set_num_threads(1)
        env = make_world_mix(self.worlds, self.shield, self.max_steps, self.seeds)
        env = wrap_reward(env, self.reward, shielded=self.shield != "none", **self.reward_kwargs)
        # SB3's Monitor (return, length, time: what SB3's logger reports as rollout/ep_rew_mean)
        # outside our recorder of what it cannot keep (collisions, clearance, speed, overrides).
        return Monitor(EpisodeRecorder(env, success=self.success))


def build_model(config: TrainConfig, env):
    """The PPO model of ``config`` on the vectorised ``env``."""
    from stable_baselines3 import PPO

    from agents.learned import SymlogFeatures

    arch = list(config.net_arch)
    n_steps = config.rollout_steps
    batch = min(config.batch_size, n_steps * config.n_envs)
    if config.init:
        # Warm start: the saved policy and value networks, this config's hyperparameters and seed.
        from agents.learned import load_model

        load_model(config.init)  # validates the file with a readable error
        hyper = {
            "n_steps": n_steps,
            "batch_size": batch,
            "n_epochs": config.n_epochs,
            "learning_rate": config.learning_rate,
            "gamma": config.gamma,
            "gae_lambda": config.gae_lambda,
            "clip_range": config.clip_range,
            "ent_coef": config.ent_coef,
        }
        model = PPO.load(config.init, env=env, device="cpu", custom_objects=hyper)
        model.set_random_seed(config.seed)
        model.num_timesteps = 0
        return model
    return PPO(
        "MlpPolicy",
        env,
        n_steps=n_steps,
        batch_size=batch,
        n_epochs=config.n_epochs,
        learning_rate=config.learning_rate,
        gamma=config.gamma,
        gae_lambda=config.gae_lambda,
        clip_range=config.clip_range,
        ent_coef=config.ent_coef,
        seed=config.seed,
        device="cpu",
        verbose=0,
        policy_kwargs={
            "net_arch": {"pi": arch, "vf": arch},
            "features_extractor_class": SymlogFeatures,
            "log_std_init": config.log_std_init,
        },
    )


def _vec_env(config: TrainConfig):
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    fns = [make_env_fn(config, i) for i in range(config.n_envs)]
    if config.vec_env == "subproc" and config.n_envs > 1:
        return SubprocVecEnv(fns, start_method="forkserver")
    return DummyVecEnv(fns)


def train(config: TrainConfig) -> dict[str, Any]:
    """Run ``config``; return the record also written to ``<out>/<name>.json``.

    The record holds the config, the training time and speed, the model file and its size, the
    curve files, the checkpoint selection and, per evaluation shield, the
    :func:`~agents.training.evaluate.summarize` numbers and
    :func:`~agents.training.evaluate.describe_impacts`.
    """
    import shutil

    import torch
    from stable_baselines3.common.callbacks import CallbackList

    from agents.learned import MODE_ATTRIBUTE
    from agents.training.curves import curve_table, plot_curves, write_curve
    from agents.training.monitor import CurveCallback

    out = Path(config.out)
    out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(1)
    env = _vec_env(config)
    select = None
    try:
        model = build_model(config, env)
        # Saved with every checkpoint and the model: how the pilot acts by default.
        setattr(model, MODE_ATTRIBUTE, config.act == "mean")
        callback = CurveCallback(config.steps, progress_bar=config.progress_bar)
        callbacks = [callback]
        if config.select_every:
            select = _selection_callback(config, out)
            callbacks.append(select)
        t0 = time.perf_counter()
        model.learn(total_timesteps=config.steps, callback=CallbackList(callbacks), reset_num_timesteps=True)
        train_time = time.perf_counter() - t0
        steps_done = int(model.num_timesteps)
    finally:
        env.close()
        if select is not None:
            select.eval_env.close()

    model_path = out / f"{config.name}.zip"
    model.save(model_path, include=[MODE_ATTRIBUTE])
    selection = None
    if select is not None:
        keep = select.callback
        selection = keep.record()
        selection.update(
            final_steps=steps_done,
            seeds=[config.select_seeds.first, config.select_seeds.last],
            seed=SELECT_SEED,
            every=config.select_every,
            worlds=list(config.worlds),
            train_seeds=_span(config.train_seeds),
        )
        if keep.best_path is not None:
            shutil.copyfile(keep.best_path, model_path)
    curve_csv = write_curve(callback.rows, out / f"{config.name}-curve.csv")
    label = f"{config.reward}, shield {config.shield}"
    curve_png = plot_curves(
        {label: callback.rows},
        out / f"{config.name}-curve.png",
        title=f"{config.name}: {label}",
        marks=[selection["chosen_steps"]] if selection and selection["chosen_steps"] else (),
    )

    record: dict[str, Any] = {
        "name": config.name,
        "config": _jsonable(asdict(config)),
        "command": config.command,
        "train_time_s": train_time,
        "timesteps": steps_done,
        "steps_per_s": steps_done / train_time if train_time > 0 else math.nan,
        "train_episodes": len(callback.rows),
        "train_collision_episodes": int(sum(bool(r["collision"]) for r in callback.rows)),
        "train_world_seeds": _seen_seeds(callback.rows),
        "model_file": model_path.name,
        "model_bytes": model_path.stat().st_size,
        "curve_csv": curve_csv.name,
        "curve_png": curve_png.name,
        "versions": _versions(),
        "curve_table": curve_table(callback.rows),
        "selection": selection,
        "evaluation": {},
        "baselines": {},
        "notes": config.notes,
    }
    # Saved before evaluating, so an evaluation that fails can be redone without training again.
    record_path(config).write_text(json.dumps(_jsonable(record), indent=2) + "\n")
    return finish(record, config)


def _selection_callback(config: TrainConfig, out: Path):
    """SB3's ``EvalCallback`` on the held-out seeds, with :class:`~agents.training.monitor.KeepBest`."""
    from stable_baselines3.common.callbacks import EvalCallback
    from stable_baselines3.common.vec_env import DummyVecEnv

    from agents.training.monitor import KeepBest

    folder = out / f"{config.name}-checkpoints"
    folder.mkdir(exist_ok=True)
    for stale in folder.glob("*.zip"):  # a previous run's must not join this run's selection
        stale.unlink()
    # One env, re-seeded before every evaluation: each checkpoint flies the same episodes.
    eval_env = DummyVecEnv([make_env_fn(config, 0, selection=True)])
    keep = KeepBest(eval_env, SELECT_SEED, folder, metric=SELECT_METRIC[config.reward])
    # SB3 counts calls, one per vectorised step of n_envs env steps.
    return EvalCallback(
        eval_env,
        callback_after_eval=keep,
        n_eval_episodes=config.select_episodes,
        eval_freq=max(1, config.select_every // config.n_envs),
        log_path=str(folder),
        deterministic=config.act == "mean",
        verbose=0,
    )


def _seen_seeds(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """The range of world seeds the training episodes flew, per world (for the record)."""
    seen: dict[str, list[int]] = {}
    for r in rows:
        if r.get("world_seed") is not None:
            seen.setdefault(str(r.get("world_name")), []).append(int(r["world_seed"]))
    return {w: {"episodes": len(s), "min": min(s), "max": max(s)} for w, s in sorted(seen.items())}


def record_path(config: TrainConfig) -> Path:
    """Where the run's record goes: ``<out>/<name>.json``."""
    return Path(config.out) / f"{config.name}.json"


def finish(record: dict[str, Any], config: TrainConfig) -> dict[str, Any]:
    """Evaluate the saved model (and the baselines) as ``config`` says; write the record and the card.

    Evaluation settings, baselines and notes come from ``config``; what training measured comes
    from ``record``.
    """
    from agents.training.card import write_card

    record = dict(record)
    record["notes"] = config.notes or record.get("notes", "")
    if config.eval_episodes:
        model_path = Path(config.out) / record["model_file"]
        record["evaluation"], record["baselines"] = evaluate_all(model_path, config)
        record["evaluated_with"] = _versions()
        record["config"] = {
            **record["config"],
            "eval_episodes": config.eval_episodes,
            "eval_shields": _jsonable(config.eval_shields),
            "baselines": list(config.baselines),
        }
    record_path(config).write_text(json.dumps(_jsonable(record), indent=2) + "\n")
    write_card(record, Path(config.out) / f"{config.name}.md")
    return record


def evaluate_only(config: TrainConfig) -> dict[str, Any]:
    """Redo the evaluation and the card of a finished run from its record (no training).

    Raises
    ------
    ConfigError
        If ``<out>/<name>.json`` (written when training ended) is missing.
    """
    path = record_path(config)
    if not path.is_file():
        raise ConfigError(f"out: no training record {path}; train first (without --eval-only)")
    return finish(json.loads(path.read_text()), config)


def evaluate_all(model_path: Path, config: TrainConfig) -> tuple[dict[str, Any], dict[str, Any]]:
    """Evaluate the saved model, and the config's baseline pilots, against each evaluation shield.

    Each pilot flies test world seeds 0 ... ``eval_episodes - 1`` of every world in
    ``config.worlds`` (``split="test"``: worlds neither training nor selection saw), pooled.

    Returns ``(evaluation, baselines)``: ``evaluation[shield] = {"mode": ..., "summary": ...,
    "impacts": ..., "by_world": {...}, "other": {...}}`` for the model as it acts by default
    (``mode`` ``"mean"`` or ``"sample"``) and, under ``other``, the same for the other mode; and
    ``baselines["<pilot> / <shield>"]`` (a summary with its ``impacts``) for the other pilots, all
    flown on the same seeds (one environment per shield and world, reused across pilots).
    """
    from agents import make_pilot
    from agents.learned import load_pilot
    from agents.training.evaluate import describe_impacts, evaluate, make_eval_env, summarize

    pilot = load_pilot(model_path)
    other = load_pilot(model_path, deterministic=not pilot.deterministic)
    flyers = {"model": pilot, "other": other, **{b: make_pilot(b) for b in config.baselines}}
    evaluation: dict[str, Any] = {}
    baselines: dict[str, Any] = {}
    for shield in config.eval_shields or (config.shield,):
        rows: dict[str, list[dict[str, Any]]] = {key: [] for key in flyers}
        by_world: dict[str, dict[str, Any]] = {key: {} for key in flyers}
        for world in config.worlds:
            env = make_eval_env(world, shield, config.max_episode_steps, split="test")
            try:
                for key, flyer in flyers.items():
                    summary, flown = evaluate(
                        flyer, episodes=config.eval_episodes, max_steps=config.max_episode_steps, env=env
                    )
                    rows[key] += [{**r, "world": world} for r in flown]
                    by_world[key][world] = summary
            finally:
                env.close()

        result = {
            key: {
                "summary": summarize(rows[key]),
                "impacts": describe_impacts(rows[key]),
                "by_world": by_world[key],
            }
            for key in flyers
        }
        evaluation[shield] = {"mode": _mode(pilot), **result["model"]}
        evaluation[shield]["other"] = {"mode": _mode(other), **result["other"]}
        for baseline in config.baselines:
            r = result[baseline]
            baselines[f"{baseline} / {shield}"] = {**r["summary"], "impacts": r["impacts"]}
    return evaluation, baselines


def _mode(pilot) -> str:
    return "mean" if pilot.deterministic else "sample"


def _versions() -> dict[str, str]:
    import gymnasium
    import stable_baselines3
    import torch

    out = {
        "python": platform.python_version(),
        "torch": torch.__version__,
        "stable_baselines3": stable_baselines3.__version__,
        "gymnasium": gymnasium.__version__,
    }
    commit = _git_commit()
    if commit:
        out["code"] = commit
    return out


def _git_commit() -> str | None:
    """The checkout's commit (``+local changes`` when the packages differ from it), or None."""
    import subprocess

    root = Path(__file__).resolve().parents[2]
    try:
        head = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"],
            cwd=root,
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout.strip()
        packages = ["safeteleop_gym", "shields", "agents"]
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--", *packages],
            cwd=root,
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return f"git {head}" + (" + local changes" if dirty else "")


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if hasattr(x, "item"):
        return _jsonable(x.item())
    return x
