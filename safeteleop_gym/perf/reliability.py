"""``safeteleop perf reliability``: every class of bad input, run; nothing lost, nothing hangs.

Some 470 cases in eight classes, each run in a warmed-up worker process under a per-case limit
(``--limit``, default 5 s of CPU time, so that a loaded machine does not turn slow into "hung";
a case blocked without computing has 60 s of wall-clock time; a case over either is a hang, and a
worker that does not answer is killed and replaced):

* ``world-fields`` — every field of a world dict set to each of 15 hostile values (huge and tiny
  numbers, 10**400, NaN, inf, strings, lists, None);
* ``world-files`` — nested YAML aliases (depths 5-16, billion laughs), a self-referencing alias,
  a 46 MB world of 700 000 boxes, deep nesting, 5000-digit integers, a FIFO, ``/dev/zero``, a
  directory, Latin-1 bytes, Python tags, JSON NaN, crowded procedural settings;
* ``actions`` — NaN, inf, wrong shapes and types given to ``env.step``;
* ``arguments`` — env, shield and fault keyword arguments beyond what the machine can hold or the
  vehicle can mean (``latency=1e12``, ``num_particles=10**6``, oracle ``resolution=1e-300``...);
* ``cli`` — ``safeteleop bench`` flags (``--episodes 10**30``, ``--max-time nan``, ``--out
  /dev/null``...), run through the real command;
* ``flight-logs`` — a recorded log with one field removed, retyped or reordered on each line
  kind, and byte damage (bit flips, truncation, gzip corruption);
* ``result-files`` — ``episodes.jsonl`` with 30 random bit flips, a renamed ``key``, schema
  violations, then the benchmark rerun into it: every episode must end with exactly its right row;
* ``files`` — recording over an existing file, over the log being replayed, onto a full disk (a
  file-size limit), a benchmark onto a full disk.

A case passes when it is accepted, or refused with the project's one-line error
(``SafeTeleopError``; for the command, exit status 2 and one ``error:`` line); a raw exception,
a traceback on the command line or a hang fails it. Then the leaks: RSS before and after 100
failed ``gym.make`` calls and 100 envs dropped without ``close()``.

The table goes to stdout and ``--out`` (``reliability.json``); docs/reliability.md quotes it.
"""

from __future__ import annotations

import argparse
import contextlib
import difflib
import gc
import gzip
import io
import json
import math
import multiprocessing as mp
import os
import random
import resource
import signal
import sys
import tempfile
import time
import traceback
from collections import Counter
from pathlib import Path
from typing import Any

from safeteleop_gym.errors import ConfigError
from safeteleop_gym.validation import show

