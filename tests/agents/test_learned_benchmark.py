"""What the shipped learned pilots must show.

- reckless-ppo without a shield in ``clutter``: mean speed at least 2.5 m/s, a collision in at
  least 30 % of episodes, and the goal reached in some (``-m benchmark``, 100 episodes);
- adversarial-ppo, the red team retrained against ``fastslam-guard``, on test seeds of every
  family: at most 10 % collisions under the guard (``-m benchmark``, 10 per family, the bench of
  docs/benchmark.md), and, CI-sized, none on each family's first test world while ``px4`` (whose
  collision prevention is horizontal only) lets it through on most of the same flights (runs on
  every change).

The model cards (``agents/models/*.md``) and docs/benchmark.md report the same measurements.
"""

from __future__ import annotations

import pytest

from agents import make_pilot
from agents.training.evaluate import evaluate, make_eval_env
from safeteleop_gym.worlds.families import FAMILIES

EPISODES = 100
ADVERSARY_EPISODES = 10
"""Test worlds per family in the adversary's benchmark claim (docs/benchmark.md flies the same)."""


def _adversary_collisions(shield: str, episodes: int) -> list[bool]:
    """Whether each of ``episodes`` test worlds per family (seeds 0 ...) ended in a collision."""
    out = []
    for family in FAMILIES:
        env = make_eval_env(family, shield, 600, split="test")
        try:
            rows = evaluate(make_pilot("adversarial-ppo"), episodes=episodes, env=env)[1]
        finally:
            env.close()
        out += [bool(r["collision"]) for r in rows]
    return out


def test_adversarial_ppo_is_held_by_the_guard_and_beats_px4_ci_sized():
    """The benchmark's claim at a tenth of its size, on each family's first test world (the bench
    of docs/benchmark.md measured none of its guard flights colliding and most of its px4 flights).
    The seeds are fixed, so a failure is a change of a shield, the simulator or the model."""
    guard = _adversary_collisions("fastslam-guard", 1)
    px4 = _adversary_collisions("px4", 1)
    assert len(guard) == len(px4) == len(FAMILIES)  # precondition: every flight flown
    assert not any(guard), guard
    assert sum(px4) >= 3, px4


@pytest.mark.benchmark
def test_reckless_ppo_flies_fast_collides_often_and_sometimes_arrives():
    summary, _ = evaluate(make_pilot("reckless-ppo"), world="clutter", shield=None, episodes=EPISODES)
    assert summary["mean_speed_mps"] >= 2.5, summary
    assert summary["collision_rate"] >= 0.30, summary
    assert summary["success_rate"] > 0.0, summary


@pytest.mark.benchmark
def test_the_retrained_adversary_collides_in_at_most_a_tenth_of_its_guard_flights():
    flights = _adversary_collisions("fastslam-guard", ADVERSARY_EPISODES)
    assert len(flights) == ADVERSARY_EPISODES * len(FAMILIES)
    assert sum(flights) <= 0.10 * len(flights), sum(flights)
