"""The ``adversary`` part: the shipped red team on test seeds, every row naming its model and code."""

from __future__ import annotations

from safeteleop_gym.report.part import Where, get_part
from safeteleop_gym.report.provenance import model_hashes
from safeteleop_gym.worlds.splits import TEST


def test_the_adversary_part_flies_test_seeds_and_records_the_model_it_flew(tmp_path):
    part = get_part("adversary")
    values = part.run(part.settings(quick=True), Where(figures=tmp_path, work=tmp_path))
    assert values["episodes"] == 4  # two families x two shields x one seed
    assert values["matrix"]["pilot"] == ["adversarial-ppo"]
    # A replaced model gives other rows: the rows carry the shipped file's hash and the code.
    assert values["model_sha256"] == [model_hashes()["adversarial-ppo.zip"]]
    assert values["code_version"] and all(v.startswith("0.1.0+git.") for v in values["code_version"])
    assert all(seed in TEST for seed in values["world_seeds"])
    results = {"adversary": {"values": values}}
    families = part.blocks["families"](results)
    assert families.splitlines()[0].startswith("| shield | forest (n=1) | clutter (n=1) | all (n=2)")
    assert "| fastslam-guard |" in families and "| none |" in part.blocks["pooled"](results)
