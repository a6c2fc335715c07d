"""``safeteleop bench``: fly a matrix of pilots x shields x worlds x fault profiles x seeds.

With none of ``--pilots/--shields/--worlds/--faults/--episodes/--split`` it runs the headline
matrix (:data:`HEADLINE`: every world family on test seeds) into ``runs/headline``. Axes not given
take the headline's values. Output in ``--out``: ``episodes.jsonl`` (one row per episode, appended
as episodes finish), ``summary.csv``, ``summary.md``, ``collision_rate.png``,
``collision_rate_by_pilot.png``, ``clearance.png``, ``trajectory.png`` and ``runs.jsonl`` (one
line per invocation: how many episodes, how long). A rerun into the same ``--out`` flies only the
episodes that are missing; episodes are keyed by the content of the world they fly and the model
of a learned pilot, so an edited world file or a new model is flown again.

Your own parts: ``--shields`` and ``--pilots`` take, besides registered names,
``package.module:Name`` (a shield factory ``(layout, **params) -> Shield``, a pilot class or
factory; found from the current directory too), and ``--pilots`` the path of a ``.zip`` written by
``safeteleop train``. ``--shield-kwargs``/``--pilot-kwargs`` give parameters as JSON: one object
for every shield (pilot) of the run, or one object per name (``{"fastslam": {"margin": 1.5}}``).
Parameters are part of an episode's key, so a rerun with other parameters flies again.
"""

from __future__ import annotations

import argparse
import difflib
import importlib
import json
import math
import os
import sys
import time
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path

from safeteleop_gym.action_scales import DEFAULT_DT
from safeteleop_gym.bench import identity
from safeteleop_gym.bench.episode import run_episode, trace_episode
from safeteleop_gym.bench.matrix import EpisodeSpec, build_matrix
from safeteleop_gym.bench.runner import make_runner
from safeteleop_gym.bench.store import EpisodeStore, trusted_rows
from safeteleop_gym.bench.summary import (
    episodes_for_bound,
    family_table,
    pilot_table,
    summarize,
    write_csv,
    write_markdown,
)
from safeteleop_gym.cli import add_max_time, json_object
from safeteleop_gym.errors import BackendError, ConfigError, DependencyNotInstalled
from safeteleop_gym.validation import show
from safeteleop_gym.worlds.families import FAMILIES
from safeteleop_gym.worlds.splits import SPLITS
from safeteleop_gym.worlds.world import World

