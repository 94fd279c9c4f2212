#!/bin/sh
# Set up pairgrasp in a virtual environment: system library for Open3D, then the package.
# Usage: sh scripts/setup.sh [PYTHON] [VENV]
set -eu
PYTHON=${1:-python3}
VENV=${2:-.venv}

# Open3D's wheel needs libusb-1.0 at import time. Install it on Debian/Ubuntu when missing.
if ! ldconfig -p 2>/dev/null | grep -q 'libusb-1\.0\.so'; then
    if command -v apt-get >/dev/null 2>&1; then
        SUDO=""
        [ "$(id -u)" -ne 0 ] && command -v sudo >/dev/null 2>&1 && SUDO=sudo
        echo "setup: installing libusb-1.0-0 (needed by Open3D)"
        $SUDO apt-get update -qq >/dev/null && $SUDO apt-get install -y -qq libusb-1.0-0 >/dev/null
    else
        echo "setup: warning: libusb-1.0 not found; Open3D will not import until it is installed" >&2
    fi
fi

[ -x "$VENV/bin/python" ] || "$PYTHON" -m venv "$VENV"
# Reinstall only when the project's requirements changed since the last set-up.
stamp="$VENV/.pairgrasp-setup"
want=$(cat pyproject.toml scripts/setup.sh | cksum)
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
    "$VENV/bin/python" -m pip install -q --disable-pip-version-check --upgrade pip
    "$VENV/bin/python" -m pip install -q --disable-pip-version-check -e ".[test]"
    echo "$want" > "$stamp"
fi
"$VENV/bin/python" -c "import open3d, shapely, numba, scipy; print('setup: ok (open3d', open3d.__version__ + ')')"
# Byte-compiled once: where PYTHONDONTWRITEBYTECODE is set, every command would compile the
# package's sources again.
"$VENV/bin/python" -m compileall -q pairgrasp >/dev/null
# The kernels compiled ahead of time (about 30 s the first time; nothing to do when they are).
# Without a C compiler or Python's headers, numba's JIT runs them instead (slower to start).
"$VENV/bin/python" -m pairgrasp.kernels ||
    echo "setup: warning: kernels not compiled ahead of time; numba's JIT will run them" >&2
