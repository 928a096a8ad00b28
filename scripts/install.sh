#!/usr/bin/env bash
# Install everything RU-sidecar needs on a Debian/Ubuntu machine (run as root, or with sudo):
# Mesa's EGL for headless rendering, Chromium for the dashboard's browser test, Python's venv
# module if missing, and a virtual environment in .venv holding the project with its runtime
# and dev dependencies. EXTRAS=dev,cluster adds Ray (the engine past one machine).
set -euo pipefail
cd "$(dirname "$0")/.."

PYTHON="${PYTHON:-python3}"
if ! "$PYTHON" -c 'import sys; sys.exit(sys.version_info < (3, 11))' 2>/dev/null; then
    echo "error: RU-sidecar needs Python 3.11 or newer; $PYTHON is $("$PYTHON" -V 2>&1)" >&2
    echo "  fix: install python3.11 and run PYTHON=python3.11 bash scripts/install.sh" >&2
    exit 2
fi

packages=()
ldconfig -p | grep -q 'libEGL.so.1' || packages+=(libegl1)
compgen -G '/usr/lib/*/dri/swrast_dri.so' >/dev/null || compgen -G '/usr/lib/*/dri/libdril_dri.so' >/dev/null \
    || packages+=(libgl1-mesa-dri)
"$PYTHON" -c 'import ensurepip, venv' 2>/dev/null || packages+=(python3-venv)
# The dashboard's browser test drives Debian's Chromium through Playwright (no browser download).
command -v chromium >/dev/null 2>&1 || packages+=(chromium)
if ((${#packages[@]})); then
    echo "installing Debian packages: ${packages[*]}"
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${packages[@]}"
fi

[ -x .venv/bin/python ] || "$PYTHON" -m venv .venv
.venv/bin/python -m pip install -q --upgrade pip
.venv/bin/python -m pip install -q -e ".[${EXTRAS:-dev}]"
echo "installed into $(pwd)/.venv"
