#!/usr/bin/env python
"""Reproduce the paper's figures and Table I: the same code and flags as ``safeteleop reproduce``."""

import argparse
import sys

from safeteleop_gym.reproduce import cli

if __name__ == "__main__":
    parser = argparse.ArgumentParser(prog="scripts/reproduce.py")
    cli.add_arguments(parser)
    sys.exit(cli.run(parser.parse_args()))