#: The README's main job: every world family (its mix preset) on test seeds. Learned pilots are
#: skipped (with a note) when their models are not shipped; a shield of ``shields`` that is not
#: registered (``fastslam-guard``, the improved shield, until it ships) is left out.
HEADLINE: dict = {
    "pilots": ("straight", "waypoint", "random", "human-model", "reckless-ppo", "adversarial-ppo"),
    "shields": ("none", "reactive", "px4", "fastslam", "fastslam-guard", "oracle"),
    "worlds": tuple(f.preset for f in FAMILIES.values()),
    "faults": ("none",),
    "split": "test",
    # Seeds per cell: enough that each shield, pooled over worlds and pilots, has a Wilson 95 %
    # upper bound of at most 3 % when it collides in at most 1 % of them (239 episodes): the
    # target of issue 12. 125 would show the bound only for a shield that never collides.
    "ci_high": 0.03,
    "target_rate": 0.01,
}
#: Episode time limit, simulated s. Long enough to reach every family's goal at a cautious
#: pace; short enough that the headline matrix fits 15 minutes on 2 cores (docs/benchmark.md).
DEFAULT_MAX_TIME_S = 30.0
DEFAULT_EPISODES = 10
LEARNED = ("reckless-ppo", "adversarial-ppo")
NOT_BENCHMARKABLE = {"keyboard": "it needs a person at the keys"}
AXIS_FLAGS = ("pilots", "shields", "worlds", "faults", "episodes", "split")
#: Bounds of the numeric flags: what one benchmark can plan, hold and run.
MAX_MATRIX_EPISODES = 1_000_000
MAX_EPISODE_TIME_S = 3600.0
MAX_EPISODE_TIMEOUT_S = 7 * 24 * 3600.0
MAX_WORKERS = 1024
MAX_SEED = 2**31 - 1


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The flags of ``safeteleop bench`` (README, "Commands")."""
    parser.description = __doc__.split("\n\n")[0]
    parser.epilog = (
        "Without matrix flags: the headline matrix (pilots "
        + ",".join(HEADLINE["pilots"])
        + "; shields "
        + ",".join(HEADLINE["shields"])
        + " (those registered); worlds "
        + ",".join(HEADLINE["worlds"])
        + f"; {HEADLINE['split']} seeds; enough per shield for a Wilson upper bound of "
        + f"{100 * HEADLINE['ci_high']:g} % at {100 * HEADLINE['target_rate']:g} % collisions). "
        "Trust: --episode-fn and a "
        "learned pilot's .zip run code (an SB3 model is unpickled); give only ones you trust."
    )
    parser.add_argument(
        "--pilots",
        help="comma list of pilots ("
        + ",".join(benchmarkable_pilots())
        + ", package.module:Name, or a .zip from `safeteleop train`)",
    )
    parser.add_argument(
        "--shields",
        help="comma list of shields (" + ",".join(known_names("shields")) + ", or package.module:Name)",
    )
    parser.add_argument(
        "--shield-kwargs",
        type=json_object,
        metavar="JSON",
        help='shield parameters: {"margin": 1.5} for every shield, or {"fastslam": {"margin": 1.5}} by name',
    )
    parser.add_argument(
        "--pilot-kwargs",
        type=json_object,
        metavar="JSON",
        help='pilot parameters: {"speed": 0.5} for every pilot, or {"straight": {"speed": 0.5}} by name',
    )
    parser.add_argument(
        "--worlds",
        help="comma list of world presets or world files (" + ",".join(known_names("worlds")) + ")",
    )
    parser.add_argument(
        "--faults",
        help="comma list of fault profiles (" + ",".join(known_names("faults")) + "); default none",
    )
    parser.add_argument(
        "--episodes",
        type=int,
        help=f"seeds per cell (default {DEFAULT_EPISODES}; headline: enough for its episode count)",
    )
    parser.add_argument(
        "--split",
        choices=tuple(SPLITS),
        help=f"world seeds the seeds index: test (default; {SPLITS['test'].purpose}) or train "
        f"({SPLITS['train'].purpose})",
    )
    parser.add_argument("--seed-offset", type=int, default=0, help="first seed (default 0)")
    add_max_time(parser, DEFAULT_MAX_TIME_S)
    parser.add_argument(
        "--workers",
        type=int,
        default=os.cpu_count() or 1,
        help="local worker processes (default: CPU count; 0 = in this process)",
    )
    parser.add_argument(
        "--ray",
        nargs="?",
        const="",
        default=None,
        metavar="ADDRESS",
        help="run on Ray: a local instance, or the cluster at ADDRESS",
    )
    parser.add_argument(
        "--out", metavar="DIR", help="output directory (default runs/headline; with matrix flags: runs/bench)"
    )
    parser.add_argument("--retry-errors", action="store_true", help="run episodes stored as error rows again")
    parser.add_argument(
        "--episode-timeout",
        type=float,
        metavar="S",
        help="abandon an episode after S wall-clock seconds (an error row)",
    )
    parser.add_argument("--no-plots", action="store_true", help="write no PNG files")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument(
        "--episode-fn",
        metavar="MODULE:FUNCTION",
        help="fly each episode with this function (custom studies, tests) instead of the built-in "
        "one; imports MODULE and calls FUNCTION with your permissions: trusted code only",
    )


def _split(text: str | None, default: Sequence[str]) -> list[str]:
    if text is None:
        return list(default)
    return [t.strip() for t in text.split(",")]


def known_names(axis: str) -> tuple[str, ...]:
    """The registered names of one matrix axis (``pilots``, ``shields``, ``worlds``, ``faults``).

    Read from each part's registry, imported here only (the env does not depend on shields or
    pilots); a name a flag may give must resolve there.
    """
    if axis == "pilots":
        from agents import pilot_names

        return pilot_names()
    if axis == "shields":
        from shields import shield_names

        return shield_names()
    if axis == "worlds":
        from safeteleop_gym.worlds import world_names

        return world_names()
    if axis == "faults":
        from safeteleop_gym.faults import PROFILES

        return tuple(PROFILES)
    raise ValueError(f"axis: expected pilots, shields, worlds or faults, got {axis!r}")


def _did_you_mean(name: str, known: Sequence[str]) -> str:
    close = difflib.get_close_matches(name.strip().lower(), list(known), n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


def benchmarkable_pilots() -> tuple[str, ...]:
    """The registered pilots a benchmark can fly (not ``keyboard``: it needs a person)."""
    return tuple(p for p in known_names("pilots") if p not in NOT_BENCHMARKABLE)


def _check_names(field: str, names: Sequence[str], known: Sequence[str]) -> None:
    for n in names:
        if not n:
            raise ConfigError(f"{field}: empty name in the list")
        if n not in known:
            raise ConfigError(
                f"{field}: unknown name {n!r}{_did_you_mean(n, known)}; choose from {', '.join(known)}"
            )


def _canonical(names: Sequence[str], known: Sequence[str]) -> list[str]:
    """Registered names as registered (``Straight`` -> ``straight``); other names unchanged."""
    keys = {k.lower().replace("_", "-"): k for k in known}
    return [keys.get(n.lower().replace("_", "-"), n) for n in names]


def _check_shields(shields: Sequence[str]) -> None:
    from safeteleop_gym.registry import import_target, is_target

    known = known_names("shields")
    for s in shields:
        if is_target(s) and s not in known:
            import_target(s, "shields")
        else:
            _check_names("shields", [s], known)


def _check_pilots(pilots: Sequence[str]) -> None:
    from agents.registry import is_model_path
    from safeteleop_gym.registry import import_target, is_target

    for p in pilots:
        if p in NOT_BENCHMARKABLE:
            raise ConfigError(f"pilots: {p!r} cannot be benchmarked: {NOT_BENCHMARKABLE[p]}")
        if is_model_path(p):
            if not Path(p).expanduser().is_file():
                raise ConfigError(f"pilots: no model file {p!r} (a .zip written by `safeteleop train`)")
        elif is_target(p) and p not in known_names("pilots"):
            import_target(p, "pilots")
        else:
            _check_names("pilots", [p], benchmarkable_pilots())


def per_name_kwargs(field: str, given: dict | None, names: Sequence[str]) -> dict[str, str]:
    """``--shield-kwargs``/``--pilot-kwargs`` as canonical JSON text per name of the axis.

    ``given`` is one object for every name (but ``none``), or an object of objects keyed by names
    of the axis. Canonical (sorted keys, no spaces) so that the same parameters key the same
    episodes however they were typed; ``""`` for no parameters.
    """
    if not given:
        return dict.fromkeys(names, "")
    by_name = all(k in names and isinstance(v, dict) for k, v in given.items())
    out = {}
    for n in names:
        kw = given.get(n, {}) if by_name else ({} if n == "none" else given)
        text = json.dumps(kw, sort_keys=True, separators=(",", ":")) if kw else ""
        if "|" in text:
            raise ConfigError(f"{field}: parameters may not contain '|' (it separates key fields)")
        out[n] = text
    if not any(out.values()):
        raise ConfigError(f"{field}: no name of the run takes these parameters ({', '.join(names)})")
    return out


def _check_kwargs(pilots: Sequence[str], shields: Sequence[str], pilot_kw: dict, shield_kw: dict) -> None:
    """Build each pilot and look up each shield's parameters with its JSON, before any episode."""
    from agents import make_pilot
    from shields.registry import shield_parameters

    for p in pilots:
        if pilot_kw[p]:
            try:
                make_pilot(p, **json.loads(pilot_kw[p]))
            except TypeError as e:
                raise ConfigError(f"pilot-kwargs: {p}: {e}") from None
    for s in shields:
        if shield_kw[s]:
            accepted = shield_parameters(s)
            for k in json.loads(shield_kw[s]):
                if accepted and k not in accepted:
                    hint = _did_you_mean(k, accepted)
                    raise ConfigError(
                        f"shield-kwargs: {k!r} is not a parameter of shield {s!r}{hint}; "
                        f"it takes {', '.join(accepted)}"
                    )


