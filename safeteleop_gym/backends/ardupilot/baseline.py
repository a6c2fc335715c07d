"""ArduPilot's own obstacle avoidance as a shield, measured beside the project's shields on a real autopilot.

Every episode flies ArduCopter SITL (``backend="ardupilot-sitl"``: a fresh autopilot per episode,
the simulator as its physics, ground truth in ``info``) with one of

- ``none``: no shield anywhere: the pilot's commands go to the autopilot as they are;
- ``fastslam``, ``px4``, ... : a project shield in the env, given the autopilot's stopping model;
- ``ardupilot``: no env shield, and ArduPilot's avoidance on in the autopilot (``PRX1_TYPE 4``:
  the horizontal sonars as a proximity sensor; ``AVOID_ENABLE 2``, ``AVOID_MARGIN`` 0.5 m as the
  ``px4`` shield's ``CP_DIST``, ``AVOID_BEHAVE`` 0: slide, ArduPilot's default).

Rows are the benchmark's (:mod:`safeteleop_gym.bench.episode`), stored and summarised by its store
and summary, so ``summary.md`` reads like ``safeteleop bench``'s. It runs in real time: an episode
costs the autopilot's boot (~15-25 s) plus its flight. Run it with::

    python scripts/ardupilot_baseline.py --pilots straight,human-model --worlds paper-wall,corridor \\
        --shields none,fastslam,px4,ardupilot --episodes 2 --out runs/ardupilot-baseline

A rerun into the same ``--out`` flies only the missing episodes.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from safeteleop_gym.bench.matrix import EpisodeSpec, build_matrix

AUTOPILOT_SHIELD = "ardupilot"
"""The shield name of ArduPilot's own avoidance (in the autopilot, not in the env)."""
AVOID_MARGIN = 0.5
"""``AVOID_MARGIN``, m: PX4's bare ``CP_DIST`` as the ``px4`` shield kept it when these baselines were
flown (measured from the sonars: 0.32 m of hull clearance; the ``px4`` shield's default now keeps
the decision block's 0.5 m, ``CP_DIST`` 0.68 m)."""
DEFAULT_MAX_TIME_S = 25.0


def make_env(spec: EpisodeSpec, log_dir: str | Path | None = None, avoid_margin: float = AVOID_MARGIN):
    """The env of one episode: the ``ardupilot-sitl`` backend, with the spec's shield placed."""
    import gymnasium as gym

    import safeteleop_gym  # noqa: F401 - registers the environment

    avoidance = spec.shield == AUTOPILOT_SHIELD
    shield = None if avoidance or spec.shield == "none" else spec.shield
    backend_kwargs: dict[str, Any] = {"avoidance": avoidance, "avoid_margin": avoid_margin}
    if log_dir is not None:
        backend_kwargs["log_dir"] = Path(log_dir) / spec.key.replace("|", "_")
    return gym.make(
        "SafeTeleop/Quadrotor-v0",
        world=spec.world,
        task="goal",
        shield=shield,
        backend="ardupilot-sitl",
        backend_kwargs=backend_kwargs,
        time_limit=spec.max_time_s,
        dt=spec.dt,
    )


def episode(
    spec: EpisodeSpec, log_dir: str | Path | None = None, avoid_margin: float = AVOID_MARGIN
) -> dict[str, Any]:
    """One episode's row (the benchmark's fields; an error row on failure, never raises)."""
    from safeteleop_gym.bench.episode import run_episode

    return run_episode(spec, env_factory=lambda s: make_env(s, log_dir, avoid_margin))


def run(
    pilots: Sequence[str],
    shields: Sequence[str],
    worlds: Sequence[str],
    episodes: int,
    out: str | Path,
    *,
    max_time_s: float = DEFAULT_MAX_TIME_S,
    log_dir: str | Path | None = None,
    avoid_margin: float = AVOID_MARGIN,
) -> list[dict]:
    """Fly the missing episodes of the matrix into ``out`` and write its summary; returns the cells.

    Episodes fly one after the other in this process (each autopilot runs in a child process,
    which the benchmark's daemonic workers may not have).
    """
    from safeteleop_gym.bench.store import EpisodeStore
    from safeteleop_gym.bench.summary import summarize, write_csv, write_markdown

    specs = build_matrix(pilots, shields, worlds, ("none",), episodes, max_steps=round(max_time_s / 0.05))
    store = EpisodeStore(out)
    todo = [s for s in specs if s.key not in store]
    for spec in todo:
        row = episode(spec, log_dir, avoid_margin)
        store.append(row)
        status = row["error"] or f"{row['outcome']}, clearance {row['min_clearance_m']}"
        print(f"{row['key']}: {status} ({row['wall_time_s']:.0f} s)", file=sys.stderr, flush=True)
    keys = {s.key for s in specs}
    cells = summarize([r for r in store.rows if r["key"] in keys], {"shield": list(shields)})
    write_csv(Path(out) / "summary.csv", cells)
    write_markdown(
        Path(out) / "summary.md",
        cells,
        title="ArduCopter SITL in the loop: shields and ArduPilot's own avoidance",
        notes=[
            f"Each episode boots a fresh ArduCopter SITL (V4.7.0-dev) flying the simulator's vehicle; "
            f"'{AUTOPILOT_SHIELD}' is ArduPilot's avoidance (PRX1_TYPE 4, AVOID_MARGIN {avoid_margin:g} m) "
            "with no env shield. Real time: the shields see wall-clock periods of 0.05 s."
        ],
    )
    store.close()
    return cells


def main(argv: Sequence[str] | None = None) -> int:
    """Command line of :func:`run` (see the module docstring)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pilots", default="straight,human-model")
    parser.add_argument("--shields", default=f"none,fastslam,px4,{AUTOPILOT_SHIELD}")
    parser.add_argument("--worlds", default="paper-wall,corridor")
    parser.add_argument("--episodes", type=int, default=2, help="seeds per cell (default 2)")
    parser.add_argument("--max-time", type=float, default=DEFAULT_MAX_TIME_S, help="episode time limit, s")
    parser.add_argument("--out", default="runs/ardupilot-baseline")
    parser.add_argument("--log-dir", help="keep each episode's autopilot logs here")
    parser.add_argument(
        "--avoid-margin", type=float, default=AVOID_MARGIN, help=f"AVOID_MARGIN, m (default {AVOID_MARGIN})"
    )
    args = parser.parse_args(argv)
    split = lambda text: [t.strip() for t in text.split(",") if t.strip()]  # noqa: E731
    run(
        split(args.pilots), split(args.shields), split(args.worlds), args.episodes, args.out,
        max_time_s=args.max_time, log_dir=args.log_dir, avoid_margin=args.avoid_margin,
    )  # fmt: skip
    print((Path(args.out) / "summary.md").read_text())
    return 0
