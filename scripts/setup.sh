#!/usr/bin/env bash
# Make .venv at the repository root and install the project with everything its tests and jobs use.
# Idempotent: a second run only checks that nothing is missing.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
    "$PY" -m venv .venv
fi
stamp=.venv/.safeteleop-installed
if [ ! -f "$stamp" ] || [ pyproject.toml -nt "$stamp" ]; then
    log=.venv/install.log
    echo "setting up .venv (log: $log) ..."
    # torch first, pinned: the CPU wheel; an unpinned resolve pulls a multi-GB CUDA build.
    if ! { .venv/bin/python -m pip install "torch==2.13.0" \
           && .venv/bin/python -m pip install -e ".[test,teleop,hardware,crazyflie,ray,mavsdk,octomap]"; } >"$log" 2>&1; then
        tail -n 30 "$log"
        echo "setup failed; the whole log is in $log" >&2
        exit 1
    fi
    touch "$stamp"
fi
