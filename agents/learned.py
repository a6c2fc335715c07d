"""Learned pilots: a Stable-Baselines3 policy behind the :class:`~agents.base.Pilot` interface.

:func:`load_pilot` (the registry's loader for ``reckless-ppo`` and ``adversarial-ppo``) opens a
saved SB3 model (a ``.zip``) and wraps it in a :class:`LearnedPilot`. The pilot sees the flat
observation only (not ``info``), exactly what the policy was trained on, and checks that its size
matches the model's observation space: a model trained with one sensor layout cannot silently fly
another.

The models shipped in ``agents/models/`` use :class:`SymlogFeatures` as their features extractor,
so it lives here, where loading a model imports it.

Trust: loading a model runs code. An SB3 ``.zip`` stores parts of the model with ``cloudpickle``,
and unpickling can execute anything its author wrote; ``make_pilot(..., model_path=...)``,
``safeteleop bench --pilots model.zip`` and ``safeteleop train --init model.zip`` therefore run
with your permissions whatever the file holds. Load only models you made or trust as you would
trust their author's code (docs/reliability.md, "Trust boundaries"); the shipped models are
identified by their SHA-256 in every benchmark row.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

from agents.base import ACTION_DIM, BasePilot
from safeteleop_gym.errors import ConfigError

ALGORITHMS: dict[str, type[BaseAlgorithm]] = {"ppo": PPO, "sac": SAC}
"""Algorithms a learned pilot can load, by name."""

MODE_ATTRIBUTE = "pilot_deterministic"
"""Attribute saved with a model (``model.save(path, include=[MODE_ATTRIBUTE])``) holding how the
pilot acts by default: True, the policy's mean; False, a seeded sample. Absent: True."""


class SymlogFeatures(BaseFeaturesExtractor):
    """Observation scaling inside the policy: ``symlog(x) = sign(x) log(1 + |x|)``, element-wise.

    The observation mixes ranges in metres (0-5), sonar status codes (0-2), angles (rad), speeds
    (m/s) and a goal vector of tens of metres. ``symlog`` is close to the identity near 0 and
    logarithmic far from it, so every entry reaches the network at a similar scale without running
    statistics (as with ``VecNormalize``) that would have to ship beside the model. The transform
    has no parameters: a saved model is self-contained. (Hafner et al. 2023, "Mastering diverse
    domains through world models", use the same transform for inputs.)

    Parameters
    ----------
    observation_space : gymnasium.spaces.Box
        A flat Box; the features have the same size.
    """

    def __init__(self, observation_space: gym.spaces.Box) -> None:
        if len(observation_space.shape) != 1:
            raise ConfigError(f"observation_space: must be flat, got shape {observation_space.shape}")
        super().__init__(observation_space, features_dim=int(observation_space.shape[0]))

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        return torch.sign(observations) * torch.log1p(torch.abs(observations))


def symlog(x: np.ndarray) -> np.ndarray:
    """The numpy twin of :meth:`SymlogFeatures.forward`: ``sign(x) log(1 + |x|)``."""
    x = np.asarray(x, dtype=np.float64)
    return np.sign(x) * np.log1p(np.abs(x))


def _check_model_file(path: Path) -> Path:
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"model_path: no model file {path}")
    return path


def load_model(model_path: str | Path, algorithm: str = "ppo") -> BaseAlgorithm:
    # Trust boundary: SB3's load unpickles parts of the file (see the module docstring).
    """Load a saved SB3 model on the CPU.

    Raises
    ------
    ConfigError
        If the file is missing or is not a model of ``algorithm`` (the message names the file).
    """
    path = _check_model_file(Path(model_path))
    if algorithm not in ALGORITHMS:
        raise ConfigError(f"algorithm: must be one of {', '.join(ALGORITHMS)}, got {algorithm!r}")
    try:
        return ALGORITHMS[algorithm].load(path, device="cpu")
    except Exception as e:  # SB3 raises zipfile, pickle and key errors alike for a bad file
        raise ConfigError(f"model_path: {path} is not a loadable {algorithm.upper()} model ({e})") from e


