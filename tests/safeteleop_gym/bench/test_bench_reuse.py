"""An episode's row depends on its spec only: the env and pilot a process reuses between episodes
carry nothing from one episode into the next."""

from __future__ import annotations

from safeteleop_gym.bench.episode import close_cached, run_episode
from safeteleop_gym.bench.matrix import EpisodeSpec

TIMING = {"wall_time_s", "cpu_time_s"}


def _outcome(row: dict) -> dict:
    assert row["error"] is None, row["error"]
    return {k: v for k, v in row.items() if k not in TIMING}


def test_reused_env_and_pilot_fly_the_episode_a_fresh_process_flies() -> None:
    specs = [
        EpisodeSpec(pilot, "fastslam-guard", world, "none", seed, 200, split="train")
        for world in ("forest", "clutter")
        for pilot in ("human-model", "waypoint")
        for seed in (7001, 7002)
    ]
    fresh = [_outcome(run_episode(spec, reuse=False)) for spec in specs]
    try:  # the reverse order: each episode follows a different one than before, on the same objects
        reused = [_outcome(run_episode(spec, reuse=True)) for spec in reversed(specs)][::-1]
    finally:
        close_cached()
    for spec, a, b in zip(specs, fresh, reused, strict=True):
        assert a == b, f"{spec.key}: {[k for k in a if a[k] != b.get(k)]}"