def headline_shields() -> list[str]:
    """The headline's shields that are registered here (the improved one may not be, yet)."""
    known = known_names("shields")
    return [s for s in HEADLINE["shields"] if s in known]


def headline_episodes(cells_per_shield: int) -> int:
    """Seeds per cell so that each shield, pooled over its cells, meets the headline's bound."""
    needed = episodes_for_bound(HEADLINE["ci_high"], HEADLINE["target_rate"])
    return math.ceil(needed / max(cells_per_shield, 1))


def _world_keys(split: str) -> Callable[[str, int], str]:
    """``key(world, seed)`` for one matrix: each world read once, when the matrix is planned."""
    from safeteleop_gym.worlds import load_world

    templates: dict[str, World] = {}

    def key(world: str, seed: int) -> str:
        try:
            if world not in templates:
                templates[world] = load_world(world)
            return identity.world_key(templates[world], SPLITS[split], seed)
        except ConfigError as e:  # a generator that runs out of room for this seed says why
            raise ConfigError(f"worlds: {world}, {split} seed {seed}: {e}") from None

    return key


def _check_worlds(worlds: Sequence[str]) -> None:
    presets = known_names("worlds")
    for w in worlds:
        if not w:
            raise ConfigError("worlds: empty name in the list")
        if w in presets:
            continue
        if not Path(w).is_file():
            raise ConfigError(
                f"worlds: {w!r} is neither a preset{_did_you_mean(w, presets)} ({', '.join(presets)}) "
                "nor a world file"
            )
        try:
            from safeteleop_gym.worlds import load_world
        except ImportError:
            continue
        try:
            load_world(w)
        except (ValueError, OSError) as e:
            raise ConfigError(f"worlds: {w}: {e}") from e


