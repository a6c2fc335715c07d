#!/usr/bin/env python
"""Train a learned pilot: the same code and flags as ``safeteleop train`` (see ``--help``)."""

import argparse
import sys

from agents.training import cli

if __name__ == "__main__":
    parser = argparse.ArgumentParser(prog="scripts/train.py", description="train a learned pilot with PPO")
    cli.add_arguments(parser)
    sys.exit(cli.run(parser.parse_args()))