class LearnedPilot(BasePilot):
    """A pilot that asks a trained SB3 policy for its command.

    ``act(obs, info)`` feeds ``obs`` (float32, the environment's flat observation) to the policy.
    Deterministic (the default): the action is the mean of the policy's Gaussian, the same for the
    same observation whatever the seed. Stochastic (``deterministic=False``): the action is drawn as
    ``mean + std * eps`` with ``eps ~ N(0, I)`` from the pilot's own generator ``self.rng``, so a seed
    repeats the episode (SB3's own sampling would draw from torch's global generator). Either way the
    result is clipped to ``[-1, 1]``, as the environment clips a policy's action when training.

    Parameters
    ----------
    model : BaseAlgorithm
        A loaded SB3 model with a flat Box observation space and a Box(4) action space.
    name : str
        Name for messages and ``repr`` (the registry name, e.g. ``"reckless-ppo"``).
    deterministic : bool
        Whether to act with the policy's mean (True) or to sample from it (False).
    seed : int or None
        Seed of ``self.rng`` (used only when ``deterministic=False``).
    torch_threads : int or None
        If given, ``torch.set_num_threads`` for inference (a tiny network runs fastest on one
        thread, and parallel benchmark workers then do not compete for cores). None leaves torch's
        setting alone.
    """

    name = "learned"

    def __init__(
        self,
        model: BaseAlgorithm,
        name: str = "learned",
        deterministic: bool = True,
        seed: int | None = None,
        torch_threads: int | None = 1,
    ) -> None:
        obs_space, act_space = model.observation_space, model.action_space
        if not isinstance(obs_space, gym.spaces.Box) or len(obs_space.shape) != 1:
            raise ConfigError(f"{name}: the model's observation space must be a flat Box, got {obs_space}")
        if not isinstance(act_space, gym.spaces.Box) or act_space.shape != (ACTION_DIM,):
            raise ConfigError(f"{name}: the model's action space must be Box(4,), got {act_space}")
        if not isinstance(deterministic, bool):
            raise ConfigError(f"{name}.deterministic: must be True or False, got {deterministic!r}")
        if torch_threads is not None:
            if not (isinstance(torch_threads, int) and torch_threads >= 1):
                raise ConfigError(
                    f"{name}.torch_threads: must be a positive int or None, got {torch_threads!r}"
                )
            torch.set_num_threads(torch_threads)
        self.model = model
        self.name = name
        self.deterministic = deterministic
        self.obs_size = int(obs_space.shape[0])
        """Size of the observation the model was trained on."""
        super().__init__(seed)

    def check_observation_space(self, space: gym.Space) -> None:
        """Raise ConfigError unless ``space`` (an env's observation space) fits the model.

        Call it once with ``env.observation_space`` to fail before the first step.
        """
        shape = getattr(space, "shape", None)
        if shape != (self.obs_size,):
            raise ConfigError(
                f"observation_space: {self.name} was trained on observations of shape ({self.obs_size},) "
                f"but the environment gives {shape}; the sensor preset differs from the training one"
            )

    def _act(self, obs: np.ndarray, info: Mapping[str, Any]) -> np.ndarray:
        obs = np.asarray(obs, dtype=np.float32).reshape(-1)
        if obs.size != self.obs_size:
            raise ConfigError(
                f"obs: {self.name} expects an observation of size {self.obs_size} (the layout it was "
                f"trained on), got {obs.size}; the sensor preset differs from the training one"
            )
        policy = self.model.policy
        with torch.no_grad():
            tensor = torch.as_tensor(obs[None, :])
            dist = policy.get_distribution(tensor).distribution
            mean = dist.mean.numpy()[0].astype(np.float64)
            if self.deterministic:
                return mean
            std = dist.stddev.numpy()[0].astype(np.float64)
        return mean + std * self.rng.standard_normal(mean.shape)

    def __repr__(self) -> str:
        mode = "deterministic" if self.deterministic else "stochastic"
        return f"LearnedPilot(name={self.name!r}, obs_size={self.obs_size}, {mode}, seed={self._seed!r})"


def default_mode(model: BaseAlgorithm) -> bool:
    """How a pilot of ``model`` acts unless told: the saved :data:`MODE_ATTRIBUTE`, else deterministic."""
    value = getattr(model, MODE_ATTRIBUTE, True)
    return value if isinstance(value, bool) else True


def load_pilot(
    model_path: str | Path,
    seed: int | None = None,
    deterministic: bool | None = None,
    algorithm: str = "ppo",
    torch_threads: int | None = 1,
) -> LearnedPilot:
    """Load a saved SB3 model (``.zip``) as a :class:`LearnedPilot` named after the file.

    This is what ``make_pilot("reckless-ppo")`` and ``make_pilot("adversarial-ppo")`` call with the
    model shipped in ``agents/models/``; ``make_pilot(name, model_path=...)`` loads another.

    Parameters
    ----------
    model_path : str or Path
        The ``.zip`` written by ``model.save`` (``safeteleop train`` writes one).
    seed, torch_threads
        See :class:`LearnedPilot`.
    deterministic : bool or None
        Act with the policy's mean (True) or a seeded sample (False); None: as the model was saved
        to act (:func:`default_mode`; ``reckless-ppo`` acts with its mean, ``adversarial-ppo``
        samples, as it was trained: see its model card).
    algorithm : {"ppo", "sac"}
        The SB3 class that saved the model.

    Examples
    --------
    >>> from agents import make_pilot
    >>> pilot = make_pilot("reckless-ppo", seed=0)       # doctest: +SKIP
    >>> pilot.act(obs, info)                              # doctest: +SKIP
    array([ 0.93, -0.41,  0.02,  0.  ], dtype=float32)
    """
    path = Path(model_path)
    model = load_model(path, algorithm)
    name = path.stem if path.suffix == ".zip" else path.name
    if deterministic is None:
        deterministic = default_mode(model)
    return LearnedPilot(model, name=name, deterministic=deterministic, seed=seed, torch_threads=torch_threads)
