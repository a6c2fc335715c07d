#!/usr/bin/env bash
# Set up (if needed) and run the test suite: ruff, then pytest. Benchmarks are excluded (-m benchmark runs them).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export SDL_VIDEODRIVER=dummy MPLBACKEND=Agg
.venv/bin/ruff check .
.venv/bin/ruff format --check .
.venv/bin/python -m pytest -q -n 2 "$@"
