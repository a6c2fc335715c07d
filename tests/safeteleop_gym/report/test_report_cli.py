"""``safeteleop report``: parts run once, stamped; finished parts are skipped, stale ones rerun."""

from __future__ import annotations

import json

import pytest

from safeteleop_gym.cli import main
from safeteleop_gym.report import provenance
from safeteleop_gym.report.part import PARTS, Part, get_part, part_names, register_part

CALLS: list[dict] = []


def _run(settings, where):
    import matplotlib.pyplot as plt

    CALLS.append(dict(settings))
    fig, ax = plt.subplots(figsize=(1, 1))
    ax.plot([0, 1], [0, settings["k"]])
    fig.savefig(where.figures / "dummy.png")
    plt.close(fig)
    (where.work / "scratch.txt").write_text("resumable work")
    return {"k": settings["k"], "twice": 2 * settings["k"]}


@pytest.fixture
def dummy():
    part = register_part(
        Part(
            name="test-dummy",
            summary="a part for the tests",
            run=_run,
            full={"k": 3},
            quick={"k": 1},
            blocks={"line": lambda r: f"k is {r['test-dummy']['values']['k']}"},
            figures=("dummy.png",),
            minutes=0.0,
        )
    )
    CALLS.clear()
    yield part
    PARTS._entries.pop("test-dummy")


def test_a_part_runs_once_stamped_then_is_skipped(dummy, tmp_path, capsys):
    out = tmp_path / "report"
    assert main(["report", "--quick", "--out", str(out), "--only", "test-dummy"]) == 0
    doc = json.loads((out / "results" / "test-dummy.json").read_text())
    assert doc["values"] == {"k": 1, "twice": 2} and doc["settings"] == {"k": 1}
    assert doc["stamp"]["source_sha256"] == provenance.source_sha256()
    assert doc["stamp"]["models"] == provenance.model_hashes()
    assert doc["timing"]["wall_s"] >= 0 and len(doc["load_average_end"]) == 3
    stamp = provenance.png_stamp(out / "figures" / "dummy.png")
    assert stamp["part"] == "test-dummy" and stamp["source_sha256"] == doc["stamp"]["source_sha256"]
    assert (out / "runs" / "scratch.txt").is_file()
    assert (out / "README.md").is_file() and (out / "docs" / "paper-reproduction.md").is_file()
    assert len(CALLS) == 1
    # Resume: a finished part is not run again ...
    capsys.readouterr()
    assert main(["report", "--quick", "--out", str(out), "--only", "test-dummy"]) == 0
    assert len(CALLS) == 1 and "test-dummy: finished, skipped" in capsys.readouterr().out
    # ... unless forced, or run at other settings (the full size), or the code changed.
    assert main(["report", "--quick", "--out", str(out), "--only", "test-dummy", "--force"]) == 0
    assert len(CALLS) == 2
    assert main(["report", "--out", str(out), "--only", "test-dummy"]) == 0
    assert CALLS[-1] == {"k": 3} and "other settings, running again" in capsys.readouterr().out


def test_stale_results_are_listed_and_rerun(dummy, tmp_path, capsys, monkeypatch):
    out = tmp_path / "report"
    assert main(["report", "--quick", "--out", str(out), "--only", "test-dummy"]) == 0
    capsys.readouterr()
    assert main(["report", "--quick", "--out", str(out), "--status"]) == 0
    lines = {line.split()[0]: line for line in capsys.readouterr().out.splitlines()}
    assert set(lines) == set(part_names())
    assert "finished" in lines["test-dummy"] and "missing" in lines["headline"]
    monkeypatch.setattr(provenance, "source_sha256", lambda root=None: "0" * 64)
    assert main(["report", "--quick", "--out", str(out), "--status"]) == 0
    assert "stale" in capsys.readouterr().out
    assert main(["report", "--quick", "--out", str(out), "--only", "test-dummy"]) == 0
    assert len(CALLS) == 2 and "stale, running again" in capsys.readouterr().out


def test_check_compares_docs_with_results(dummy, tmp_path, monkeypatch, capsys):
    root = tmp_path / "repo"
    (root / "docs").mkdir(parents=True)
    (root / "README.md").write_text("<!-- report: test-dummy.line -->\nk is 7\n<!-- /report -->\n")
    (root / "docs" / "page.md").write_text("twice <!-- value: test-dummy.twice -->6<!-- /value -->\n")
    monkeypatch.setattr(provenance, "REPO_ROOT", root)
    out = tmp_path / "report"
    assert main(["report", "--out", str(out), "--only", "test-dummy"]) == 0
    assert main(["report", "--out", str(out), "--check"]) == 1
    err = capsys.readouterr().err
    assert "README.md:1: report: test-dummy.line: the doc has 'k is 7\\n'" in err
    assert "page.md" not in err  # 6 is what the results give
    assert (out / "README.md").read_text().startswith("<!-- report: test-dummy.line -->\nk is 3\n")


def test_unknown_parts_are_named(capsys):
    # Bad input: one line on stderr and exit code 2 (safeteleop_gym.cli), not a traceback.
    assert main(["report", "--only", "nope", "--out", "/nonexistent"]) == 2
    assert "unknown report part 'nope'" in capsys.readouterr().err
    assert get_part("table1").figures == ("table1_sweep.png",)
    assert part_names()[-1] == "headline"  # the long benchmark runs last
