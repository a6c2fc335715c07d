#!/usr/bin/env python
"""Run the benchmark: the same code and flags as ``safeteleop bench`` (see ``--help``)."""

import argparse
import sys

from safeteleop_gym.bench import cli

if __name__ == "__main__":
    parser = argparse.ArgumentParser(prog="scripts/bench.py")
    cli.add_arguments(parser)
    sys.exit(cli.run(parser.parse_args()))