#: What a world looks like before an attack changes it.
WORLD: dict[str, Any] = {
    "bounds": {"min": [-2, -10, 0], "max": [30, 10, 4]},
    "boxes": [{"center": [20, 0, 2], "half_extents": [0.1, 10, 2], "yaw": 0.0}],
    "cylinders": [{"center": [8, 3, 2], "radius": 0.3, "height": 4}],
    "start": {"position": [0, 0, 1.5], "yaw": 0.0},
    "goal": {"position": [15, 0, 1.5], "radius": 1.0},
}
WORLD_FIELDS = [
    ("bounds",),
    ("bounds", "min"),
    ("bounds", "max"),
    ("bounds", "max", 2),
    ("boxes",),
    ("boxes", 0),
    ("boxes", 0, "center"),
    ("boxes", 0, "half_extents"),
    ("boxes", 0, "half_extents", 0),
    ("boxes", 0, "yaw"),
    ("cylinders", 0, "radius"),
    ("cylinders", 0, "height"),
    ("start", "position"),
    ("start", "position", 2),
    ("start", "yaw"),
    ("goal",),
    ("goal", "position"),
    ("goal", "radius"),
]
HOSTILE = [
    0,
    -1,
    1e-300,
    1e308,
    -1e308,
    10**309,
    -(10**400),
    float("nan"),
    float("inf"),
    "x",
    None,
    [],
    [1, 2],
    {"a": 1},
    True,
]
ENV_MAKE = {"world": "paper-wall", "task": "free"}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The flags of ``safeteleop perf reliability``."""
    parser.description = __doc__.split("\n\n")[0]
    parser.add_argument(
        "--limit", type=float, default=5.0, metavar="S", help="seconds a case may take (default 5)"
    )
    parser.add_argument(
        "--leak-loops", type=int, default=100, help="failed makes and dropped envs (default 100)"
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the random bit flips (default 0)")
    parser.add_argument(
        "--out", default="runs/reliability", metavar="DIR", help="where reliability.json goes"
    )
    parser.add_argument("--classes", help="comma list of classes to run (default: all)")


# --- the cases -----------------------------------------------------------------------------------


def _edited(path: tuple, value: Any) -> dict:
    doc = json.loads(json.dumps(WORLD))
    node = doc
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    return doc


def cases(seed: int, tmp: Path) -> list[tuple[str, str, tuple]]:
    """Every case: ``(class, description, (kind, *payload))`` (payloads are plain data)."""
    out: list[tuple[str, str, tuple]] = []
    for path in WORLD_FIELDS:
        for value in HOSTILE:
            shown = "10**309" if value == 10**309 else "-10**400" if value == -(10**400) else repr(value)
            out.append(
                ("world-fields", f"{'.'.join(map(str, path))} = {shown}", ("world", _edited(path, value)))
            )
    out += _world_files(tmp)
    for name, action in [
        ("NaN", [math.nan, 0, 0, 0]),
        ("inf", [math.inf, 0, 0, 0]),
        ("-inf", [0, 0, -math.inf, 0]),
        ("3 entries", [0, 0, 0]),
        ("5 entries", [0, 0, 0, 0, 0]),
        ("a string", "fast"),
        ("None", None),
        ("nested", [[0, 0], [0, 0]]),
        ("1e308", [1e308, 0, 0, 0]),
        ("a dict", {"vx": 1}),
    ]:
        for shield in ("none", "fastslam"):
            out.append(("actions", f"{name}, shield {shield}", ("action", shield, action)))
    out += [("arguments", desc, ("make", kwargs)) for desc, kwargs in _arguments()]
    out += [("cli", " ".join(argv), ("cli", argv)) for argv in _cli(tmp)]
    out += [("flight-logs", desc, ("log", damage)) for desc, damage in _log_damage(seed)]
    out += [("result-files", desc, ("results", damage)) for desc, damage in _result_damage(seed)]
    out += [
        ("files", "record= onto an existing file", ("files", "record-existing")),
        ("files", "record= onto the log being replayed, overwrite allowed", ("files", "record-replayed")),
        ("files", "record= onto a full disk", ("files", "record-full")),
        ("files", "bench onto a full disk", ("files", "bench-full")),
        ("files", "bench --out onto an existing regular file", ("files", "bench-out-file")),
    ]
    return out


def _world_files(tmp: Path) -> list[tuple[str, str, tuple]]:
    files: list[tuple[str, str]] = []

    def add(desc: str, name: str, text: str | bytes) -> None:
        path = tmp / name
        path.write_bytes(text if isinstance(text, bytes) else text.encode())
        files.append((desc, str(path)))

    body = "\n".join(f"{k}: {json.dumps(v)}" for k, v in WORLD.items() if k != "start")
    for depth, width in ((5, 10), (6, 10), (7, 10), (16, 2), (9, 9)):
        anchors = ["a0: &a0 [0, 0, 1.5]"] + [
            f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * width)}]" for i in range(1, depth + 1)
        ]
        add(
            f"{depth} levels of {width} aliases under start.position",
            f"alias{depth}x{width}.yaml",
            "\n".join(anchors) + f"\nstart: {{position: *a{depth}, yaw: 0}}\n" + body,
        )
    add("a self-referencing alias", "selfref.yaml", "a: &a [*a]\n" + body)
    add("an alias inside its own anchor", "loop.yaml", "start: &s {position: [0, 0, 1.5], yaw: *s}\n" + body)
    boxes = ",".join(f'{{"center":[{i % 30},0,2],"half_extents":[0.1,0.1,1]}}' for i in range(700_000))
    add(
        "a 46 MB world of 700 000 boxes",
        "huge.json",
        '{"bounds":{"min":[-2,-10,0],"max":[30,10,4]},"boxes":[' + boxes + "]}",
    )
    add("nesting 100 000 deep (JSON)", "deep.json", "[" * 100_000 + "]" * 100_000)
    add("nesting 100 000 deep (YAML)", "deep.yaml", "a: " + "[" * 100_000 + "]" * 100_000)
    add("a 5000-digit integer", "bigint.yaml", body + "\nstart: {position: [" + "9" * 5000 + ", 0, 1.5]}\n")
    add("a 5000-digit integer (JSON)", "bigint.json", json.dumps(WORLD).replace("1.5", "9" * 5000, 1))
    add("Latin-1 bytes", "latin.yaml", body.encode() + b"\nname: caf\xe9\nstart: {position: [0, 0, 1.5]}\n")
    add("a Python object tag", "tag.yaml", "!!python/object/apply:os.system ['true']\n")
    add("JSON NaN", "nan.json", json.dumps(WORLD).replace("1.5", "NaN", 1))
    add("an empty file", "empty.yaml", "")
    add("a list, not a mapping", "list.yaml", "[1, 2, 3]\n")
    for count, attempts, exp in ((1000, 100_000, 5), (50, 10_000, 4)):
        crowded = {**WORLD, "procedural": {"generator": "clutter", "max_attempts": attempts}}
        crowded["procedural"].update(boxes={"count": count}, cylinders={"count": count})
        add(f"clutter {count} + {count} at max_attempts 1e{exp}", f"crowded{count}.json", json.dumps(crowded))
    fifo = tmp / "fifo.yaml"
    os.mkfifo(fifo)
    files.append(("a FIFO", str(fifo)))
    link = tmp / "zero.yaml"
    os.symlink("/dev/zero", link)
    files.append(("a symlink to /dev/zero", str(link)))
    (tmp / "dir.yaml").mkdir()
    files.append(("a directory", str(tmp / "dir.yaml")))
    files.append(("a missing file", str(tmp / "missing.yaml")))
    return [("world-files", desc, ("world-file", path)) for desc, path in files]


def _arguments() -> list[tuple[str, dict]]:
    shield = [
        ("fastslam", {"num_particles": 10**6}),
        ("fastslam", {"num_particles": 10**9}),
        ("fastslam", {"num_particles": 0}),
        ("fastslam", {"num_particles": 2.5}),
        ("fastslam", {"resolution": 1e-4}),
        ("fastslam", {"resolution": 0}),
        ("fastslam", {"resolution": math.nan}),
        ("oracle", {"resolution": 1e-300}),
        ("oracle", {"resolution": 0.01}),
        ("oracle", {"resolution": -1}),
        ("reactive", {"margin": 1e308}),
        ("reactive", {"no_such": 1}),
        ("reactive", [1, 2]),
        ("reactive", "margin=1"),
        ("px4", {"margin": math.inf}),
    ]
    out = [(f"shield={s!r}, shield_kwargs={k!r}", {"shield": s, "shield_kwargs": k}) for s, k in shield]
    faults = [
        {"latency": 1e12},
        {"latency": -1},
        {"latency": 0.033},
        {"yaw_bias": 10**400},
        {"yaw_bias": 4.0},
        {"stuck_sonar": 17},
        {"stuck_sonar": -1},
        {"sonar_dropout": 1.5},
        {"velocity_bias": [1, 2]},
        {"spurious_range": [5, 1]},
        {"noise_scale": math.inf},
        {"nonsense": 1},
    ]
    out += [(f"faults={f!r:.60}", {"faults": f}) for f in faults]
    env = [
        {"max_speed": 1e308},
        {"max_speed": 0},
        {"max_speed": 10**400},
        {"dt": 0},
        {"dt": 1e6},
        {"dt": math.nan},
        {"time_limit": -1},
        {"sensors": "lidar"},
        {"sensors": {"sonars": [{"fov_deg": 1e308}]}},
        {"backend": "warp-drive"},
        {"backend_kwargs": {"vehicle": {"physics_hz": 1e9}}},
        {"backend_kwargs": {"vehicle": {"mass": -1}}},
        {"backend_kwargs": {"nonsense": 1}},
        {"render_mode": "hologram"},
        {"split": "holdout"},
        {"record": "/nonexistent-dir/log.jsonl"},
        {"record_overwrite": "yes"},
        {"task": "teleport"},
    ]
    out += [(f"{k}={v!r:.60}", e) for e in env for k, v in e.items()]
    return out


def _cli(tmp: Path) -> list[list[str]]:
    base = ["bench", "--pilots", "straight", "--shields", "none", "--worlds", "paper-wall", "--episodes", "1"]
    fn = ["--episode-fn", f"{__name__}:still_episode", "--no-plots", "--no-progress"]
    regular = tmp / "regular-file"
    regular.write_text("keep me")
    flags = [
        ["--episodes", str(10**30)],
        ["--episodes", "0"],
        ["--episodes", "-3"],
        ["--max-time", "1e308"],
        ["--max-time", "nan"],
        ["--max-time", "0"],
        ["--episode-timeout", "0"],
        ["--episode-timeout", "nan"],
        ["--episode-timeout", "-1"],
        ["--workers", "-1"],
        ["--workers", "1000000"],
        ["--seed-offset", str(2**64)],
        ["--pilots", "nobody"],
        ["--pilots", ""],
        ["--shields", "magic"],
        ["--worlds", "/dev/zero"],
        ["--worlds", "atlantis"],
        ["--faults", "cosmic"],
        ["--split", "holdout"],
        ["--episodes", "x"],
        ["--out", "/dev/null"],
        ["--out", str(regular)],
        ["--out", str(regular / "below")],
        ["--out", "/proc/version"],
        ["--episode-fn", "no_such_module:fn"],
        ["--episode-fn", "os:no_such_function"],
        ["--episode-fn", "nocolon"],
        ["--ray", "ray://256.0.0.1:1", "--workers", "1"],
    ]
    out = [[*base, *fn, *f, *([] if "--out" in f else ["--out", str(tmp / "bench-out")])] for f in flags]
    out += [
        ["sitl", "--world", "atlantis"],
        ["perf", "slam", "--particles", "x"],
        ["bench", "--no-such-flag"],
    ]
    return out


def _log_damage(seed: int) -> list[tuple[str, dict]]:
    out: list[tuple[str, dict]] = []
    line_fields = {
        0: ["format", "version", "dt", "layout", "meta"],
        1: ["type", "episode", "seed", "frame", "truth"],
        2: [
            "type",
            "episode",
            "step",
            "frame",
            "pilot_action",
            "applied_action",
            "shield",
            "truth",
            "reward",
        ],
    }
    for line, fields in line_fields.items():
        for field in fields:
            out.append((f"line {line + 1}: {field} removed", {"line": line, "drop": field}))
            out.append((f"line {line + 1}: {field} = 'x'", {"line": line, "set": field, "value": "x"}))
    for field in ("sonar_range", "sonar_status", "attitude", "t"):
        out.append((f"line 3: frame.{field} = [1e400]", {"line": 2, "frame": field, "value": "[1e400]"}))
    out += [
        ("a line not JSON", {"insert": "{not json"}),
        ("lines swapped", {"swap": True}),
        ("a step line removed", {"remove": 3}),
        ("truncated mid-line", {"truncate": 0.6}),
        ("truncated to the header", {"truncate": 0.05}),
        ("a Latin-1 byte", {"latin": True}),
        ("gzip with a flipped byte", {"gzip_flip": True}),
        ("gzip cut short", {"gzip_cut": True}),
        ("plain text named .gz", {"not_gzip": True}),
        ("an empty file", {"empty": True}),
    ]
    rng = random.Random(seed)
    out += [(f"bit flip {i + 1}", {"flip": rng.randrange(1 << 30)}) for i in range(8)]
    return out


def _result_damage(seed: int) -> list[tuple[str, dict]]:
    rng = random.Random(seed + 1)
    out = [(f"bit flip {i + 1} of 30", {"flip": rng.randrange(1 << 30)}) for i in range(30)]
    out += [
        ('"key" -> "kuy" in one row', {"replace": ['"key"', '"kuy"']}),
        ("a row's collision flipped", {"replace": ['"collision":false', '"collision":true']}),
        ("a row without its shield", {"replace": ['"shield":"none",', ""]}),
        ("a row cut short (kill mid-write)", {"cut": 0.97}),
        ("a row appended twice", {"duplicate": True}),
        ("a row for another seed", {"replace": ['"seed":1,', '"seed":7,']}),
        ("a blank line and junk", {"append": "\n\x00\x01junk\n"}),
    ]
    return out


# --- running one case (in the worker) ---------------------------------------------------------


class _Hang(BaseException):
    pass


def run_case(case: tuple, limit: float) -> dict:
    """Run one case; the outcome ``accepted``, ``refused`` (one clear error), ``raw`` or ``hang``."""
    from safeteleop_gym.errors import SafeTeleopError

    def expire(signum, frame):
        raise _Hang

    # The limit is CPU time (ITIMER_PROF), fair on a loaded machine; a case blocked without
    # spending CPU (a FIFO, a lock) meets the wall-clock limit (ITIMER_REAL) instead.
    signal.signal(signal.SIGPROF, expire)
    signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_PROF, limit)
    signal.setitimer(signal.ITIMER_REAL, wall_limit(limit))
    t0, cpu0 = time.perf_counter(), time.process_time()
    outcome: dict[str, Any]
    try:
        outcome = _DISPATCH[case[0]](*case[1:])
    except _Hang:
        outcome = {"outcome": "hang"}
    except SafeTeleopError as e:
        outcome = {"outcome": "refused", "message": _short(f"{type(e).__name__}: {e}")}
    except BaseException as e:  # noqa: BLE001  (exactly what the attack counts)
        outcome = {"outcome": "raw", "message": _short(f"{type(e).__name__}: {e}"), "where": _where(e)}
    finally:
        signal.setitimer(signal.ITIMER_PROF, 0)
        signal.setitimer(signal.ITIMER_REAL, 0)
    outcome["seconds"] = round(time.perf_counter() - t0, 3)
    outcome["cpu_seconds"] = round(time.process_time() - cpu0, 3)
    return outcome


def wall_limit(limit: float) -> float:
    """Wall-clock seconds a case may take (its CPU limit, with room for a loaded machine)."""
    return max(60.0, 12.0 * limit)


def _short(text: str) -> str:
    text = " ".join(text.split())
    return text if len(text) <= 240 else text[:237] + "..."


def _where(e: BaseException) -> str:
    frames = traceback.extract_tb(e.__traceback__)
    return f"{frames[-1].filename}:{frames[-1].lineno}" if frames else ""


def _case_world(spec: dict) -> dict:
    from safeteleop_gym.worlds import load_world

    load_world(spec)
    return {"outcome": "accepted"}


def _case_world_file(path: str) -> dict:
    from safeteleop_gym.worlds import load_world

    world = load_world(path)
    if world.is_procedural:
        world.realize(0)
    return {"outcome": "accepted"}


def _case_action(shield: str, action: Any) -> dict:
    import gymnasium as gym

    env = gym.make("SafeTeleop/Quadrotor-v0", shield=shield, **ENV_MAKE)
    try:
        env.reset(seed=0)
        env.step(action)
    finally:
        env.close()
    return {"outcome": "accepted"}


def _case_make(kwargs: dict) -> dict:
    import gymnasium as gym
    import numpy as np

    env = gym.make("SafeTeleop/Quadrotor-v0", **{**ENV_MAKE, **kwargs})
    try:
        env.reset(seed=0)
        for _ in range(3):
            env.step(np.array([0.5, 0.0, 0.0, 0.0], np.float32))
    finally:
        env.close()
    return {"outcome": "accepted"}


def _case_cli(argv: list[str]) -> dict:
    from safeteleop_gym.cli import main

    err, out = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        try:
            code = main(argv)
        except SystemExit as e:  # argparse
            code = e.code if isinstance(e.code, int) else 2
    text = err.getvalue()
    errors = [line for line in text.splitlines() if "error:" in line]
    if "Traceback" in text:
        return {"outcome": "raw", "message": _short(text.strip().splitlines()[-1])}
    if code == 0:
        return {"outcome": "accepted"}
    if code == 2 and len(errors) == 1:
        return {"outcome": "refused", "message": _short(errors[0])}
    return {"outcome": "raw", "message": _short(f"exit {code}: {text.strip()[-200:]}")}


_LOG_CACHE: dict[str, bytes] = {}


def _recorded_log() -> bytes:
    if "log" not in _LOG_CACHE:
        import gymnasium as gym
        import numpy as np

        with tempfile.TemporaryDirectory() as d:
            path = Path(d) / "f.jsonl"
            env = gym.make("SafeTeleop/Quadrotor-v0", shield="reactive", record=path, **ENV_MAKE)
            env.reset(seed=1)
            for _ in range(6):
                env.step(np.array([0.6, 0.1, 0.0, 0.0], np.float32))
            env.close()
            _LOG_CACHE["log"] = path.read_bytes()
    return _LOG_CACHE["log"]


def _case_log(damage: dict) -> dict:
    import warnings

    from safeteleop_gym.backends.flight_log import read_flight_log

    raw = _recorded_log()
    lines = raw.decode().splitlines()
    suffix = ".jsonl"
    if "line" in damage:
        record = json.loads(lines[damage["line"]])
        if "drop" in damage:
            record.pop(damage["drop"], None)
        elif "set" in damage:
            record[damage["set"]] = damage["value"]
        text = json.dumps(record)
        if "frame" in damage:
            text = text.replace(
                f'"{damage["frame"]}": ', f'"{damage["frame"]}": {damage["value"]}, "was": ', 1
            )
        lines[damage["line"]] = text
        data = ("\n".join(lines) + "\n").encode()
    elif "insert" in damage:
        data = ("\n".join([lines[0], damage["insert"], *lines[1:]]) + "\n").encode()
    elif "swap" in damage:
        data = ("\n".join([lines[0], lines[2], lines[1], *lines[3:]]) + "\n").encode()
    elif "remove" in damage:
        data = ("\n".join(lines[: damage["remove"]] + lines[damage["remove"] + 1 :]) + "\n").encode()
    elif "truncate" in damage:
        data = raw[: int(len(raw) * damage["truncate"])]
    elif "latin" in damage:
        data = raw.replace(b'"step"', b'"st\xe9p"', 1)
    elif "gzip_flip" in damage or "gzip_cut" in damage:
        packed = bytearray(gzip.compress(raw, mtime=0))
        if "gzip_flip" in damage:
            packed[len(packed) // 2] ^= 0x10
        data = bytes(packed if "gzip_flip" in damage else packed[:-20])
        suffix = ".jsonl.gz"
    elif "not_gzip" in damage:
        data, suffix = raw, ".jsonl.gz"
    elif "empty" in damage:
        data = b""
    else:
        flipped = bytearray(raw)
        bit = damage["flip"] % (8 * len(raw))
        flipped[bit // 8] ^= 1 << (bit % 8)
        data = bytes(flipped)
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / f"damaged{suffix}"
        path.write_bytes(data)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            read_flight_log(path)
    return {"outcome": "accepted"}


def still_episode(spec) -> dict:
    """A benchmark episode without a simulator: a deterministic row from the spec alone (the
    machinery under attack is the benchmark's, not the physics)."""
    from safeteleop_gym.bench.episode import _spec_fields
    from safeteleop_gym.shield_info import THREAT_LEVELS

    row = _spec_fields(spec)
    row.update(
        collision=spec.seed % 3 == 0,
        success=False,
        outcome="time_limit",
        steps=20,
        sim_time_s=1.0,
        min_clearance_m=0.5 + 0.01 * spec.seed,
        intervention_rate=0.0,
        mean_speed_mps=1.0,
        collisions_per_min=0.0,
        time_to_goal_s=None,
        mean_command_deviation=0.0,
        wall_time_s=0.0,
        cpu_time_s=0.0,
        error=None,
    )
    row.update({f"frac_{lv}": 1.0 if lv == "none" else 0.0 for lv in THREAT_LEVELS})
    return row


def _bench(out: Path, episodes: int = 4) -> int:
    from safeteleop_gym.cli import main

    argv = ["bench", "--pilots", "straight", "--shields", "none,reactive", "--worlds", "paper-wall"]
    argv += ["--episodes", str(episodes), "--episode-fn", f"{__name__}:still_episode", "--workers", "0"]
    with contextlib.redirect_stderr(io.StringIO()), contextlib.redirect_stdout(io.StringIO()):
        return main([*argv, "--out", str(out), "--no-plots", "--no-progress"])


def _case_results(damage: dict) -> dict:
    """Damage a finished store, rerun into it: every episode must have exactly its right row."""
    from safeteleop_gym.bench.store import EPISODES_FILE, trusted_rows

    with tempfile.TemporaryDirectory() as d:
        out = Path(d)
        if _bench(out) != 0:
            return {"outcome": "raw", "message": "the undamaged benchmark failed"}
        path = out / EPISODES_FILE
        raw = path.read_bytes()
        expected = {r["key"]: _without_times(r) for r in trusted_rows(path)}
        if "flip" in damage:
            data = bytearray(raw)
            bit = damage["flip"] % (8 * len(raw))
            data[bit // 8] ^= 1 << (bit % 8)
            raw = bytes(data)
        elif "replace" in damage:
            old, new = damage["replace"]
            raw = raw.replace(old.encode(), new.encode(), 1)
        elif "cut" in damage:
            raw = raw[: int(len(raw) * damage["cut"])]
        elif "duplicate" in damage:
            raw = raw + raw.splitlines(keepends=True)[0]
        elif "append" in damage:
            raw = raw + damage["append"].encode()
        path.write_bytes(raw)
        code = _bench(out)
        rows = trusted_rows(path)
        got = {}
        for r in rows:
            got.setdefault(r["key"], []).append(_without_times(r))
        lost = sorted(set(expected) - set(got))
        wrong = sorted(k for k, v in got.items() if k not in expected or v != [expected[k]])
        return {
            "outcome": "accepted" if code == 0 and not lost and not wrong else "raw",
            "rows_lost": len(lost),
            "rows_wrong": len(wrong),
            "message": "" if code == 0 else f"rerun exit {code}",
        }


def _without_times(row: dict) -> dict:
    return {
        k: v for k, v in row.items() if k not in ("wall_time_s", "cpu_time_s", "checksum", "code_version")
    }


def _case_files(which: str) -> dict:
    import gymnasium as gym

    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        if which in ("record-existing", "record-replayed"):
            path = tmp / "f.jsonl"
            path.write_bytes(_recorded_log())
            kwargs = {"record": path}
            if which == "record-replayed":
                kwargs.update(backend="replay", backend_kwargs={"path": path}, record_overwrite=True)
            try:
                gym.make("SafeTeleop/Quadrotor-v0", **ENV_MAKE, **kwargs).close()
            finally:
                overwritten = path.read_bytes() != _recorded_log()
            return {"outcome": "raw" if overwritten else "accepted", "files_overwritten": int(overwritten)}
        if which == "record-full":
            gym.make("SafeTeleop/Quadrotor-v0", **ENV_MAKE, record="/dev/full", record_overwrite=True)
            return {"outcome": "accepted"}
        if which == "bench-out-file":
            regular = tmp / "results"
            regular.write_text("keep me")
            from safeteleop_gym.cli import main

            with contextlib.redirect_stderr(io.StringIO()) as err:
                code = main(["bench", "--episodes", "1", "--pilots", "straight", "--out", str(regular)])
            overwritten = regular.read_text() != "keep me"
            ok = code == 2 and "Traceback" not in err.getvalue() and not overwritten
            return {"outcome": "refused" if ok else "raw", "files_overwritten": int(overwritten)}
        # bench-full: a file-size limit makes the disk "full" after a few rows
        out = tmp / "out"
        previous = resource.getrlimit(resource.RLIMIT_FSIZE)
        handler = signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (3000, previous[1]))
        try:
            err = io.StringIO()
            from safeteleop_gym.cli import main

            argv = ["bench", "--pilots", "straight", "--shields", "none,reactive", "--worlds", "paper-wall"]
            argv += ["--episodes", "6", "--episode-fn", f"{__name__}:still_episode", "--workers", "0"]
            with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
                code = main([*argv, "--out", str(out), "--no-plots", "--no-progress"])
        finally:
            resource.setrlimit(resource.RLIMIT_FSIZE, previous)
            signal.signal(signal.SIGXFSZ, handler)
        from safeteleop_gym.bench.store import EPISODES_FILE, scan_rows

        _rows, bad = scan_rows(out / EPISODES_FILE)
        leftovers = [p.name for p in out.iterdir() if p.name.endswith(".tmp") or ".tmp." in p.name]
        lines = [line for line in err.getvalue().splitlines() if "error:" in line]
        ok = code == 2 and len(lines) == 1 and not bad and not leftovers and "Traceback" not in err.getvalue()
        return {
            "outcome": "refused" if ok else "raw",
            "message": _short(lines[-1] if lines else err.getvalue()),
        }


_DISPATCH = {
    "world": _case_world,
    "world-file": _case_world_file,
    "action": _case_action,
    "make": _case_make,
    "cli": _case_cli,
    "log": _case_log,
    "results": _case_results,
    "files": _case_files,
}


# --- the worker and the parent ---------------------------------------------------------------------


def _worker(conn) -> None:
    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    os.environ.setdefault("MPLBACKEND", "Agg")
    # A case must not take the machine down with it: an allocation beyond 8 GiB fails here.
    with contextlib.suppress(ValueError, OSError):
        resource.setrlimit(resource.RLIMIT_AS, (8 << 30, 8 << 30))
    import safeteleop_gym  # noqa: F401 - registers the env

    _warm_up()
    conn.send("ready")
    while True:
        message = conn.recv()
        if message is None:
            return
        case, limit = message
        conn.send(run_case(case, limit))


def _warm_up() -> None:
    """Imports, numba compilation and the recorded log, before the first case is timed."""
    import gymnasium as gym
    import numpy as np

    from safeteleop_gym.worlds import load_world

    for shield in ("none", "fastslam", "oracle"):
        env = gym.make("SafeTeleop/Quadrotor-v0", shield=shield, **ENV_MAKE)
        env.reset(seed=0)
        env.step(np.zeros(4, np.float32))
        env.close()
    load_world("clutter").realize(0)
    _recorded_log()


class _Pool:
    """One worker process; replaced when a case hangs past the limit or kills it."""

    def __init__(self) -> None:
        self.ctx = mp.get_context("spawn")
        self._start()

    def _start(self) -> None:
        self.conn, child = self.ctx.Pipe()
        self.proc = self.ctx.Process(target=_worker, args=(child,), daemon=True)
        self.proc.start()
        child.close()
        self.conn.recv()  # "ready": warmed up

    def run(self, case: tuple, limit: float) -> dict:
        self.conn.send((case, limit))
        if self.conn.poll(wall_limit(limit) + 20.0):  # the worker's alarms fire first; this is for C code
            try:
                return self.conn.recv()
            except (EOFError, OSError):  # the worker died mid-answer
                pass
        crashed = not self.proc.is_alive()
        self.proc.kill()
        self.proc.join()
        self._start()
        return {"outcome": "raw" if crashed else "hang", "message": "worker died" if crashed else "no answer"}

    def close(self) -> None:
        with contextlib.suppress(OSError):
            self.conn.send(None)
        self.proc.join(5)
        if self.proc.is_alive():
            self.proc.kill()


def rss_mb() -> float:
    """This process's resident set size, MB."""
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def leaks(loops: int) -> dict[str, float]:
    """RSS before and after ``loops`` failed makes and ``loops`` envs dropped unclosed (MB)."""
    import gymnasium as gym
    import numpy as np

    import safeteleop_gym  # noqa: F401

    out: dict[str, float] = {}
    bad = [{"faults": {"stuck_sonar": 17}}, {"record": "/nonexistent-dir/f.jsonl"}]
    for name, make in (
        ("failed_make", lambda i: gym.make("SafeTeleop/Quadrotor-v0", **ENV_MAKE, **bad[i % 2])),
        ("unclosed_env", lambda i: _fly_and_drop(gym, np)),
    ):
        for i in range(5):  # warm-up: imports, numba compilation, allocator pools
            with contextlib.suppress(Exception):
                make(i)
        gc.collect()
        before = rss_mb()
        for i in range(loops):
            with contextlib.suppress(Exception):
                make(i)
        gc.collect()
        out[f"{name}_rss_before_mb"] = round(before, 1)
        out[f"{name}_rss_after_mb"] = round(rss_mb(), 1)
    return out


def _fly_and_drop(gym, np) -> None:
    env = gym.make("SafeTeleop/Quadrotor-v0", shield="fastslam", **ENV_MAKE)
    env.reset(seed=0)
    env.step(np.zeros(4, np.float32))
    # dropped here without close()


def _check_classes(wanted: set[str] | None, have: list[str]) -> None:
    """Every class asked for exists (a typo would run nothing and report a clean pass)."""
    known = list(dict.fromkeys([*have, "leaks"]))
    for name in sorted(wanted or ()):
        if name not in known:
            close = difflib.get_close_matches(name, known, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise ConfigError(f"classes: unknown class {show(name)}{hint}; classes are {', '.join(known)}")


def run(args: argparse.Namespace) -> int:
    """Run ``safeteleop perf reliability``; 0 when every case passes and RSS stays flat."""
    if not (args.limit > 0 and math.isfinite(args.limit)) or not 0 <= args.leak_loops <= 10_000:
        print("perf reliability: --limit must be positive and --leak-loops in 0..10000", file=sys.stderr)
        return 2
    wanted = None if args.classes is None else set(args.classes.split(","))
    t0 = time.time()
    with tempfile.TemporaryDirectory() as d:
        every = cases(args.seed, Path(d))
        _check_classes(wanted, [c[0] for c in every])
        todo = [c for c in every if wanted is None or c[0] in wanted]
        pool = _Pool()
        results = []
        try:
            for i, (cls, desc, case) in enumerate(todo, start=1):
                r = pool.run(case, args.limit)
                r.update(cls=cls, case=desc)
                results.append(r)
                mark = {"accepted": ".", "refused": ".", "raw": "R", "hang": "H"}[r["outcome"]]
                print(mark, end="" if i % 80 else "\n", flush=True)
        finally:
            pool.close()
    print()
    summary = _table(results)
    leak = leaks(args.leak_loops) if args.leak_loops and (wanted is None or "leaks" in wanted) else {}
    failures = [r for r in results if r["outcome"] in ("raw", "hang")]
    report = {
        "cases": len(results),
        "by_class": summary,
        "raw": sum(r["outcome"] == "raw" for r in results),
        "hangs": sum(r["outcome"] == "hang" for r in results),
        "slowest_s": max((r["seconds"] for r in results if "seconds" in r), default=0.0),
        "slowest_cpu_s": max((r["cpu_seconds"] for r in results if "cpu_seconds" in r), default=0.0),
        "rows_lost": sum(r.get("rows_lost", 0) for r in results),
        "rows_wrong": sum(r.get("rows_wrong", 0) for r in results),
        "files_overwritten": sum(r.get("files_overwritten", 0) for r in results),
        "leaks": leak,
        "failures": failures,
        "limit_s": args.limit,
        "wall_time_s": round(time.time() - t0, 1),
        "load": os.getloadavg(),
        "results": results,
    }
    Path(args.out).mkdir(parents=True, exist_ok=True)
    (Path(args.out) / "reliability.json").write_text(json.dumps(report, indent=1, default=str))
    print(_markdown(report))
    for r in failures:
        print(f"  {r['outcome'].upper()} {r['cls']}: {r['case']}: {r.get('message', '')}")
    flat = all(
        leak[f"{n}_rss_after_mb"] - leak[f"{n}_rss_before_mb"] < 50.0
        for n in ("failed_make", "unclosed_env")
        if leak
    )
    return 0 if not failures and flat and not report["rows_lost"] and not report["rows_wrong"] else 1


def _table(results: list[dict]) -> dict[str, dict[str, int]]:
    table: dict[str, Counter] = {}
    for r in results:
        table.setdefault(r["cls"], Counter())[r["outcome"]] += 1
    return {cls: dict(c) for cls, c in table.items()}


def _markdown(report: dict) -> str:
    lines = [
        "| class | cases | accepted | refused (one clear error) | raw traceback | hang |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    total: Counter = Counter()
    for cls, c in report["by_class"].items():
        n = sum(c.values())
        total.update(c)
        total["n"] += n
        counts = " | ".join(str(c.get(k, 0)) for k in ("accepted", "refused", "raw", "hang"))
        lines.append(f"| {cls} | {n} | {counts} |")
    lines.append(
        f"| **all** | **{total['n']}** | {total['accepted']} | {total['refused']} | **{total['raw']}** | "
        f"**{total['hang']}** |"
    )
    lines += [
        "",
        f"slowest case {report['slowest_cpu_s']:.2f} s of CPU (limit {report['limit_s']:g} s; "
        f"{report['slowest_s']:.1f} s wall at load {report['load'][0]:.0f}); rows lost "
        f"{report['rows_lost']}, rows wrong {report['rows_wrong']}, files overwritten without asking "
        f"{report['files_overwritten']}",
    ]
    leak = report["leaks"]
    if leak:
        for name, what in (("failed_make", "failed gym.make"), ("unclosed_env", "envs dropped unclosed")):
            before, after = leak[f"{name}_rss_before_mb"], leak[f"{name}_rss_after_mb"]
            lines.append(f"RSS over the {what}: {before:.0f} -> {after:.0f} MB")
    return "\n".join(lines)