def _model_notes(pilots: Sequence[str]) -> list[str]:
    """For a pilot given as a ``.zip``: its model card and training command, when beside it."""
    from agents.registry import is_model_path

    notes = []
    for p in pilots:
        if not is_model_path(p):
            continue
        model = Path(p).expanduser()
        card, record = model.with_suffix(".md"), model.with_suffix(".json")
        text = f"pilot {p}: model SHA-256 {identity.file_sha256(model)[:12]}"
        if card.is_file():
            text += f", model card {card}"
        try:
            command = json.loads(record.read_text(encoding="utf-8")).get("command")
        except (OSError, ValueError, AttributeError):
            command = None
        if command:
            text += f", trained by `{command}`"
        notes.append(text)
    return notes


def _pilot_available(name: str) -> str | None:
    """None if the pilot can be built here, else the reason it cannot."""
    try:
        import agents

        agents.make_pilot(name)
    except Exception as e:  # noqa: BLE001  (any failure means: not available, and why)
        return str(e).split(";")[0] or type(e).__name__
    return None


def plan(args: argparse.Namespace) -> tuple[list[EpisodeSpec], Path, list[str], dict]:
    """Validate the flags and expand them into episodes.

    Returns
    -------
    specs, out, notes, order
        The episodes, the output directory, notes for the summary (skipped pilots), and the
        display order of each axis.
    """
    headline = all(getattr(args, f) is None for f in AXIS_FLAGS)
    notes: list[str] = []
    pilots = _split(args.pilots, HEADLINE["pilots"])
    shields = _split(args.shields, headline_shields())
    worlds = _split(args.worlds, HEADLINE["worlds"])
    faults = _split(args.faults, HEADLINE["faults"])
    pilots = _canonical(pilots, known_names("pilots"))
    shields = _canonical(shields, known_names("shields"))
    worlds = _canonical(worlds, known_names("worlds"))
    faults = _canonical(faults, known_names("faults"))
    _check_pilots(pilots)
    _check_shields(shields)
    _check_worlds(worlds)
    _check_names("faults", faults, known_names("faults"))
    _check_counts(args)
    if args.out is not None and not args.out.strip():
        raise ConfigError("out: an empty directory name; give a directory (default runs/bench)")
    if args.episode_timeout is not None and (args.workers == 0 or args.ray is not None):
        raise ConfigError(
            "episode-timeout: only local worker processes can abandon an episode "
            f"({'--ray' if args.ray is not None else '--workers 0'} cannot); use --workers 1 or more"
        )
    if args.episode_fn is None:  # a real run: learned pilots need their shipped models
        for p in [p for p in pilots if p in LEARNED]:
            reason = _pilot_available(p)
            if reason is None:
                continue
            if args.pilots is not None:
                raise ConfigError(f"pilots: {p!r} is not available here ({reason})")
            pilots.remove(p)
            notes.append(f"pilot {p} skipped ({reason})")
    pilot_kw = per_name_kwargs("pilot-kwargs", args.pilot_kwargs, pilots)
    shield_kw = per_name_kwargs("shield-kwargs", args.shield_kwargs, shields)
    if shield_kw.get("none"):
        raise ConfigError("shield-kwargs: the none shield takes no parameters")
    _check_kwargs(pilots, shields, pilot_kw, shield_kw)
    notes += _model_notes(pilots)
    notes += [f"pilot {p} with {kw}" for p, kw in pilot_kw.items() if kw]
    notes += [f"shield {s} with {kw}" for s, kw in shield_kw.items() if kw]
    episodes = args.episodes
    if episodes is None:
        episodes = headline_episodes(len(pilots) * len(worlds)) if headline else DEFAULT_EPISODES
    cells = len(pilots) * len(shields) * len(worlds) * len(faults)
    if cells * episodes > MAX_MATRIX_EPISODES:
        raise ConfigError(
            f"episodes: {episodes} seeds x {cells} cells = {cells * episodes} episodes, more than the "
            f"{MAX_MATRIX_EPISODES} one benchmark may plan; split the study into several --out"
        )
    split = args.split or HEADLINE["split"]
    max_steps = max(1, round(args.max_time / DEFAULT_DT))
    specs = build_matrix(
        pilots,
        shields,
        worlds,
        faults,
        episodes,
        max_steps=max_steps,
        dt=DEFAULT_DT,
        seed_offset=args.seed_offset,
        split=split,
        world_key=_world_keys(split),
        pilot_sha256=identity.pilot_sha256,
        pilot_kwargs=pilot_kw,
        shield_kwargs=shield_kw,
    )
    out = Path(args.out or ("runs/headline" if headline else "runs/bench"))
    order = {"pilot": pilots, "shield": shields, "world": worlds, "faults": faults}
    return specs, out, notes, order


