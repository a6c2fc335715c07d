"""The numbers and figures the README and the docs quote are the report's (``safeteleop report``).

Every quoted result sits in a marker (``safeteleop_gym/report/markdown.py``); this test renders
each marker from ``docs/results/<part>.json`` and fails on any difference, so a number edited by
hand, or a result regenerated without its docs, is caught. It also checks that every result file
and every figure the docs include from a part carry the stamp of the run that made them.
"""

from __future__ import annotations

import re

import pytest
from conftest import REPO_ROOT

from safeteleop_gym.report import markdown, provenance, results
from safeteleop_gym.report.cli import doc_files
from safeteleop_gym.report.part import all_blocks, get_part, part_names
from safeteleop_gym.reproduce._common import jsonable

RESULTS = REPO_ROOT / results.RESULTS_DIR
FOUND = results.read_all(RESULTS, part_names())
DOCS = doc_files(REPO_ROOT)
QUOTED = set().union(*(markdown.parts_quoted(p.read_text(encoding="utf-8")) for p in DOCS))


def test_every_quoted_number_is_what_the_report_produced():
    mismatches = markdown.check(DOCS, FOUND, all_blocks(), REPO_ROOT)
    listing = "\n".join(str(m) for m in mismatches)
    assert not mismatches, f"run `safeteleop report` (or fix the marker):\n{listing}"


def test_the_docs_quote_the_report():
    for part in (
        "scenario1",
        "scenario2",
        "real-world",
        "table1",
        "table1-hand-placed",
        "threat-model",
        "shields",
        "headline",
        "px4-margin",
        "adversary",
    ):
        assert part in QUOTED, f"no doc quotes the report part {part!r}"
    readme = (REPO_ROOT / "README.md").read_text(encoding="utf-8")
    assert "<!-- report: headline.readme -->" in readme


@pytest.mark.parametrize("part", sorted(FOUND))
def test_every_result_is_stamped(part):
    doc = FOUND[part]
    stamp = doc["stamp"]
    assert doc["part"] == part and doc["settings"] == jsonable(get_part(part).settings(quick=False))
    assert re.match(r"[0-9a-f]{7,}", stamp["code_version"])
    assert re.fullmatch(r"[0-9a-f]{64}", stamp["source_sha256"])
    assert stamp["models"] and all(re.fullmatch(r"[0-9a-f]{64}", h) for h in stamp["models"].values())
    # Timings depend on the machine: each result says which, and how loaded it was.
    assert stamp["machine"]["cpus"] >= 1 and len(stamp["machine"]["load_average"]) == 3
    assert doc["timing"]["wall_s"] >= 0 and doc["timing"]["cpu_s"] >= 0


def _included_figures() -> dict[str, str]:
    """``{figure file: part}`` for every figure a doc includes that a part the docs quote writes."""
    owner = {name: p for p in part_names() if p in QUOTED for name in get_part(p).figures}
    out = {}
    for doc in DOCS:
        for name in re.findall(r"\]\((?:docs/)?figures/([\w.-]+\.png)\)", doc.read_text(encoding="utf-8")):
            if name in owner:
                out[name] = owner[name]
    return out


@pytest.mark.parametrize("figure, part", sorted(_included_figures().items()))
def test_every_included_figure_comes_from_its_part_run(figure, part):
    stamp = provenance.png_stamp(REPO_ROOT / "docs" / "figures" / figure)
    assert stamp is not None, (
        f"docs/figures/{figure} has no report stamp: run `safeteleop report --only {part}`"
    )
    assert part in FOUND, f"docs/figures/{figure} is quoted but docs/results/{part}.json is missing"
    assert stamp["part"] == part
    assert stamp["source_sha256"] == FOUND[part]["stamp"]["source_sha256"]
