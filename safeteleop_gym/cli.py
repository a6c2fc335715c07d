"""safeteleop: benchmark shields, train pilots, reproduce the paper and fly shielded quadrotors.

Each subcommand lives in its own module exposing ``add_arguments(parser)`` and ``run(args) -> int``;
this file only wires them up, importing a module when its subcommand runs so that ``safeteleop
--help`` stays fast and optional dependencies load only when used.

Bad input gets one line on stderr and exit code 2, whatever the subcommand: argparse's own errors
(one line, with a pointer to ``--help``), and any :class:`~safeteleop_gym.errors.SafeTeleopError`
(``ConfigError``: a bad name, value or file) or unreadable file raised while running. The names
every subcommand shares (``--world``, ``--sensors``, ``--shield``, ``--faults``) are checked here,
before a subcommand opens a window or starts workers, by the same registries as the Python API:
case-insensitive, with a suggestion for a typo.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from collections.abc import Callable
from typing import Any

from safeteleop_gym import __version__
from safeteleop_gym.errors import ConfigError, SafeTeleopError

# name -> (module, one-line help)
SUBCOMMANDS: dict[str, tuple[str, str]] = {
    "bench": ("safeteleop_gym.bench.cli", "benchmark shields under pilots across worlds"),
    "train": ("agents.training.cli", "train a learned pilot with Stable-Baselines3"),
    "reproduce": ("safeteleop_gym.reproduce.cli", "reproduce the paper's figures and Table I"),
    "report": ("safeteleop_gym.report.cli", "regenerate every number and figure the docs quote"),
    "teleop": ("agents.teleop", "fly by keyboard or gamepad with the shield on"),
    "sitl": ("safeteleop_gym.backends.sitl", "serve the simulator as a MAVLink vehicle"),
    "demo": ("safeteleop_gym.demo", "fly one episode and print a summary"),
}
PERF_TARGETS: dict[str, tuple[str, str]] = {
    "env": ("safeteleop_gym.perf.env", "real-time factor of the environment"),
    "slam": ("safeteleop_gym.perf.slam", "FastSLAM update time and memory"),
    "shield": ("safeteleop_gym.perf.shield", "decision block and shielded-env speed"),
    "vec": ("safeteleop_gym.perf.vec", "env-steps/s of one env and of vectorised envs, by workers"),
    "soak": ("safeteleop_gym.perf.soak", "one simulated hour of shielded flight: memory and step time"),
    "reliability": (
        "safeteleop_gym.perf.reliability",
        "every class of bad input: no raw error, no hang, no leak",
    ),
    "teleop": ("safeteleop_gym.perf.teleop", "the teleop loop: live view, camera, real-time factor"),
    "anchor": ("safeteleop_gym.perf.anchor", "real-time factors over gym-pybullet-drones', in one run"),
}


class OneLineParser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose errors are one line (``prog: error: ...``) and exit code 2."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def add_max_time(parser: argparse.ArgumentParser, default: float) -> None:
    """The ``--max-time S`` flag of a subcommand that flies episodes (simulated seconds)."""
    parser.add_argument(
        "--max-time",
        type=float,
        default=default,
        metavar="S",
        help=f"episode time limit, simulated s (default {default:g})",
    )


def json_object(text: str) -> dict[str, Any]:
    """An argparse ``type``: JSON text of an object (``'{"margin": 0.8}'``), as a dict.

    Read within the limits of every document the project reads (:mod:`safeteleop_gym.documents`).
    """
    from safeteleop_gym import documents
    from safeteleop_gym.validation import show

    try:
        value = documents.parse(text, "json", "JSON text")
    except ConfigError as e:
        raise argparse.ArgumentTypeError(str(e)) from None
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError(f"expected a JSON object ({{...}}), got {show(text)}")
    return value


def _check_world(value: str) -> None:
    from safeteleop_gym.worlds import load_world

    load_world(value)


def _check_sensors(value: str) -> None:
    from safeteleop_gym.sensors.presets import load_sensors

    load_sensors(value)


def _check_shield(value: str) -> None:
    from shields.registry import resolve_shield

    resolve_shield(value)


def _check_faults(value: str) -> None:
    from safeteleop_gym.faults import resolve_faults

    resolve_faults(value)


SHARED_NAMES: dict[str, Callable[[str], None]] = {
    "world": _check_world,
    "sensors": _check_sensors,
    "shield": _check_shield,
    "faults": _check_faults,
}
"""Arguments many subcommands take, each checked (before the subcommand runs) as the API checks it."""


LIST_COMMANDS = ("bench",)
"""Subcommands whose flags of these names are comma lists, checked item by item by the subcommand."""


def check_shared_names(args: argparse.Namespace) -> None:
    """Raise ConfigError (naming the field, as the API does) for a bad name in :data:`SHARED_NAMES`."""
    if getattr(args, "command", None) in LIST_COMMANDS:
        return
    for name, check in SHARED_NAMES.items():
        value = getattr(args, name, None)
        if isinstance(value, str):
            check(value)


def _add_lazy(subparsers, name: str, module: str, help_text: str) -> argparse.ArgumentParser:
    parser = subparsers.add_parser(name, help=help_text, description=help_text)
    parser.set_defaults(_module=module)
    return parser


def build_parser(argv: list[str]) -> argparse.ArgumentParser:
    """The parser, with the arguments of the one subcommand named in ``argv`` loaded.

    Only that subcommand's module is imported, so ``safeteleop --help`` stays fast and a missing
    optional dependency breaks only the subcommand that needs it.
    """
    parser = OneLineParser(prog="safeteleop", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"safeteleop {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    words = [a for a in argv if not a.startswith("-")]
    for name, (module, help_text) in SUBCOMMANDS.items():
        sub_parser = _add_lazy(sub, name, module, help_text)
        if words[:1] == [name]:
            importlib.import_module(module).add_arguments(sub_parser)
    perf = sub.add_parser("perf", help="speed benchmarks", description="speed benchmarks")
    perf_sub = perf.add_subparsers(dest="target", required=True, metavar="TARGET")
    for name, (module, help_text) in PERF_TARGETS.items():
        sub_parser = _add_lazy(perf_sub, name, module, help_text)
        if words[:2] == ["perf", name]:
            importlib.import_module(module).add_arguments(sub_parser)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run ``safeteleop`` with ``argv``; the exit code (2 for bad input, see the module docstring)."""
    argv = sys.argv[1:] if argv is None else list(argv)
    # A user's 'package.module:Name' (bench --shields/--pilots, --shield) is found from the
    # current directory, as with `python -m`; appended, so it cannot shadow an installed package.
    if os.getcwd() not in sys.path:
        sys.path.append(os.getcwd())
    args = build_parser(argv).parse_args(argv)
    prog = " ".join(["safeteleop", args.command, *([args.target] if args.command == "perf" else [])])
    try:
        check_shared_names(args)
        module = importlib.import_module(args._module)
        return int(module.run(args) or 0)
    except SafeTeleopError as e:
        print(f"{prog}: error: {_one_line(e)}", file=sys.stderr)
        return 2
    except OSError as e:  # a file named on the command line that cannot be read or written
        print(
            f"{prog}: error: {e.strerror or e}: {e.filename}" if e.filename else f"{prog}: error: {e}",
            file=sys.stderr,
        )
        return 2


def _one_line(error: BaseException) -> str:
    return " ".join(str(error).split()) or type(error).__name__


if __name__ == "__main__":
    sys.exit(main())