def _check_counts(args: argparse.Namespace) -> None:
    """The numeric flags within what a benchmark can run (one line naming the flag otherwise)."""
    if args.episodes is not None and not 1 <= args.episodes <= MAX_MATRIX_EPISODES:
        raise ConfigError(
            f"episodes: expected an integer in 1..{MAX_MATRIX_EPISODES}, got {show(args.episodes)}"
        )
    if not (0 < args.max_time <= MAX_EPISODE_TIME_S):
        raise ConfigError(
            f"max-time: expected a number of simulated seconds in (0, {MAX_EPISODE_TIME_S:g}], "
            f"got {show(args.max_time)}"
        )
    if not 0 <= args.workers <= MAX_WORKERS:
        raise ConfigError(f"workers: expected an integer in 0..{MAX_WORKERS}, got {show(args.workers)}")
    last = MAX_SEED - (args.episodes or 0)
    if not 0 <= args.seed_offset <= last:
        raise ConfigError(f"seed-offset: expected an integer in 0..{last}, got {show(args.seed_offset)}")
    timeout = args.episode_timeout
    if timeout is not None and not (0 < timeout <= MAX_EPISODE_TIMEOUT_S):
        raise ConfigError(
            f"episode-timeout: expected a number of wall-clock seconds in (0, {MAX_EPISODE_TIMEOUT_S:g}], "
            f"got {show(timeout)}"
        )


def _episode_fn(spec: str | None) -> Callable:
    if spec is None:
        return run_episode
    module, _, name = spec.partition(":")
    if not module or not name:
        raise ConfigError(f"episode-fn: expected 'module:function', got {show(spec)}")
    try:
        fn = getattr(importlib.import_module(module), name)
    except ImportError as e:
        raise ConfigError(f"episode-fn: cannot import {module!r} ({e})") from None
    except AttributeError:
        raise ConfigError(f"episode-fn: module {module!r} has no {name!r}") from None
    if not callable(fn):
        raise ConfigError(f"episode-fn: {spec} is not a function")
    return fn


def _check_time_limit(store: EpisodeStore, specs: Sequence[EpisodeSpec]) -> None:
    want = {s.key: s.max_time_s for s in specs}
    for row in store.rows:
        have = row.get("max_time_s")
        if row.get("key") in want and have is not None and not math.isclose(have, want[row["key"]]):
            raise ConfigError(
                f"max-time: {store.directory} holds episodes flown with a {have:g} s limit, "
                f"this run asks for {want[row['key']]:g} s; use another --out or "
                f"--max-time {have:g}"
            )


