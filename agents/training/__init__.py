"""Training the learned pilots: reward shaping, PPO runs, learning curves, evaluation and model cards.

- :mod:`.rewards`: the ``reckless``, ``adversarial`` and ``shielded`` reward wrappers;
- :mod:`.train`: :class:`~agents.training.train.TrainConfig` and :func:`~agents.training.train.train`;
- :mod:`.world_mix`: one environment flying several worlds in turn (every family);
- :mod:`.monitor`: per-episode statistics, the progress bar, checkpoint selection;
- :mod:`.curves`: learning-curve CSV and plots; :mod:`.evaluate`: seeded evaluation;
- :mod:`.card`: model cards; :mod:`.cli`: ``safeteleop train``.

Importing this package is light; Stable-Baselines3 and torch load when a run starts.
"""
