"""``safeteleop report``: regenerate every number and figure that the README and the docs quote.

Runs each part of the report (:func:`~safeteleop_gym.report.part.part_names`: the paper's
experiments, the shields' scenarios, the threat model, the headline benchmark, ...), writes its
numbers to ``docs/results/<part>.json`` and its figures to ``docs/figures/``, each stamped with the
code version, the source and model hashes and the machine's load, then rewrites the marked blocks
and values of ``README.md`` and ``docs/*.md`` from those files. A part already finished (same
settings, same source hash) is skipped, so an interrupted report resumes where it stopped.

``--quick`` runs every part at a CI size into ``runs/report-quick`` (results, figures and rendered
copies of the docs) and leaves the repository's docs alone. ``--check`` only compares the docs
with the results; ``--status`` lists what is finished, stale or missing.
"""

from __future__ import annotations

import argparse
import resource
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from safeteleop_gym.errors import ConfigError
from safeteleop_gym.report import markdown, provenance, results
from safeteleop_gym.report.part import Part, Where, all_blocks, get_part, part_names

QUICK_OUT = Path("runs") / "report-quick"


def doc_files(root: Path = provenance.REPO_ROOT) -> list[Path]:
    """The Markdown files whose numbers the report owns: ``README.md`` and ``docs/*.md``."""
    return [p for p in [root / "README.md", *sorted((root / "docs").glob("*.md"))] if p.is_file()]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The flags of ``safeteleop report``."""
    parser.description = __doc__.split("\n\n")[0]
    parser.add_argument(
        "--quick", action="store_true", help=f"CI-sized run into {QUICK_OUT} (docs untouched)"
    )
    parser.add_argument("--only", help="comma list of parts to run (default: all); see --status")
    parser.add_argument("--force", action="store_true", help="rerun parts that are already finished")
    parser.add_argument(
        "--out", help="results, figures and rendered docs here instead (default: the repo's docs)"
    )
    parser.add_argument("--status", action="store_true", help="list each part: finished, stale or missing")
    parser.add_argument(
        "--check", action="store_true", help="compare the docs with the results; exit 1 on a difference"
    )


def _cpu_seconds() -> float:
    own, children = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def _selected(text: str | None) -> list[str]:
    names = list(part_names())
    if text is None:
        return names
    chosen = [get_part(n.strip()).name for n in text.split(",") if n.strip()]
    if not chosen:
        raise ConfigError("--only: at least one part is needed")
    return [n for n in names if n in chosen]


def run_part(part: Part, settings: dict[str, Any], results_dir: Path, where: Where, log=print) -> dict:
    """Run one part and write its stamped document and figures; returns the document."""
    stamp = provenance.stamp()
    where.figures.mkdir(parents=True, exist_ok=True)
    where.work.mkdir(parents=True, exist_ok=True)
    log(f"report: {part.name}: {part.summary} ...")
    wall0, cpu0 = time.perf_counter(), _cpu_seconds()
    values = part.run(settings, where)
    wall, cpu = time.perf_counter() - wall0, _cpu_seconds() - cpu0
    document = {
        "part": part.name,
        "summary": part.summary,
        "settings": settings,
        "values": values,
        "stamp": stamp,
        "load_average_end": provenance.machine()["load_average"],
        "timing": {"wall_s": round(wall, 1), "cpu_s": round(cpu, 1)},
        "figures": list(part.figures),
    }
    path = results.write(results_dir, document)
    for name in part.figures:
        provenance.stamp_png(where.figures / name, {"part": part.name, **stamp})
    log(f"report: {part.name}: {wall:.0f} s wall, {cpu:.0f} s CPU -> {path}")
    return results.read(results_dir, part.name) or document


def generate(
    names: Sequence[str],
    results_dir: Path,
    where: Where,
    quick: bool = False,
    force: bool = False,
    log=print,
) -> dict[str, dict]:
    """Run every part of ``names`` that is not finished (or all, with ``force``); the documents."""
    source = provenance.source_sha256()
    out = {}
    for name in names:
        part = get_part(name)
        settings = part.settings(quick)
        document = results.read(results_dir, name)
        state = results.status(document, settings, source)
        if state == "finished" and not force:
            log(f"report: {name}: finished, skipped")
            out[name] = document
            continue
        if state != "missing":
            log(f"report: {name}: {state}, running again")
        out[name] = run_part(part, settings, results_dir, where, log)
    return out


def print_status(results_dir: Path, quick: bool) -> None:
    source = provenance.source_sha256()
    for name in part_names():
        part = get_part(name)
        document = results.read(results_dir, name)
        state = results.status(document, part.settings(quick), source)
        made = document["stamp"]["code_version"] if document else "-"
        print(f"{name:<18} {state:<15} code {made:<24} ~{part.minutes:g} CPU min  {part.summary}")


def run(args: argparse.Namespace) -> int:
    """``safeteleop report``; 0 on success, 1 when ``--check`` finds a difference."""
    root = provenance.REPO_ROOT
    out = Path(args.out) if args.out else (QUICK_OUT if args.quick else None)
    results_dir = out / "results" if out else root / results.RESULTS_DIR
    where = Where(
        figures=out / "figures" if out else root / "docs" / "figures",
        work=out / "runs" if out else root / "runs" / "report",
    )
    docs = doc_files(root)
    if args.status:
        print_status(results_dir, args.quick)
        return 0
    blocks = all_blocks()
    if not args.check:
        generate(_selected(args.only), results_dir, where, quick=args.quick, force=args.force)
    found = results.read_all(results_dir, part_names())
    if args.check:
        mismatches = markdown.check(docs, found, blocks, root)
        for m in mismatches:
            print(m, file=sys.stderr)
        print(f"report: {len(mismatches)} marker(s) differ from {results_dir}")
        return 1 if mismatches else 0
    if out is None:
        changed = [m for p in docs for m in markdown.fill(p, found, blocks, root)]
        print(f"report: {len(changed)} quoted block(s) and value(s) updated in README.md and docs/")
        return 0
    for path in docs:
        copy = out / path.relative_to(root)
        copy.parent.mkdir(parents=True, exist_ok=True)
        copy.write_text(markdown.render(path.read_text(encoding="utf-8"), found, blocks), encoding="utf-8")
    print(f"report: results in {results_dir}, figures in {where.figures}, rendered docs in {out}")
    return 0
