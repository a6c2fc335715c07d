"""The learned pilots shipped in ``agents/models/``: each name with its model file and what it learned.

Their loader, :func:`agents.learned.load_pilot` (Stable-Baselines3 and torch), is imported only when
one of them is made.
"""

from agents.registry import register_pilot

register_pilot(
    "reckless-ppo",
    "agents.learned:load_pilot",
    "PPO rewarded for speed, not penalised for collisions",
    model_file="reckless-ppo.zip",
)
register_pilot(
    "adversarial-ppo",
    "agents.learned:load_pilot",
    "PPO rewarded for collisions against fastslam",
    model_file="adversarial-ppo.zip",
)
