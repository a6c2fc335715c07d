"""``safeteleop perf shield --profile``: the parts of a shielded step (a CI-sized run)."""

from __future__ import annotations

from safeteleop_gym.perf.shield import profile_env, step_ratios


def test_profile_splits_the_shielded_step_into_env_shield_and_filter():
    r = profile_env("fastslam", steps=30)
    parts = r["parts"]
    whole = parts["ShieldWrapper.step (the whole shielded step)"]
    env = parts["  QuadrotorEnv.step (the env)"]
    shield = parts["  Shield.step"]
    update = parts["    FastSLAM.update"]
    assert 0 < env < whole and 0 < shield < whole
    assert env + shield <= whole * 1.001
    assert 0 < parts["      filter_step (numba kernel)"] < update < shield
    # The window and the decision block after the update: one kernel call (the Python path, with
    # DecisionBlock.decide, runs only for inputs the kernel leaves to it).
    after = parts["    after the update, one kernel call (window, block)"]
    assert 0 < parts["      window_and_decide (numba kernel)"] < after < shield
    assert "filter_step" in r["text"]


def test_profile_of_the_guard_shows_its_own_parts():
    parts = profile_env("fastslam-guard", steps=30)["parts"]
    shield = parts["  Shield.step"]
    for label in (
        "    VelocityEstimator.update",
        "      EchoHistory.update",
        "    ObstacleMemory.carve",
        "    ObstacleMemory.apply",
        "    VerticalGovernor.observe",
        "      hull volume checks (numba kernel)",
    ):
        assert 0 < parts[label] < shield, label
    assert parts["      EchoHistory.update"] < parts["    FastSLAM.update"]


def test_step_ratios_pair_each_shield_with_the_bare_env_of_its_own_round():
    # The machine runs twice as fast in round 2: paired ratios stay 2 and 3, unpaired they would not.
    rounds = [
        {"none": {"rtf_cpu": 60.0}, "fastslam": {"rtf_cpu": 30.0}, "fastslam-guard": {"rtf_cpu": 20.0}},
        {"none": {"rtf_cpu": 120.0}, "fastslam": {"rtf_cpu": 60.0}, "fastslam-guard": {"rtf_cpu": 40.0}},
    ]
    q = step_ratios(rounds)
    assert set(q) == {"fastslam", "fastslam-guard"}
    assert q["fastslam"]["median"] == q["fastslam"]["min"] == q["fastslam"]["max"] == 2.0
    assert q["fastslam-guard"]["median"] == 3.0 and q["fastslam-guard"]["rounds"] == 2
    assert q["fastslam"]["bare_rtf_cpu_median"] == 90.0
