"""safeteleop: benchmark shields, train pilots, reproduce the paper and fly shielded quadrotors.

Each subcommand lives in its own module exposing ``add_arguments(parser)`` and ``run(args) -> int``;
this file only wires them up, importing a module when its subcommand runs so that ``safeteleop
--help`` stays fast and optional dependencies load only when used.
"""

from __future__ import annotations

import argparse
import importlib
import sys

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
}


def _add_lazy(subparsers, name: str, module: str, help_text: str) -> argparse.ArgumentParser:
    parser = subparsers.add_parser(name, help=help_text, description=help_text)
    parser.set_defaults(_module=module)
    return parser


def build_parser(argv: list[str]) -> argparse.ArgumentParser:
    """The parser, with the arguments of the one subcommand named in ``argv`` loaded.

    Only that subcommand's module is imported, so ``safeteleop --help`` stays fast and a missing
    optional dependency breaks only the subcommand that needs it.
    """
    parser = argparse.ArgumentParser(prog="safeteleop", description=__doc__.splitlines()[0])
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
    argv = sys.argv[1:] if argv is None else list(argv)
    args = build_parser(argv).parse_args(argv)
    module = importlib.import_module(args._module)
    return int(module.run(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