def _example_flights(specs: Sequence[EpisodeSpec]) -> list[tuple[str, list[EpisodeSpec]]]:
    """The trajectory plot's flights: for every world, its first seed flown by one pilot
    unshielded and with the best sensor-based shield of the matrix."""
    panels = []
    for world in dict.fromkeys(s.world for s in specs):
        here = [s for s in specs if s.world == world]
        pick = next((s for s in here if s.pilot == "straight"), here[0])
        cell = [s for s in here if (s.pilot, s.faults, s.seed) == (pick.pilot, pick.faults, pick.seed)]
        shields = [s.shield for s in cell]
        chosen = [sh for sh in ("fastslam-guard", "fastslam") if sh in shields][:1]
        chosen += ["none"] if "none" in shields else []
        chosen = chosen or shields[:2]
        panels.append((world, [next(s for s in cell if s.shield == sh) for sh in chosen]))
    return panels


def write_outputs(
    out: Path,
    rows: list[dict],
    specs: Sequence[EpisodeSpec],
    order: dict,
    notes: list[str],
    plots: bool,
    traces: bool,
) -> list[Path]:
    """summary.csv, summary.md and (with ``plots``) the PNGs; returns the paths written."""
    cells = summarize(rows, order)
    paths = [write_csv(out / "summary.csv", cells)]
    paths.append(write_markdown(out / "summary.md", cells, notes=notes, rows=rows, order=order))
    if not plots or not cells:
        return paths
    from safeteleop_gym.bench import plots as P

    paths.append(P.plot_family_rates(rows, out / "collision_rate.png", order))
    paths.append(P.plot_collision_rates(cells, out / "collision_rate_by_pilot.png"))
    paths.append(P.plot_clearance(rows, out / "clearance.png"))
    if traces:
        try:
            panels = []
            for world, examples in _example_flights(specs):
                flights = []
                for s in examples:
                    row, trace = trace_episode(s)
                    trace["collision"] = row["collision"]
                    flights.append((f"{s.pilot}, shield {s.shield}: {row['outcome']}", trace))
                seed = examples[0].seed
                panels.append(
                    (f"{world}, {examples[0].split} seed {seed} (world seed {row['world_seed']})", flights)
                )
            paths.append(P.plot_trajectories(panels, out / "trajectory.png"))
        except Exception as e:  # noqa: BLE001  (the statistics are written; a failed example is a warning)
            print(f"bench: trajectory plot skipped: {type(e).__name__}: {e}", file=sys.stderr)
    return paths


