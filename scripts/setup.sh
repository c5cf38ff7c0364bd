#!/usr/bin/env bash
# Set up everything fusionmot needs on a fresh Debian machine: system libraries, a venv
# in .venv (override with FUSIONMOT_VENV), torch (CPU build) and the package with all extras.
# Safe to run again: it only installs what is missing.
set -euo pipefail
cd "$(dirname "$0")/.."
VENV="${FUSIONMOT_VENV:-.venv}"

# open3d needs libusb at import time.
if ! ldconfig -p 2>/dev/null | grep -q 'libusb-1.0.so.0'; then
    echo "[setup] installing system library libusb-1.0-0" >&2
    if [ "$(id -u)" = 0 ]; then SUDO=""; else SUDO="sudo"; fi
    $SUDO apt-get update -qq >/dev/null
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq libusb-1.0-0 >/dev/null
fi

if [ ! -x "$VENV/bin/python" ]; then
    echo "[setup] creating $VENV" >&2
    python3 -m venv "$VENV"
    "$VENV/bin/python" -m pip install -q --upgrade pip
fi
PIP="$VENV/bin/python -m pip"

# Install the pinned CPU torch first: a looser requirement could pull a multi-GB CUDA build.
if ! "$VENV/bin/python" -c "import torch" 2>/dev/null; then
    echo "[setup] installing torch==2.13.0 (CPU)" >&2
    $PIP install -q torch==2.13.0
fi

if ! "$VENV/bin/python" -c "import fusionmot, open3d, trackeval, pypatchworkpp" 2>/dev/null \
        || [ pyproject.toml -nt "$VENV/.fusionmot-installed" ]; then
    echo "[setup] installing fusionmot[all,dev]" >&2
    $PIP install -q -e ".[all,dev]"
    touch "$VENV/.fusionmot-installed"
fi

# trackeval pulls opencv-python beside opencv-python-headless; they must share a version.
"$VENV/bin/python" - <<'PY'
from importlib import metadata
import subprocess, sys
try:
    full = metadata.version("opencv-python")
    headless = metadata.version("opencv-python-headless")
except metadata.PackageNotFoundError:
    sys.exit(0)
if full != headless:
    print(f"[setup] aligning opencv-python-headless {headless} -> {full}", file=sys.stderr)
    subprocess.check_call([sys.executable, "-m", "pip", "install", "-q",
                           f"opencv-python-headless=={full}"])
PY
