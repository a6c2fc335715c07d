"""``safeteleop perf shield --profile``: the parts of a shielded step (a CI-sized run)."""

from __future__ import annotations

from safeteleop_gym.perf.shield import profile_env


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
    assert 0 < parts["    DecisionBlock.decide"] < shield
    assert "filter_step" in r["text"]
