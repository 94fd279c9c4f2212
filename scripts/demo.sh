#!/bin/sh
# Set up (once) and plan grasps on the built-in revolving body. No files needed.
set -eu
cd "$(dirname "$0")/.."
sh scripts/setup.sh "${PYTHON:-python3}" .venv
exec .venv/bin/pairgrasp demo --out demo-output "$@"
