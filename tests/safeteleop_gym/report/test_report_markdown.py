"""Markers that quote results in Markdown: filled in from the results, and checked against them."""

from __future__ import annotations

import pytest

from safeteleop_gym.errors import ConfigError
from safeteleop_gym.report import markdown
from safeteleop_gym.stats import share, spread

RESULTS = {
    "exp": {
        "values": {
            "stop": spread([1.2, 1.5, 2.0, None]),
            "rate": 0.25,
            "count": 3,
            "rows": [{"x": 1.0}, {"x": 2.5}],
            "ok": True,
        }
    }
}


def table(results):
    return "| x |\n|---|\n" + "\n".join(f"| {r['x']:g} |" for r in results["exp"]["values"]["rows"])


BLOCKS = {"exp.table": table}


def test_formats():
    stop = RESULTS["exp"]["values"]["stop"]
    assert markdown.format_value(stop, "spread") == "1.50 (1.20–2.00)"
    assert markdown.format_value(stop, "spread:.1f") == "1.5 (1.2–2.0)"
    assert markdown.format_value(stop, "range") == "1.20–2.00"
    assert markdown.format_value(stop, "n") == "3"
    assert markdown.format_value(0.25, ":.0%") == "25%"
    assert markdown.format_value(3) == "3" and markdown.format_value(True) == "yes"
    assert markdown.format_value(None) == "-" and markdown.format_value(float("inf")) == "-"
    assert markdown.format_value(spread([2.0, 2.0]), "range") == "2.00"
    assert markdown.format_value(spread([2.0, 2.0]), "spread") == "2.00 (every seed)"
    assert markdown.spread_text(spread([2.0, 2.0]), "m") == "2.00 m (every seed)"
    assert markdown.spread_text(stop, "m") == "1.50 (1.20–2.00) m" and markdown.spread_text(None) == "-"
    hits = share([True, False, False, False, False, False, False, False, False, False])
    assert markdown.format_value(hits, "share") == "10 % [2–40]"
    assert markdown.format_value(hits, "pct") == "10 %"
    assert markdown.format_value(RESULTS["exp"]["values"]["rows"], "count") == "2"
    with pytest.raises(ConfigError, match="distribution"):
        markdown.format_value(0.5, "spread")
    with pytest.raises(ConfigError, match="needs a share"):
        markdown.format_value(stop, "share")
    with pytest.raises(ConfigError, match="needs a list"):
        markdown.format_value(3, "count")
    with pytest.raises(ConfigError, match="expected"):
        markdown.format_value(0.5, "mean")


def test_lookup_paths_and_errors():
    assert markdown.lookup(RESULTS, "exp.rows.1.x") == 2.5
    assert markdown.lookup(RESULTS, "exp.stop.median") == 1.5
    with pytest.raises(KeyError, match="no results for part 'nope'"):
        markdown.lookup(RESULTS, "nope.x")
    with pytest.raises(KeyError, match="no 'y'"):
        markdown.lookup(RESULTS, "exp.rows.0.y")
    with pytest.raises(KeyError, match="no '7'"):
        markdown.lookup(RESULTS, "exp.rows.7")


DOC = """# A page

Stops at <!-- value: exp.stop spread -->9.99 (1–2)<!-- /value --> m, in
<!-- value: exp.rate :.0% -->25%<!-- /value --> of flights.

<!-- report: exp.table -->
| stale |
<!-- /report -->

A number typed by hand, 3.14, is not checked, nor an example in code:
`<!-- value: exp.rate :.0% -->9 %<!-- /value -->`.
"""


def test_check_finds_every_stale_marker_and_fill_repairs_them(tmp_path):
    path = tmp_path / "page.md"
    path.write_text(DOC)
    found = markdown.check([path], RESULTS, BLOCKS, tmp_path)
    assert [(m.file, m.line, m.marker) for m in found] == [
        ("page.md", 3, "value: exp.stop"),
        ("page.md", 6, "report: exp.table"),
    ]
    assert found[0].found == "9.99 (1–2)" and found[0].expected == "1.50 (1.20–2.00)"
    assert "page.md:3: value: exp.stop: the doc has '9.99 (1–2)'" in str(found[0])
    changed = markdown.fill(path, RESULTS, BLOCKS, tmp_path)
    assert len(changed) == 2
    text = path.read_text()
    assert "Stops at <!-- value: exp.stop spread -->1.50 (1.20–2.00)<!-- /value --> m" in text
    assert "<!-- report: exp.table -->\n| x |\n|---|\n| 1 |\n| 2.5 |\n<!-- /report -->" in text
    assert "3.14" in text  # prose outside markers is left alone
    assert markdown.check([path], RESULTS, BLOCKS, tmp_path) == []
    assert markdown.fill(path, RESULTS, BLOCKS, tmp_path) == []


def test_a_changed_result_is_a_mismatch(tmp_path):
    path = tmp_path / "page.md"
    path.write_text(DOC)
    markdown.fill(path, RESULTS, BLOCKS, tmp_path)
    moved = {"exp": {"values": {**RESULTS["exp"]["values"], "rate": 0.3}}}
    [m] = markdown.check([path], moved, BLOCKS, tmp_path)
    assert (m.marker, m.found, m.expected) == ("value: exp.rate", "25%", "30%")


def test_a_marker_without_results_is_reported_and_kept(tmp_path):
    path = tmp_path / "page.md"
    path.write_text(
        "x <!-- value: other.y -->1<!-- /value -->\n<!-- report: other.t -->\nkept\n<!-- /report -->\n"
    )
    blocks = {**BLOCKS, "other.t": lambda r: r["other"]}
    found = markdown.check([path], RESULTS, blocks, tmp_path)
    assert {m.marker for m in found} == {"value: other.y", "report: other.t"}
    assert all("no results for" in m.expected and "'other'" in m.expected for m in found)
    markdown.fill(path, RESULTS, blocks, tmp_path)
    assert "kept" in path.read_text()
    with pytest.raises(ConfigError, match="no such report block"):
        markdown.check([path], {"other": {"values": {"y": 1}}}, BLOCKS, tmp_path)


def test_markers_and_parts_quoted():
    assert markdown.markers(DOC) == ["report: exp.table", "value: exp.stop", "value: exp.rate"]
    assert markdown.parts_quoted(DOC) == {"exp"}


def test_share_and_spread():
    s = share([True, False, False, True])
    assert (s["k"], s["n"], s["share"]) == (2, 4, 0.5) and 0 < s["low"] < 0.5 < s["high"] < 1
    assert share([])["share"] is None
    d = spread([3.0, None, 1.0, float("nan"), 2.0])
    assert (d["n"], d["missing"], d["median"], d["min"], d["max"]) == (3, 2, 2.0, 1.0, 3.0)
    assert d["values"] == [3.0, None, 1.0, None, 2.0]
    assert spread([None])["median"] is None
