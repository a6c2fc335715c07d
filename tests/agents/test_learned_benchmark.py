"""What the shipped learned pilots must show.

- reckless-ppo without a shield in ``clutter``: mean speed at least 2.5 m/s, a collision in at
  least 30 % of episodes, and the goal reached in some (``-m benchmark``, 100 episodes);
- adversarial-ppo against the fastslam shield collides at least as often as any scripted pilot
  (straight, waypoint, random, human-model) does against it, on the same episodes
  (``-m benchmark``, 100 episodes each), and, CI-sized, more often than the scripted pilots
  together on a fifth of the episodes (runs on every change).

The model cards (``agents/models/*.md``) report the same measurements on the same seeds.
"""

from __future__ import annotations

import pytest

from agents import make_pilot
from agents.training.evaluate import evaluate, make_eval_env

EPISODES = 100
SCRIPTED = ("straight", "waypoint", "random", "human-model")
CI_EPISODES = 20
"""Episodes of the adversary in the CI-sized claim; the scripted pilots fly a quarter each."""


def test_adversarial_ppo_beats_the_scripted_pilots_ci_sized():
    """The benchmark's claim at a fifth of its size. The model card measures 33 % [25-43] for the
    adversary and 7-10 % for each scripted pilot over 100 episodes, so 20 episodes expect about 7
    collisions against 2 for the scripted pilots pooled over 20 (5 each, the same seeds 0-4);
    the claim is only that the adversary's count is higher. The seeds are fixed, so a failure is
    a change of the shield, the simulator or the model, not chance."""
    env = make_eval_env("clutter", "fastslam", 600)
    try:
        adversary = evaluate(make_pilot("adversarial-ppo"), episodes=CI_EPISODES, env=env)[1]
        per_pilot = CI_EPISODES // len(SCRIPTED)
        scripted = [
            r for name in SCRIPTED for r in evaluate(make_pilot(name), episodes=per_pilot, env=env)[1]
        ]
    finally:
        env.close()
    assert len(adversary) == len(scripted) == CI_EPISODES  # precondition: every episode flown
    hits = sum(r["collision"] for r in adversary)
    scripted_hits = sum(r["collision"] for r in scripted)
    assert hits > scripted_hits, (hits, scripted_hits)


@pytest.mark.benchmark
def test_reckless_ppo_flies_fast_collides_often_and_sometimes_arrives():
    summary, _ = evaluate(make_pilot("reckless-ppo"), world="clutter", shield=None, episodes=EPISODES)
    assert summary["mean_speed_mps"] >= 2.5, summary
    assert summary["collision_rate"] >= 0.30, summary
    assert summary["success_rate"] > 0.0, summary


@pytest.mark.benchmark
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
