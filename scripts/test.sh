#!/bin/sh
# Set up (once) and run the test suite.
set -eu
cd "$(dirname "$0")/.."
sh scripts/setup.sh "${PYTHON:-python3}" .venv
exec .venv/bin/python -m pytest -q "$@"
