#!/usr/bin/env bash
# Set up (scripts/setup.sh), then run the main job: the full pipeline on the embedded urban
# scenario. Writes its report to runs/demo/ (override: bash scripts/demo.sh --out DIR).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
VENV="${FUSIONMOT_VENV:-.venv}"
"$VENV/bin/fusionmot" demo --out runs/demo "$@"
