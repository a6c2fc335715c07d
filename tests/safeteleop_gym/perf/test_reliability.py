"""``safeteleop perf reliability``: a sample of the attack's cases, run the way the script runs them."""

from __future__ import annotations

import pytest

from safeteleop_gym.perf import reliability


@pytest.fixture(scope="module")
def attack(tmp_path_factory):
    return reliability.cases(seed=0, tmp=tmp_path_factory.mktemp("attack"))


def test_the_attack_covers_every_class(attack):
    classes = {cls for cls, _, _ in attack}
    assert classes == {
        "world-fields",
        "world-files",
        "actions",
        "arguments",
        "cli",
        "flight-logs",
        "result-files",
        "files",
    }
    assert len(attack) >= 460


SAMPLE = [
    "start.position = 10**309",
    "16 levels of 2 aliases under start.position",
    "a 46 MB world of 700 000 boxes",
    "a FIFO",
    "a symlink to /dev/zero",
    "clutter 50 + 50 at max_attempts 1e4",
    "shield='fastslam', shield_kwargs={'num_particles': 1000000}",
    "shield='oracle', shield_kwargs={'resolution': 0.01}",
    "faults={'latency': 1000000000000.0}",
    "line 3: frame removed",
    "gzip with a flipped byte",
    '"key" -> "kuy" in one row',
    "bit flip 1 of 30",
    "record= onto the log being replayed, overwrite allowed",
    "bench onto a full disk",
]


@pytest.mark.parametrize("name", SAMPLE)
def test_a_sampled_case_passes(attack, name):
    (case,) = [case for _, desc, case in attack if desc == name]
    result = reliability.run_case(case, limit=5.0)
    assert result["outcome"] in ("accepted", "refused"), result
    assert (
        result.get("rows_lost", 0) == result.get("rows_wrong", 0) == result.get("files_overwritten", 0) == 0
    )


def test_rss_stays_flat_over_failed_makes_and_dropped_envs():
    leak = reliability.leaks(15)
    # Without the fixes each dropped env kept ~36 MB and each failed make ~28 MB of PyBullet client.
    assert leak["failed_make_rss_after_mb"] - leak["failed_make_rss_before_mb"] < 60
    assert leak["unclosed_env_rss_after_mb"] - leak["unclosed_env_rss_before_mb"] < 60
