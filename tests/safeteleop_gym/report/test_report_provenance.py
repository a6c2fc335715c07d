"""Provenance: what the source hash covers, the stamp's fields, stamps inside PNG files."""

from __future__ import annotations

import re

from safeteleop_gym.report import provenance


def _tree(root):
    for rel, text in {
        "safeteleop_gym/env.py": "x = 1\n",
        "safeteleop_gym/report/markdown.py": "# rendering only\n",
        "safeteleop_gym/report/parts/exp.py": "# runs the measuring code, reduces its output\n",
        "shields/s.py": "y = 2\n",
        "agents/models/p.zip": "model",
        "docs/page.md": "1.21 m\n",
        "pyproject.toml": "[project]\n",
    }.items():
        path = root / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)


def test_the_source_hash_follows_the_measuring_code_only(tmp_path):
    _tree(tmp_path)
    before = provenance.source_sha256(tmp_path)
    assert re.fullmatch(r"[0-9a-f]{64}", before)
    (tmp_path / "docs" / "page.md").write_text("1.45 m\n")  # regenerated docs
    (tmp_path / "safeteleop_gym" / "report" / "markdown.py").write_text("# another table layout\n")
    (tmp_path / "safeteleop_gym" / "report" / "parts" / "exp.py").write_text("# another table\n")
    assert provenance.source_sha256(tmp_path) == before
    (tmp_path / "shields" / "s.py").write_text("y = 3\n")  # a shield changed: every result is stale
    changed = provenance.source_sha256(tmp_path)
    assert changed != before
    (tmp_path / "agents" / "models" / "p.zip").write_text("retrained")
    assert provenance.source_sha256(tmp_path) != changed
    names = [p.relative_to(tmp_path).as_posix() for p in provenance.source_files(tmp_path)]
    assert names == ["agents/models/p.zip", "pyproject.toml", "safeteleop_gym/env.py", "shields/s.py"]


def test_the_stamp_names_code_models_and_machine():
    stamp = provenance.stamp()
    assert stamp["code_version"] == "unknown" or re.match(r"[0-9a-f]{7,}", stamp["code_version"])
    assert stamp["source_sha256"] == provenance.source_sha256()
    shipped = sorted(p.name for p in provenance.MODELS_DIR.glob("*.zip"))
    assert sorted(stamp["models"]) == shipped and shipped  # the learned pilots ship
    assert all(re.fullmatch(r"[0-9a-f]{64}", h) for h in stamp["models"].values())
    machine = stamp["machine"]
    assert machine["cpus"] >= 1 and len(machine["load_average"]) == 3
    line = provenance.short(stamp)
    assert line.startswith(f"code {stamp['code_version']}") and all(n.split(".")[0] in line for n in shipped)


def test_a_png_carries_its_stamp(tmp_path):
    from PIL import Image

    path = tmp_path / "figure.png"
    Image.new("RGB", (4, 4), "white").save(path)
    assert provenance.png_stamp(path) is None
    provenance.stamp_png(path, {"part": "x", "code_version": "abc"})
    provenance.stamp_png(path, {"part": "x", "code_version": "def"})  # a second stamp replaces the first
    assert provenance.png_stamp(path) == {"part": "x", "code_version": "def"}
    with Image.open(path) as image:
        assert image.size == (4, 4)