def run(args: argparse.Namespace) -> int:
    """Run ``safeteleop bench``; 0 when every episode of the matrix has a row without error."""
    from tqdm import tqdm

    try:
        specs, out, notes, order = plan(args)
        fn = _episode_fn(args.episode_fn)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", RuntimeWarning)
            store = EpisodeStore(out, retry_errors=args.retry_errors)
    except ConfigError as e:
        print(f"safeteleop bench: error: {e}", file=sys.stderr)
        return 2
    for w in caught:  # lines set aside: one line each way, not a Python warning with its source
        print(f"bench: {w.message}", file=sys.stderr)
    with store:
        try:
            _check_time_limit(store, specs)
        except ConfigError as e:
            print(f"safeteleop bench: error: {e}", file=sys.stderr)
            return 2
        todo = [s for s in specs if s.key not in store]
        for note in notes:
            print(f"bench: {note}", file=sys.stderr)
        use_ray = args.ray is not None
        where = (
            f"Ray ({args.ray or 'local instance'})"
            if use_ray
            else "this process"
            if args.workers == 0
            else f"{args.workers} worker processes"
        )
        print(
            f"bench: {len(specs)} episodes in {len(specs) // max(1, len({s.cell for s in specs}))} seeds x "
            f"{len({s.cell for s in specs})} cells; {len(specs) - len(todo)} already in {out}; "
            f"running {len(todo)} on {where}",
            file=sys.stderr,
        )
        version = identity.code_version()
        t0 = time.time()
        done = errors = collisions = 0
        cpu = 0.0
        interrupted = False
        if todo:
            runner = make_runner(
                args.workers, args.ray or None, use_ray=use_ray, episode_timeout=args.episode_timeout
            )
            bar = tqdm(
                total=len(todo),
                desc="bench",
                unit="ep",
                disable=True if args.no_progress else None,
                dynamic_ncols=True,
            )
            finished = runner.run(todo, fn)
            try:
                for row in finished:
                    row["code_version"] = version
                    store.append(row)
                    done += 1
                    cpu += float(row.get("cpu_time_s") or 0.0)
                    errors += bool(row.get("error"))
                    collisions += bool(row.get("collision"))
                    bar.update()
                    bar.set_postfix(collisions=collisions, errors=errors, refresh=False)
            except KeyboardInterrupt:
                interrupted = True
            except (BackendError, DependencyNotInstalled, ConfigError) as e:  # Ray unreachable, disk full
                finished.close()  # stops the workers
                bar.close()
                print(f"safeteleop bench: error: {e}", file=sys.stderr)
                return 2
            finally:
                bar.close()
        wall = time.time() - t0
        run_record = {
            "started": t0,
            "wall_time_s": wall,
            "episodes_cpu_time_s": cpu,
            "episodes_run": done,
            "errors": errors,
            "matrix_episodes": len(specs),
            "runner": where,
            "code_version": version,
            "interrupted": interrupted,
            "argv": sys.argv[1:],
        }
        try:
            with (out / "runs.jsonl").open("a", encoding="utf-8") as f:
                f.write(json.dumps(run_record) + "\n")
        except OSError as e:  # the run's log only; the episodes are safe in episodes.jsonl
            print(
                f"bench: could not log this run in {out / 'runs.jsonl'}: {e.strerror or e}", file=sys.stderr
            )
        if interrupted:
            print(
                f"bench: interrupted; {done} finished episodes kept in {out / 'episodes.jsonl'}. "
                "Run the same command again to resume.",
                file=sys.stderr,
            )
            return 130
        if done:
            print(
                f"bench: {done} episodes in {wall:.1f} s ({wall / done:.3f} s each, wall clock; "
                f"{cpu:.0f} s of CPU in the episodes)",
                file=sys.stderr,
            )
        wanted = {s.key for s in specs}
        try:  # the summary counts what is on disk, each row checked again
            rows = [r for r in trusted_rows(store.path) if r["key"] in wanted]
        except ConfigError as e:
            print(f"safeteleop bench: error: {e}", file=sys.stderr)
            return 2
        seeds = sorted({s.seed for s in specs})
        split = SPLITS[specs[0].split]
        versions = sorted({str(r.get("code_version")) for r in rows})
        notes = [
            *notes,
            f"episode time limit {specs[0].max_time_s:g} s simulated; control period {specs[0].dt:g} s",
            f"{split.name} seeds {seeds[0]}..{seeds[-1]} (procedural worlds: world seeds "
            f"{split.world_seed(seeds[0])}..{split.world_seed(seeds[-1])}; {split.purpose})",
            "code version" + ("s " if len(versions) > 1 else " ") + ", ".join(versions),
        ]
        # The example flights are deterministic: fly them again only when the matrix changed.
        traces = args.episode_fn is None and (done > 0 or not (out / "trajectory.png").exists())
        try:
            paths = write_outputs(out, rows, specs, order, notes, plots=not args.no_plots, traces=traces)
        except OSError as e:  # each output is written whole or not at all
            print(
                f"safeteleop bench: error: cannot write the summary in {out}: {e.strerror or e}",
                file=sys.stderr,
            )
            return 2
    print("bench: wrote " + ", ".join(str(p) for p in [out / "episodes.jsonl", *paths]), file=sys.stderr)
    if rows:
        print("\nCollision rate in % [Wilson 95 %] by world, every pilot pooled:\n")
        print("\n".join(family_table(rows, order)))
        print("\nCollision rate in % [Wilson 95 %] by pilot, every world pooled:\n")
        print("\n".join(pilot_table(rows, order)))
    n_err = sum(bool(r.get("error")) for r in rows)
    if n_err:
        first = next(r for r in rows if r.get("error"))
        print(
            f"bench: {n_err} episode(s) failed, e.g. {first['key']}: {first['error']} "
            "(see their rows' traceback; --retry-errors runs them again)",
            file=sys.stderr,
        )
        return 1
    return 0
