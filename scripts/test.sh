#!/usr/bin/env bash
# Set up (scripts/setup.sh), lint with ruff, then run the whole test suite.
# Extra arguments go to pytest, e.g. `bash scripts/test.sh -k tracking`.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
VENV="${FUSIONMOT_VENV:-.venv}"
"$VENV/bin/ruff" check src tests benchmarks examples
"$VENV/bin/python" -m pytest -q "$@"
