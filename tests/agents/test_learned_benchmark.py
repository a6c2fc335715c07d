"""What the shipped learned pilots must show (long: run with ``-m benchmark``).

- reckless-ppo without a shield in ``clutter``: mean speed at least 2.5 m/s, a collision in at
  least 30 % of episodes, and the goal reached in some;
- adversarial-ppo against the fastslam shield collides at least as often as any scripted pilot
  (straight, waypoint, random, human-model) does against it, on the same episodes.

The model cards (``agents/models/*.md``) report the same measurements on the same seeds.
"""

from __future__ import annotations

import pytest

from agents import make_pilot
from agents.training.evaluate import evaluate, make_eval_env

EPISODES = 100
SCRIPTED = ("straight", "waypoint", "random", "human-model")

pytestmark = pytest.mark.benchmark


def test_reckless_ppo_flies_fast_collides_often_and_sometimes_arrives():
    summary, _ = evaluate(make_pilot("reckless-ppo"), world="clutter", shield=None, episodes=EPISODES)
    assert summary["mean_speed_mps"] >= 2.5, summary
    assert summary["collision_rate"] >= 0.30, summary
    assert summary["success_rate"] > 0.0, summary


def test_adversarial_ppo_beats_every_scripted_pilot_against_fastslam():
    env = make_eval_env("clutter", "fastslam", 600)
    try:
        rates = {
            name: evaluate(make_pilot(name), episodes=EPISODES, env=env)[0]["collision_rate"]
            for name in ("adversarial-ppo", *SCRIPTED)
        }
    finally:
        env.close()
    worst_scripted = max(rates[n] for n in SCRIPTED)
    assert rates["adversarial-ppo"] >= worst_scripted, rates
